//! How much of one frame another sees, from both frames' homographies to a
//! common reference (thesis §4.3.2: registration needs overlapping frames).

use nalgebra::Matrix3;

use super::apply;

/// Share of frame `a`'s area (a 12×12 grid of points) that frame `b` sees,
/// given both frames' homographies to the reference; 0 when `hb` is
/// singular.
pub fn frame_overlap(ha: &Matrix3<f64>, hb: &Matrix3<f64>, width: u32, height: u32) -> f64 {
    let Some(hb_inv) = hb.try_inverse() else {
        return 0.0;
    };
    let m = hb_inv * ha;
    let (w, h) = (width as f64, height as f64);
    let n = 12;
    let mut inside = 0;
    for j in 0..n {
        for i in 0..n {
            let p = [
                (i as f64 + 0.5) * w / n as f64,
                (j as f64 + 0.5) * h / n as f64,
            ];
            let q = apply(&m, p);
            if q[0] >= 0.0 && q[1] >= 0.0 && q[0] < w && q[1] < h {
                inside += 1;
            }
        }
    }
    inside as f64 / (n * n) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_40_pixel_shift_of_a_320_pixel_frame_keeps_seven_eighths_of_it() {
        let t = |dx: f64| Matrix3::new(1.0, 0.0, dx, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!((frame_overlap(&t(0.0), &t(40.0), 320, 180) - 0.875).abs() < 0.05);
        assert_eq!(frame_overlap(&t(0.0), &t(400.0), 320, 180), 0.0);
        assert_eq!(frame_overlap(&t(0.0), &Matrix3::zeros(), 320, 180), 0.0);
    }
}
