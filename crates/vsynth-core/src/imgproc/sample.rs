//! Bilinear sampling at real coordinates (pixel centres at integers): of a
//! frame ([`sample_rgb`]) and of a grid of float RGB values ([`sample_rgb_grid`]).

use crate::Frame;

/// Bilinear RGB sample of `f` at `(x, y)` on a 0..1 scale; coordinates
/// outside the frame read its border pixels.
#[inline]
pub fn sample_rgb(f: &Frame, x: f64, y: f64) -> [f32; 3] {
    let (w, h) = (f.width() as i64, f.height() as i64);
    let x0 = x.floor();
    let y0 = y.floor();
    let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
    let (xi, yi) = (x0 as i64, y0 as i64);
    let px = |xx: i64, yy: i64| f.get_pixel(xx.clamp(0, w - 1) as u32, yy.clamp(0, h - 1) as u32);
    let (a, b, c, d) = (
        px(xi, yi),
        px(xi + 1, yi),
        px(xi, yi + 1),
        px(xi + 1, yi + 1),
    );
    let mut out = [0f32; 3];
    for k in 0..3 {
        let top = a[k] as f32 * (1.0 - fx) + b[k] as f32 * fx;
        let bot = c[k] as f32 * (1.0 - fx) + d[k] as f32 * fx;
        out[k] = (top * (1.0 - fy) + bot * fy) / 255.0;
    }
    out
}

/// Bilinear sample of a `w`×`h` grid of RGB values (row order; a texture,
/// a coarse correction field) at `(x, y)` in grid units, the coordinates
/// clamped to the grid; black for an empty or short grid.
#[inline]
pub fn sample_rgb_grid(data: &[[f32; 3]], w: usize, h: usize, x: f64, y: f64) -> [f32; 3] {
    if w == 0 || h == 0 || data.len() < w * h {
        return [0.0; 3];
    }
    let x = x.clamp(0.0, (w - 1) as f64);
    let y = y.clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let a = data[y0 * w + x0];
    let b = data[y0 * w + x1];
    let c = data[y1 * w + x0];
    let d = data[y1 * w + x1];
    let mut out = [0.0; 3];
    for k in 0..3 {
        out[k] =
            (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy) + (c[k] * (1.0 - fx) + d[k] * fx) * fy;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grid_sample_mixes_the_four_neighbours_and_clamps_to_the_grid() {
        let g = [
            [0.0, 1.0, 0.5],
            [1.0, 1.0, 0.5],
            [0.0, 0.0, 0.5],
            [1.0, 0.0, 0.5],
        ];
        assert_eq!(sample_rgb_grid(&g, 2, 2, 0.5, 0.25), [0.5, 0.75, 0.5]);
        assert_eq!(sample_rgb_grid(&g, 2, 2, 7.0, -2.0), [1.0, 1.0, 0.5]);
        assert_eq!(sample_rgb_grid(&g, 2, 2, 1.0, 1.0), [1.0, 0.0, 0.5]);
        assert_eq!(sample_rgb_grid(&g, 3, 2, 0.0, 0.0), [0.0; 3]);
    }

    #[test]
    fn a_sample_between_pixels_mixes_them_and_outside_reads_the_border() {
        let f = Frame::from_fn(2, 2, |x, y| {
            image::Rgb([(x * 255) as u8, (y * 255) as u8, 51])
        });
        let s = sample_rgb(&f, 0.5, 0.25);
        assert!(
            (s[0] - 0.5).abs() < 1e-6 && (s[1] - 0.25).abs() < 1e-6,
            "{s:?}"
        );
        assert!((s[2] - 0.2).abs() < 1e-6);
        assert_eq!(sample_rgb(&f, 1.0, 0.0), [1.0, 0.0, 0.2]);
        assert_eq!(sample_rgb(&f, -3.0, 9.0), [0.0, 1.0, 0.2]);
    }
}
