//! Accuracy against exact ground truth: registration error (thesis §4.3.2)
//! and foreground F1 (§4.3.4), used by the crate's tests and by
//! `vsynth-bench`.

use nalgebra::Matrix3;
use vsynth_core::geometry::BinaryMask;
use vsynth_core::homography::apply;

use crate::lens::RadialDistortion;

/// RMS error of `est` against `truth` over a grid of frame points.
pub fn registration_error(
    est: &[Option<Matrix3<f64>>],
    truth: &[Matrix3<f64>],
    w: u32,
    h: u32,
) -> (f64, f64) {
    let id = RadialDistortion::default();
    registration_error_with_lens(est, &id, truth, &id, w, h)
}

/// [`registration_error`] for frames seen through a lens, in undistorted
/// reference pixels: each delivered grid pixel `p` of frame `i` should land
/// at `π(H_true,i · u_true(p))`; the estimate puts it at
/// `π(H_est,i · u_est(p))`. Returns the RMS and the worst frame's RMS.
pub fn registration_error_with_lens(
    est: &[Option<Matrix3<f64>>],
    est_lens: &RadialDistortion,
    truth: &[Matrix3<f64>],
    truth_lens: &RadialDistortion,
    w: u32,
    h: u32,
) -> (f64, f64) {
    let (mut sum, mut n, mut worst) = (0.0, 0usize, 0.0f64);
    for (e, t) in est.iter().zip(truth) {
        let Some(e) = e else { continue };
        let (mut fs, mut fnum) = (0.0, 0usize);
        for gy in 0..10 {
            for gx in 0..10 {
                let p = [
                    (w - 1) as f64 * gx as f64 / 9.0,
                    (h - 1) as f64 * gy as f64 / 9.0,
                ];
                let (a, b) = (
                    apply(e, est_lens.undistort(p)),
                    apply(t, truth_lens.undistort(p)),
                );
                let d2 = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
                fs += d2;
                fnum += 1;
            }
        }
        worst = worst.max((fs / fnum as f64).sqrt());
        sum += fs;
        n += fnum;
    }
    ((sum / n.max(1) as f64).sqrt(), worst)
}

/// Foreground F1 of `est` against `truth` over all frames.
pub fn fg_f1(est: &[BinaryMask], truth: &[BinaryMask]) -> f64 {
    let (mut tp, mut fp, mut fneg) = (0usize, 0usize, 0usize);
    for (e, t) in est.iter().zip(truth) {
        for (a, b) in e.data.iter().zip(&t.data) {
            match (*a, *b) {
                (true, true) => tp += 1,
                (true, false) => fp += 1,
                (false, true) => fneg += 1,
                _ => {}
            }
        }
    }
    2.0 * tp as f64 / (2 * tp + fp + fneg).max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f1_counts_hits_misses_and_false_alarms() {
        let t = BinaryMask::from_fn(4, 1, |x, _| x < 2);
        let e = BinaryMask::from_fn(4, 1, |x, _| (1..3).contains(&x));
        // tp 1, fp 1, fn 1 → 2/4.
        assert!((fg_f1(&[e], std::slice::from_ref(&t)) - 0.5).abs() < 1e-12);
        assert!((fg_f1(std::slice::from_ref(&t), std::slice::from_ref(&t)) - 1.0).abs() < 1e-12);
    }
}
