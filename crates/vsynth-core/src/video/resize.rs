//! Frame resampling for [`super::transcode`]: a triangle (bilinear) filter
//! whose support widens with the reduction factor, so downscaling averages
//! over the source area instead of aliasing.

use image::imageops::{resize, FilterType};

use crate::Frame;

/// `frame` scaled to `width`×`height` (a copy when the size already matches).
pub(crate) fn resize_frame(frame: &Frame, width: u32, height: u32) -> Frame {
    if frame.dimensions() == (width, height) {
        return frame.clone();
    }
    resize(frame, width, height, FilterType::Triangle)
}

/// Output size for an optional width/height: a missing side follows the
/// source aspect ratio (rounded, at least 1).
pub(crate) fn target_size(src: (u32, u32), width: Option<u32>, height: Option<u32>) -> (u32, u32) {
    let (sw, sh) = (f64::from(src.0), f64::from(src.1));
    let follow =
        |other: u32, num: f64, den: f64| ((f64::from(other) * num / den).round() as u32).max(1);
    match (width, height) {
        (Some(w), Some(h)) => (w, h),
        (Some(w), None) => (w, follow(w, sh, sw)),
        (None, Some(h)) => (follow(h, sw, sh), h),
        (None, None) => src,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_single_side_keeps_the_aspect_ratio() {
        assert_eq!(target_size((1920, 1080), Some(640), None), (640, 360));
        assert_eq!(target_size((1920, 1080), None, Some(540)), (960, 540));
        assert_eq!(target_size((100, 1), Some(10), None), (10, 1));
        assert_eq!(target_size((30, 20), None, None), (30, 20));
    }

    #[test]
    fn downscaling_a_checkerboard_averages_to_grey() {
        let f = Frame::from_fn(64, 64, |x, y| {
            if (x + y) % 2 == 0 {
                image::Rgb([255; 3])
            } else {
                image::Rgb([0; 3])
            }
        });
        let small = resize_frame(&f, 8, 8);
        for p in small.pixels() {
            assert!((120..=135).contains(&p.0[0]), "{p:?}");
        }
    }
}
