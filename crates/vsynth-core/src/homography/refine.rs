//! Levenberg–Marquardt refinement of a homography on its inliers, minimising
//! the symmetric transfer error (thesis §4.3.2.1's statistically optimal step).

use nalgebra::{DVector, Matrix3};

use super::dlt::{apply, normalize_scale};
use super::estimate::Correspondence;
use crate::optim::{levenberg_marquardt, standardize, LeastSquares, LmParams, Standardization};
use crate::CoreError;

/// Parameters are the 8 free entries of `T_dst·H·T_src⁻¹` (entry (2,2) = 1):
/// conditioned like Hartley's DLT, residuals in pixels.
struct Symmetric<'a> {
    corr: &'a [Correspondence],
    ts: Standardization,
    td: Standardization,
}

impl Symmetric<'_> {
    fn h_of(&self, x: &DVector<f64>) -> Matrix3<f64> {
        let hn = Matrix3::new(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], 1.0);
        self.td.t_inv * hn * self.ts.t
    }
}

impl LeastSquares for Symmetric<'_> {
    fn residual_count(&self) -> usize {
        4 * self.corr.len()
    }
    fn residuals(&self, x: &DVector<f64>, out: &mut DVector<f64>) {
        let h = self.h_of(x);
        let hi = h
            .try_inverse()
            .unwrap_or_else(|| Matrix3::from_element(f64::NAN));
        for (k, c) in self.corr.iter().enumerate() {
            let f = apply(&h, c.src);
            let b = apply(&hi, c.dst);
            out[4 * k] = f[0] - c.dst[0];
            out[4 * k + 1] = f[1] - c.dst[1];
            out[4 * k + 2] = b[0] - c.src[0];
            out[4 * k + 3] = b[1] - c.src[1];
        }
    }
}

/// Refine `h` (`dst ≈ π(H·src)`) on `inliers` (≥ 4).
pub fn refine_homography(
    h: &Matrix3<f64>,
    inliers: &[Correspondence],
    params: &LmParams,
) -> Result<Matrix3<f64>, CoreError> {
    if inliers.len() < 4 {
        return Err(CoreError::invalid("inliers", "at least 4", inliers.len()));
    }
    let src: Vec<[f64; 2]> = inliers.iter().map(|c| c.src).collect();
    let dst: Vec<[f64; 2]> = inliers.iter().map(|c| c.dst).collect();
    let ts = standardize(&src)?;
    let td = standardize(&dst)?;
    let hn = td.t * h * ts.t_inv;
    if hn[(2, 2)].abs() < 1e-9 * hn.norm() {
        return Err(CoreError::invalid(
            "h",
            "a homography with H[2,2] ≠ 0 in normalised coordinates",
            "≈ 0",
        ));
    }
    let hn = hn / hn[(2, 2)];
    let x0 = DVector::from_vec(vec![
        hn[(0, 0)],
        hn[(0, 1)],
        hn[(0, 2)],
        hn[(1, 0)],
        hn[(1, 1)],
        hn[(1, 2)],
        hn[(2, 0)],
        hn[(2, 1)],
    ]);
    let problem = Symmetric {
        corr: inliers,
        ts,
        td,
    };
    let rep = levenberg_marquardt(&problem, x0, params)?;
    if rep.final_cost > rep.initial_cost || !rep.final_cost.is_finite() {
        return Ok(*h);
    }
    Ok(normalize_scale(problem.h_of(&rep.x)))
}

#[cfg(test)]
mod tests {
    use super::super::dlt::{fit_dlt, symmetric_transfer_error};
    use super::super::rng::SplitMix64;
    use super::*;

    #[test]
    fn refinement_lowers_the_symmetric_error_of_a_noisy_dlt_fit() {
        let h = Matrix3::new(0.9, 0.1, 30.0, -0.05, 1.1, 5.0, 2e-4, 1e-4, 1.0);
        let mut rng = SplitMix64::new(5);
        let mut corr = Vec::new();
        for _ in 0..60 {
            let s = [rng.unit() * 640.0, rng.unit() * 480.0];
            let d = apply(&h, s);
            // Noise on both sides: the symmetric error is the right criterion.
            corr.push(Correspondence {
                src: [s[0] + rng.unit() - 0.5, s[1] + rng.unit() - 0.5],
                dst: [d[0] + rng.unit() - 0.5, d[1] + rng.unit() - 0.5],
            });
        }
        let src: Vec<_> = corr.iter().map(|c| c.src).collect();
        let dst: Vec<_> = corr.iter().map(|c| c.dst).collect();
        let h0 = fit_dlt(&src, &dst).unwrap();
        let cost = |m: &Matrix3<f64>| {
            let mi = m.try_inverse().unwrap();
            corr.iter()
                .map(|c| symmetric_transfer_error(m, &mi, c.src, c.dst))
                .sum::<f64>()
        };
        let h1 = refine_homography(&h0, &corr, &LmParams::default()).unwrap();
        assert!(cost(&h1) < cost(&h0), "{} vs {}", cost(&h1), cost(&h0));
        // From a start 3 px off it reaches the same optimum.
        let off = Matrix3::new(1.0, 0.0, 3.0, 0.0, 1.0, -2.0, 0.0, 0.0, 1.0) * h0;
        let h2 = refine_homography(&off, &corr, &LmParams::default()).unwrap();
        assert!(cost(&off) > 5.0 * cost(&h0));
        assert!(
            cost(&h2) <= cost(&h1) * 1.0001,
            "{} vs {}",
            cost(&h2),
            cost(&h1)
        );
        // Still close to the truth.
        let (a, b) = (apply(&h, [320.0, 240.0]), apply(&h1, [320.0, 240.0]));
        assert!((a[0] - b[0]).hypot(a[1] - b[1]) < 0.3);
    }
}
