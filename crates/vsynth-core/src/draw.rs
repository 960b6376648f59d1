//! Drawing for debug overlays and plots (skeletons, mesh edges, registration
//! topology, matching plots): one line rasteriser, clipped to the image.

use image::{Rgb, RgbImage};

/// Most steps one line takes (a guard against absurd coordinates).
const MAX_STEPS: usize = 100_000;

/// The pixels of the segment `a → b`: `n + 1` evenly spaced points rounded
/// to the nearest pixel, where `n = ⌈max(|Δx|, |Δy|)⌉` (at least 1, at most
/// 100 000), from `a` to `b` inclusive. Not clipped.
pub fn line_points(a: [f64; 2], b: [f64; 2]) -> impl Iterator<Item = [i64; 2]> {
    let span = (b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil();
    let n = if span.is_finite() {
        (span as usize).clamp(1, MAX_STEPS)
    } else {
        1
    };
    (0..=n).map(move |k| {
        let t = k as f64 / n as f64;
        [
            (a[0] + t * (b[0] - a[0])).round() as i64,
            (a[1] + t * (b[1] - a[1])).round() as i64,
        ]
    })
}

/// Set `(x, y)` to `color` when it lies inside `img`.
pub fn put(img: &mut RgbImage, x: i64, y: i64, color: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u64) < img.width() as u64 && (y as u64) < img.height() as u64 {
        img.put_pixel(x as u32, y as u32, Rgb(color));
    }
}

/// Draw the segment `a → b` (pixel coordinates) in `color`, clipped to `img`.
pub fn line(img: &mut RgbImage, a: [f64; 2], b: [f64; 2], color: [u8; 3]) {
    for [x, y] in line_points(a, b) {
        put(img, x, y, color);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_diagonal_line_sets_each_pixel_on_it_and_nothing_else() {
        let mut img = RgbImage::new(5, 5);
        line(&mut img, [0.0, 0.0], [4.0, 4.0], [255, 0, 0]);
        for y in 0..5 {
            for x in 0..5 {
                let set = img.get_pixel(x, y)[0] == 255;
                assert_eq!(set, x == y, "({x}, {y})");
            }
        }
    }

    #[test]
    fn a_line_leaving_the_image_is_clipped_and_a_point_is_one_pixel() {
        let mut img = RgbImage::new(4, 4);
        line(&mut img, [-10.0, 1.0], [10.0, 1.0], [9, 9, 9]);
        assert!((0..4).all(|x| img.get_pixel(x, 1)[0] == 9));
        assert_eq!(img.pixels().filter(|p| p[0] == 9).count(), 4);
        let pts: Vec<_> = line_points([2.2, 2.2], [2.2, 2.2]).collect();
        assert_eq!(pts, vec![[2, 2], [2, 2]]);
        // Non-finite ends do not loop forever.
        assert_eq!(line_points([0.0, 0.0], [f64::NAN, 1.0]).count(), 2);
    }
}
