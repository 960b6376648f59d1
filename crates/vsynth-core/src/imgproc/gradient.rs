//! Image gradients on [`Plane`]s (Scharr 3×3, normalised to intensity units per pixel).
//!
//! Used by the Lucas–Kanade tracker ([`crate::track`]) and corner detectors.

use rayon::prelude::*;

use super::Plane;

/// Horizontal and vertical derivatives of `plane` with the Scharr kernel
/// (`[3 10 3]` smoothing, central difference), divided by 32 so that a ramp of
/// slope 1 per pixel has derivative 1. Borders are clamped.
///
/// Separable per row: one vertical pass over three contiguous rows, then the
/// horizontal taps; rows are computed in parallel.
pub fn scharr(plane: &Plane) -> (Plane, Plane) {
    let (w, h) = (plane.width, plane.height);
    let mut gx = Plane::new(w, h, 0.0);
    let mut gy = Plane::new(w, h, 0.0);
    if w == 0 || h == 0 {
        return (gx, gy);
    }
    gx.data
        .par_chunks_mut(w)
        .zip(gy.data.par_chunks_mut(w))
        .enumerate()
        .with_min_len(8)
        .for_each_init(
            || (vec![0f32; w], vec![0f32; w]),
            |(sm, df), (y, (ox, oy))| {
                let ym = y.saturating_sub(1);
                let yp = (y + 1).min(h - 1);
                let (rm, r0, rp) = (
                    &plane.data[ym * w..ym * w + w],
                    &plane.data[y * w..y * w + w],
                    &plane.data[yp * w..yp * w + w],
                );
                for x in 0..w {
                    sm[x] = 3.0 * (rm[x] + rp[x]) + 10.0 * r0[x];
                    df[x] = rp[x] - rm[x];
                }
                let s: &[f32] = sm;
                let d: &[f32] = df;
                let edge = |x: usize, ox: &mut [f32], oy: &mut [f32]| {
                    let xm = x.saturating_sub(1);
                    let xp = (x + 1).min(w - 1);
                    ox[x] = (s[xp] - s[xm]) / 32.0;
                    oy[x] = (3.0 * (d[xm] + d[xp]) + 10.0 * d[x]) / 32.0;
                };
                edge(0, ox, oy);
                if w > 2 {
                    for x in 1..w - 1 {
                        ox[x] = (s[x + 1] - s[x - 1]) / 32.0;
                        oy[x] = (3.0 * (d[x - 1] + d[x + 1]) + 10.0 * d[x]) / 32.0;
                    }
                }
                if w > 1 {
                    edge(w - 1, ox, oy);
                }
            },
        );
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

    #[test]
    fn separable_scharr_matches_the_3x3_stencil_with_clamped_borders() {
        for (w, h) in [(1, 1), (1, 4), (2, 2), (7, 5), (33, 3)] {
            let p = Plane::from_vec(
                w,
                h,
                (0..w * h).map(|i| ((i * 37 % 11) as f32).sin()).collect(),
            )
            .unwrap();
            let (gx, gy) = scharr(&p);
            for y in 0..h as isize {
                for x in 0..w as isize {
                    let v = |dx: isize, dy: isize| p.get_clamped(x + dx, y + dy);
                    let ex = (3.0 * (v(1, -1) - v(-1, -1))
                        + 10.0 * (v(1, 0) - v(-1, 0))
                        + 3.0 * (v(1, 1) - v(-1, 1)))
                        / 32.0;
                    let ey = (3.0 * (v(-1, 1) - v(-1, -1))
                        + 10.0 * (v(0, 1) - v(0, -1))
                        + 3.0 * (v(1, 1) - v(1, -1)))
                        / 32.0;
                    let (x, y) = (x as usize, y as usize);
                    assert!((gx.get(x, y) - ex).abs() < 1e-5, "{w}x{h} gx at {x},{y}");
                    assert!((gy.get(x, y) - ey).abs() < 1e-5, "{w}x{h} gy at {x},{y}");
                }
            }
        }
    }
}
