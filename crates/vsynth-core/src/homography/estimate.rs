//! Robust homography estimation from point correspondences (thesis §4.3.2.1):
//! RANSAC with minimal 4-point samples, then LM refinement on the symmetric
//! transfer error, re-classifying inliers until the set is stable.

use nalgebra::Matrix3;

use super::dlt::{fit_dlt_normal, fit_four, symmetric_transfer_error, transfer_error};
use super::ransac::{ransac, Estimator, RansacParams};
use super::refine::refine_homography;
use crate::optim::LmParams;
use crate::CoreError;

/// A point in the source image and its match in the destination image.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Correspondence {
    pub src: [f64; 2],
    pub dst: [f64; 2],
}

/// A homography with its inverse (the symmetric error needs both).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HomographyModel {
    pub h: Matrix3<f64>,
    pub h_inv: Matrix3<f64>,
}

impl HomographyModel {
    pub fn new(h: Matrix3<f64>) -> Option<Self> {
        let h_inv = h.try_inverse()?;
        if !(h.iter().all(|v| v.is_finite()) && h_inv.iter().all(|v| v.is_finite())) {
            return None;
        }
        Some(Self { h, h_inv })
    }
}

/// Homographies for [`ransac`]: 4-point DLT, symmetric transfer error.
#[derive(Debug, Clone, Copy, Default)]
pub struct HomographyEstimator;

/// True when three of the points are (nearly) collinear.
fn has_collinear_triple(p: &[[f64; 2]]) -> bool {
    let n = p.len();
    for i in 0..n {
        for j in i + 1..n {
            for k in j + 1..n {
                let (a, b, c) = (p[i], p[j], p[k]);
                let (u, v) = ([b[0] - a[0], b[1] - a[1]], [c[0] - a[0], c[1] - a[1]]);
                let cross = u[0] * v[1] - u[1] * v[0];
                // |cross| ≤ 1e-3·|u|·|v|, squared (no square roots).
                let scale2 = (u[0] * u[0] + u[1] * u[1]) * (v[0] * v[0] + v[1] * v[1]);
                if cross * cross <= 1e-6 * scale2.max(1e-24) {
                    return true;
                }
            }
        }
    }
    false
}

impl Estimator for HomographyEstimator {
    type Datum = Correspondence;
    type Model = HomographyModel;
    const MIN_SAMPLES: usize = 4;

    fn fit(&self, data: &[&Correspondence]) -> Option<HomographyModel> {
        if let [a, b, c, d] = data {
            let src = [a.src, b.src, c.src, d.src];
            let dst = [a.dst, b.dst, c.dst, d.dst];
            if has_collinear_triple(&src) || has_collinear_triple(&dst) {
                return None;
            }
            return HomographyModel::new(fit_four(&src, &dst)?);
        }
        let src: Vec<[f64; 2]> = data.iter().map(|c| c.src).collect();
        let dst: Vec<[f64; 2]> = data.iter().map(|c| c.dst).collect();
        HomographyModel::new(fit_dlt_normal(&src, &dst)?)
    }

    fn residual(&self, m: &HomographyModel, c: &Correspondence) -> f64 {
        symmetric_transfer_error(&m.h, &m.h_inv, c.src, c.dst)
    }

    /// The forward error alone decides most outliers: the backward one is
    /// computed only when the forward one is within the threshold.
    fn is_inlier(&self, m: &HomographyModel, c: &Correspondence, threshold: f64) -> bool {
        let f = transfer_error(&m.h, c.src, c.dst);
        f <= threshold && f + transfer_error(&m.h_inv, c.dst, c.src) <= threshold
    }
}

/// Parameters of [`estimate_homography`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct HomographyParams {
    /// RANSAC settings; `threshold` is on the symmetric transfer error in
    /// squared pixels (4 ≈ 1.4 px per direction).
    pub ransac: RansacParams,
    /// Refine on the inliers by Levenberg–Marquardt.
    pub refine: bool,
    /// Refinement / re-classification rounds at most.
    pub max_rounds: usize,
    /// Settings of each LM refinement.
    pub lm: LmParams,
}

impl Default for HomographyParams {
    fn default() -> Self {
        Self {
            ransac: RansacParams::default(),
            refine: true,
            max_rounds: 4,
            // The RANSAC re-fit already starts LM at the algebraic optimum on
            // the inliers: stopping at a 1e-10 relative change keeps the fit
            // within 0.001 px of a 1e-12 stop at a third of the time (1 000
            // matches: 0.73 against 1.8 ms, `examples/homography_bench.rs`).
            lm: LmParams {
                max_iterations: 30,
                cost_tolerance: 1e-10,
                step_tolerance: 1e-10,
                ..LmParams::default()
            },
        }
    }
}

/// A fitted homography and its support.
#[derive(Debug, Clone, PartialEq)]
pub struct HomographyFit {
    /// `dst ≈ π(H·src)`.
    pub h: Matrix3<f64>,
    pub inliers: Vec<bool>,
    pub inlier_count: usize,
    /// RMS of the one-direction transfer error over inliers, in pixels
    /// (√(mean symmetric error / 2)).
    pub rms_error: f64,
    pub ransac_iterations: usize,
}

/// RANSAC + refinement until the inlier set is stable.
pub fn estimate_homography(
    corr: &[Correspondence],
    params: &HomographyParams,
) -> Result<HomographyFit, CoreError> {
    if corr.len() < 4 {
        return Err(CoreError::invalid(
            "correspondences",
            "at least 4",
            corr.len(),
        ));
    }
    if corr
        .iter()
        .any(|c| !(c.src.iter().chain(&c.dst).all(|v| v.is_finite())))
    {
        return Err(CoreError::invalid(
            "correspondences",
            "finite coordinates",
            "NaN or infinity",
        ));
    }
    let est = HomographyEstimator;
    let r = ransac(&est, corr, &params.ransac)?;
    let mut model = r.model;
    let mut inliers = r.inliers;
    let mut count = r.inlier_count;
    if params.refine {
        for _ in 0..params.max_rounds {
            let set: Vec<Correspondence> = corr
                .iter()
                .zip(&inliers)
                .filter(|(_, b)| **b)
                .map(|(c, _)| *c)
                .collect();
            if set.len() < 5 {
                break;
            }
            let Ok(h) = refine_homography(&model.h, &set, &params.lm) else {
                break;
            };
            let Some(m) = HomographyModel::new(h) else {
                break;
            };
            let new_in: Vec<bool> = corr
                .iter()
                .map(|c| est.is_inlier(&m, c, params.ransac.threshold))
                .collect();
            let new_count = new_in.iter().filter(|b| **b).count();
            if new_count < count {
                break;
            }
            let stable = new_in == inliers;
            model = m;
            inliers = new_in;
            count = new_count;
            if stable {
                break;
            }
        }
    }
    let sum: f64 = corr
        .iter()
        .zip(&inliers)
        .filter(|(_, b)| **b)
        .map(|(c, _)| est.residual(&model, c))
        .sum();
    let rms_error = (sum / (2.0 * count.max(1) as f64)).sqrt();
    Ok(HomographyFit {
        h: model.h,
        inliers,
        inlier_count: count,
        rms_error,
        ransac_iterations: r.iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::super::dlt::apply;
    use super::*;
    use crate::rng::SplitMix64;
    use proptest::prelude::*;

    fn scene(
        h: &Matrix3<f64>,
        n: usize,
        outliers: usize,
        noise: f64,
        seed: u64,
    ) -> Vec<Correspondence> {
        let mut rng = SplitMix64::new(seed);
        let mut v = Vec::new();
        for _ in 0..n {
            let s = [rng.unit() * 640.0, rng.unit() * 480.0];
            let d = apply(h, s);
            v.push(Correspondence {
                src: s,
                dst: [
                    d[0] + noise * (rng.unit() - 0.5),
                    d[1] + noise * (rng.unit() - 0.5),
                ],
            });
        }
        for _ in 0..outliers {
            v.push(Correspondence {
                src: [rng.unit() * 640.0, rng.unit() * 480.0],
                dst: [rng.unit() * 640.0, rng.unit() * 480.0],
            });
        }
        v
    }

    #[test]
    fn ransac_with_refinement_recovers_the_homography_among_outliers() {
        let h = Matrix3::new(1.05, 0.03, 12.0, -0.02, 0.98, -7.0, 1e-4, -5e-5, 1.0);
        let corr = scene(&h, 150, 100, 0.5, 9);
        let fit = estimate_homography(&corr, &HomographyParams::default()).unwrap();
        assert!(fit.inliers[..150].iter().filter(|b| **b).count() >= 148);
        assert!(fit.inliers[150..].iter().filter(|b| **b).count() <= 3);
        // Corners of the image land within a fraction of a pixel.
        for p in [[0.0, 0.0], [640.0, 0.0], [0.0, 480.0], [640.0, 480.0]] {
            let (a, b) = (apply(&h, p), apply(&fit.h, p));
            assert!((a[0] - b[0]).hypot(a[1] - b[1]) < 0.3, "{a:?} {b:?}");
        }
        assert!(fit.rms_error < 0.4, "{}", fit.rms_error);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn random_homographies_are_recovered_with_thirty_percent_outliers(
            p in proptest::array::uniform8(-1.0f64..1.0), seed in 0u64..1000
        ) {
            let h = Matrix3::new(
                1.0 + 0.15 * p[0], 0.15 * p[1], 40.0 * p[2],
                0.15 * p[3], 1.0 + 0.15 * p[4], 40.0 * p[5],
                3e-4 * p[6], 3e-4 * p[7], 1.0,
            );
            let corr = scene(&h, 70, 30, 0.0, seed);
            let fit = estimate_homography(&corr, &HomographyParams::default()).unwrap();
            prop_assert!(fit.inliers[..70].iter().all(|b| *b));
            for q in [[0.0, 0.0], [640.0, 480.0], [320.0, 240.0]] {
                let (a, b) = (apply(&h, q), apply(&fit.h, q));
                prop_assert!((a[0] - b[0]).hypot(a[1] - b[1]) < 1e-3);
            }
        }
    }

    #[test]
    fn too_few_or_non_finite_correspondences_are_errors() {
        let c = Correspondence {
            src: [0.0, 0.0],
            dst: [1.0, 1.0],
        };
        assert!(estimate_homography(&[c; 3], &HomographyParams::default()).is_err());
        let bad = Correspondence {
            src: [f64::NAN, 0.0],
            dst: [1.0, 1.0],
        };
        assert!(estimate_homography(&[c, c, c, bad], &HomographyParams::default()).is_err());
    }
}
