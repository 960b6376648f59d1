//! Levenberg–Marquardt refinement of a homography on its inliers, minimising
//! the symmetric transfer error (thesis §4.3.2.1's statistically optimal step).
//!
//! The 8 parameters are the free entries of `Hn = T_dst·H·T_src⁻¹` (entry
//! (2,2) = 1), conditioned like Hartley's DLT; residuals are in pixels. The
//! solver is specialised to this problem: analytic derivatives of both
//! transfer directions (the backward one through `d(Hn⁻¹) = −Hn⁻¹·dHn·Hn⁻¹`),
//! `JᵀJ` and `Jᵀr` accumulated point by point into fixed-size 8×8 / 8-vectors
//! (no `4n × 8` Jacobian is formed), and the same damping and stopping rules
//! as [`crate::optim::levenberg_marquardt`].

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::dlt::normalize_scale;
use super::estimate::Correspondence;
use crate::optim::{standardize, LmParams};
use crate::CoreError;

type M8 = SMatrix<f64, 8, 8>;
type V8 = SVector<f64, 8>;

/// The inliers in standardised coordinates, with the pixel scales.
struct Problem {
    /// `[x, y, u, v]`: standardised source and destination points.
    pts: Vec<[f64; 4]>,
    /// Residual scale back to pixels: 1/s of each side's standardisation.
    inv_sd: f64,
    inv_ss: f64,
}

fn hn_of(x: &V8) -> Matrix3<f64> {
    Matrix3::new(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], 1.0)
}

impl Problem {
    /// `½‖r‖²` at `x` (pixels²); `None` when `Hn` is singular or a point
    /// maps to infinity.
    fn cost(&self, x: &V8) -> Option<f64> {
        let h = hn_of(x);
        let g = h.try_inverse()?;
        let (mut sf, mut sb) = (0.0, 0.0);
        for p in &self.pts {
            let w = h[(2, 0)] * p[0] + h[(2, 1)] * p[1] + 1.0;
            let fx = (h[(0, 0)] * p[0] + h[(0, 1)] * p[1] + h[(0, 2)]) / w - p[2];
            let fy = (h[(1, 0)] * p[0] + h[(1, 1)] * p[1] + h[(1, 2)]) / w - p[3];
            let q = g * Vector3::new(p[2], p[3], 1.0);
            let bx = q.x / q.z - p[0];
            let by = q.y / q.z - p[1];
            sf += fx * fx + fy * fy;
            sb += bx * bx + by * by;
        }
        let c = 0.5 * (sf * self.inv_sd * self.inv_sd + sb * self.inv_ss * self.inv_ss);
        c.is_finite().then_some(c)
    }

    /// `JᵀJ`, `Jᵀr` and `½‖r‖²` at `x`.
    fn normal_equations(&self, x: &V8) -> Option<(M8, V8, f64)> {
        let h = hn_of(x);
        let g = h.try_inverse()?;
        let mut jtj = M8::zeros();
        let mut jtr = V8::zeros();
        let mut cost = 0.0;
        let (kd, ks) = (self.inv_sd, self.inv_ss);
        for p in &self.pts {
            let (sx, sy, dx, dy) = (p[0], p[1], p[2], p[3]);
            // Forward: π(Hn s) − d.
            let iw = 1.0 / (h[(2, 0)] * sx + h[(2, 1)] * sy + 1.0);
            let u = (h[(0, 0)] * sx + h[(0, 1)] * sy + h[(0, 2)]) * iw;
            let v = (h[(1, 0)] * sx + h[(1, 1)] * sy + h[(1, 2)]) * iw;
            let rf = [(u - dx) * kd, (v - dy) * kd];
            let a = kd * iw;
            let ju = [a * sx, a * sy, a, 0.0, 0.0, 0.0, -a * u * sx, -a * u * sy];
            let jv = [0.0, 0.0, 0.0, a * sx, a * sy, a, -a * v * sx, -a * v * sy];
            // Backward: π(Hn⁻¹ d) − s; dq = −Hn⁻¹ E_rc q = −q_c Hn⁻¹[:, r].
            let q = g * Vector3::new(dx, dy, 1.0);
            let iq = 1.0 / q.z;
            let (bx, by) = (q.x * iq, q.y * iq);
            let rb = [(bx - sx) * ks, (by - sy) * ks];
            let mut jbx = [0.0; 8];
            let mut jby = [0.0; 8];
            for k in 0..8 {
                let (r, c) = (k / 3, k % 3);
                let qc = q[c];
                let dq0 = -qc * g[(0, r)];
                let dq1 = -qc * g[(1, r)];
                let dq2 = -qc * g[(2, r)];
                jbx[k] = (dq0 - bx * dq2) * iq * ks;
                jby[k] = (dq1 - by * dq2) * iq * ks;
            }
            for (j, r) in [(&ju, rf[0]), (&jv, rf[1]), (&jbx, rb[0]), (&jby, rb[1])] {
                cost += r * r;
                for a in 0..8 {
                    jtr[a] += j[a] * r;
                    for b in a..8 {
                        jtj[(a, b)] += j[a] * j[b];
                    }
                }
            }
        }
        for a in 0..8 {
            for b in 0..a {
                jtj[(a, b)] = jtj[(b, a)];
            }
        }
        let cost = 0.5 * cost;
        (cost.is_finite() && jtj.iter().all(|v| v.is_finite())).then_some((jtj, jtr, cost))
    }
}

/// Refine `h` (`dst ≈ π(H·src)`) on `inliers` (≥ 4).
pub fn refine_homography(
    h: &Matrix3<f64>,
    inliers: &[Correspondence],
    params: &LmParams,
) -> Result<Matrix3<f64>, CoreError> {
    params.validate()?;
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
    let problem = Problem {
        pts: src
            .iter()
            .zip(&dst)
            .map(|(s, d)| {
                let (a, b) = (ts.apply(*s), td.apply(*d));
                [a[0], a[1], b[0], b[1]]
            })
            .collect(),
        inv_sd: 1.0 / td.t[(0, 0)],
        inv_ss: 1.0 / ts.t[(0, 0)],
    };
    let x0 = V8::from_column_slice(&[
        hn[(0, 0)],
        hn[(0, 1)],
        hn[(0, 2)],
        hn[(1, 0)],
        hn[(1, 1)],
        hn[(1, 2)],
        hn[(2, 0)],
        hn[(2, 1)],
    ]);
    let Some((x, initial_cost, final_cost)) = levenberg_marquardt(&problem, x0, params) else {
        return Ok(*h);
    };
    if final_cost > initial_cost || !final_cost.is_finite() {
        return Ok(*h);
    }
    Ok(normalize_scale(td.t_inv * hn_of(&x) * ts.t))
}

/// Marquardt-scaled LM with multiplicative damping updates (the rules of
/// [`crate::optim::levenberg_marquardt`]); `(x, initial cost, final cost)`,
/// `None` when the start has no finite cost.
fn levenberg_marquardt(problem: &Problem, x0: V8, params: &LmParams) -> Option<(V8, f64, f64)> {
    let (mut jtj, mut g, mut cost) = problem.normal_equations(&x0)?;
    let initial_cost = cost;
    let mut x = x0;
    let mut lambda = -1.0;
    let mut nu = 2.0;
    let mut need_jacobian = false;
    let mut iterations = 0;
    while iterations < params.max_iterations {
        iterations += 1;
        if need_jacobian {
            match problem.normal_equations(&x) {
                Some((a, b, c)) => {
                    jtj = a;
                    g = b;
                    cost = c;
                }
                None => break,
            }
            need_jacobian = false;
        }
        if g.amax() < 1e-300 {
            break;
        }
        if lambda < 0.0 {
            let dmax = (0..8).map(|i| jtj[(i, i)]).fold(0.0f64, f64::max);
            lambda = params.initial_lambda * dmax.max(1e-12);
        }
        let mut a = jtj;
        for i in 0..8 {
            a[(i, i)] += lambda * jtj[(i, i)].max(1e-12);
        }
        let Some(ch) = a.cholesky() else {
            lambda *= nu;
            nu *= 2.0;
            continue;
        };
        let step = ch.solve(&(-g));
        let x_try = x + step;
        let cost_try = problem.cost(&x_try).unwrap_or(f64::INFINITY);
        let predicted = -(step.dot(&g) + 0.5 * step.dot(&(jtj * step)));
        if cost_try < cost {
            let rho = (cost - cost_try) / predicted.max(1e-300);
            let rel = (cost - cost_try) / cost.max(1e-300);
            let small_step =
                step.norm() <= params.step_tolerance * (x.norm() + params.step_tolerance);
            x = x_try;
            cost = cost_try;
            lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
            nu = 2.0;
            need_jacobian = true;
            if rel < params.cost_tolerance || small_step || cost == 0.0 {
                break;
            }
        } else {
            lambda *= nu;
            nu *= 2.0;
            if !lambda.is_finite() || lambda > 1e30 {
                break;
            }
        }
    }
    Some((x, initial_cost, cost))
}

#[cfg(test)]
mod tests {
    use super::super::dlt::{apply, fit_dlt, symmetric_transfer_error};
    use super::*;
    use crate::rng::SplitMix64;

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

    #[test]
    fn the_analytic_gradient_matches_differences_of_the_cost() {
        let mut rng = SplitMix64::new(8);
        let pts: Vec<[f64; 4]> = (0..30)
            .map(|_| [0, 0, 0, 0].map(|_: i32| rng.unit() * 2.0 - 1.0))
            .collect();
        let p = Problem {
            pts,
            inv_sd: 1.7,
            inv_ss: 0.6,
        };
        let x = V8::from_column_slice(&[1.1, 0.05, 0.02, -0.04, 0.93, 0.01, 0.03, -0.02]);
        let (jtj, g, c) = p.normal_equations(&x).unwrap();
        assert!((c - p.cost(&x).unwrap()).abs() < 1e-12 * c.max(1.0));
        for k in 0..8 {
            let mut xp = x;
            let mut xm = x;
            xp[k] += 1e-6;
            xm[k] -= 1e-6;
            let num = (p.cost(&xp).unwrap() - p.cost(&xm).unwrap()) / 2e-6;
            assert!(
                (num - g[k]).abs() < 1e-6 * (1.0 + g[k].abs()),
                "{k}: {num} vs {}",
                g[k]
            );
            assert!(jtj[(k, k)] > 0.0);
        }
        assert!((jtj - jtj.transpose()).norm() < 1e-12);
    }
}
