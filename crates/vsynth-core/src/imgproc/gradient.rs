//! Image gradients on [`Plane`]s (Scharr 3×3, normalised to intensity units per pixel).
//!
//! Used by the Lucas–Kanade tracker ([`crate::track`]) and corner detectors.

use super::Plane;

/// Horizontal and vertical derivatives of `plane` with the Scharr kernel
/// (`[3 10 3]` smoothing, central difference), divided by 32 so that a ramp of
/// slope 1 per pixel has derivative 1. Borders are clamped.
pub fn scharr(plane: &Plane) -> (Plane, Plane) {
    let (w, h) = (plane.width, plane.height);
    let mut gx = Plane::new(w, h, 0.0);
    let mut gy = Plane::new(w, h, 0.0);
    if w == 0 || h == 0 {
        return (gx, gy);
    }
    for y in 0..h {
        let ym = y.saturating_sub(1);
        let yp = (y + 1).min(h - 1);
        let (rm, r0, rp) = (
            &plane.data[ym * w..ym * w + w],
            &plane.data[y * w..y * w + w],
            &plane.data[yp * w..yp * w + w],
        );
        for x in 0..w {
            let xm = x.saturating_sub(1);
            let xp = (x + 1).min(w - 1);
            let dx = 3.0 * (rm[xp] - rm[xm]) + 10.0 * (r0[xp] - r0[xm]) + 3.0 * (rp[xp] - rp[xm]);
            let dy = 3.0 * (rp[xm] - rm[xm]) + 10.0 * (rp[x] - rm[x]) + 3.0 * (rp[xp] - rm[xp]);
            gx.data[y * w + x] = dx / 32.0;
            gy.data[y * w + x] = dy / 32.0;
        }
    }
    (gx, gy)
}

/// Central-difference derivatives `(I(x+1)-I(x-1))/2` (borders clamped).
pub fn central_difference(plane: &Plane) -> (Plane, Plane) {
    let (w, h) = (plane.width, plane.height);
    let mut gx = Plane::new(w, h, 0.0);
    let mut gy = Plane::new(w, h, 0.0);
    for y in 0..h {
        for x in 0..w {
            let (xi, yi) = (x as isize, y as isize);
            gx.data[y * w + x] =
                0.5 * (plane.get_clamped(xi + 1, yi) - plane.get_clamped(xi - 1, yi));
            gy.data[y * w + x] =
                0.5 * (plane.get_clamped(xi, yi + 1) - plane.get_clamped(xi, yi - 1));
        }
    }
    (gx, gy)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scharr_of_a_linear_ramp_is_its_slope_inside_the_image() {
        let p = Plane::from_vec(
            8,
            6,
            (0..48)
                .map(|i| (i % 8) as f32 * 0.5 + (i / 8) as f32 * 0.25)
                .collect(),
        )
        .unwrap();
        let (gx, gy) = scharr(&p);
        for y in 1..5 {
            for x in 1..7 {
                assert!((gx.get(x, y) - 0.5).abs() < 1e-5);
                assert!((gy.get(x, y) - 0.25).abs() < 1e-5);
            }
        }
        let (cx, cy) = central_difference(&p);
        assert!((cx.get(3, 3) - 0.5).abs() < 1e-6 && (cy.get(3, 3) - 0.25).abs() < 1e-6);
    }
}
