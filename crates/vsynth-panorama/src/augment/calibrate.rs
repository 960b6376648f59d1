//! Linear self-calibration of a rotating and zooming camera from its
//! frame → reference homographies (thesis §4.3.7.1, eq. 4.27, after de
//! Agapito, Hayman & Reid 1999), then a small nonlinear refinement.
//!
//! With `x_ref ~ H_i x_i` and `H_i = K_r R_i K_i⁻¹`, the image of the
//! absolute conic of frame `i` is `ω_i ~ H_iᵀ ω_r H_i`. Zero skew makes
//! `(ω_i)₁₂ = 0`, one equation per frame that is *linear* in the six
//! entries of `ω_r`; with ≥ 5 frames of rotations about more than one axis,
//! the null vector of the stacked system gives `ω_r`, and `ω_r⁻¹ = K_r K_rᵀ`
//! gives the reference focal length, aspect ratio and principal point.
//!
//! The linear estimate then seeds a Levenberg–Marquardt refinement of the
//! shared `(f_r, aspect, c_x, c_y)` (per-frame focal lengths in closed
//! form) that makes every `K_r⁻¹ H_i K_i` a rotation. When the linear system
//! is ill-conditioned (too few frames, rotations about one axis, pure
//! translations) or gives a conic that is not positive definite or an
//! implausible camera, or when the refinement's covariance leaves the
//! principal point uncertain by more than [`MAX_PP_STD`] of the width
//! (small rotations under registration noise), [`self_calibrate`] returns `None` and the caller
//! falls back to square pixels and a centred principal point.

use nalgebra::{Matrix3, SMatrix, SVector};

/// Intrinsics shared by every frame except the focal length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SharedIntrinsics {
    /// Reference focal length `f_x` of the reference frame (pixels).
    pub reference_focal: f64,
    /// `f_y / f_x`.
    pub aspect: f64,
    /// Principal point (pixels).
    pub center: (f64, f64),
}

/// Ratio of the second-smallest to the largest singular value of the
/// (normalised) linear system below which it is ill-conditioned.
pub const MIN_CONDITION: f64 = 1e-6;

/// `[[1,0,cx],[0,a,cy],[0,0,1]]`: intrinsics of focal 1 (times `diag(f,f,1)`).
fn shape(aspect: f64, c: (f64, f64)) -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, c.0, 0.0, aspect, c.1, 0.0, 0.0, 1.0)
}

/// For shared intrinsics `s`, the focal length of the frame of `h`, its
/// rotation candidate `R = K_r⁻¹ H K_i` (up to orthogonality) and the
/// residual `RᵀR − I` (6 entries).
pub(crate) fn frame_fit(
    h: &Matrix3<f64>,
    s: &SharedIntrinsics,
) -> Option<(f64, Matrix3<f64>, [f64; 6])> {
    let kr = super::camera::intrinsics_with(s.reference_focal, s.aspect, s.center);
    let (f, r) =
        super::camera::focal_and_rotation(kr.try_inverse()? * h * shape(s.aspect, s.center))?;
    let e = r.transpose() * r - Matrix3::identity();
    Some((
        f,
        r,
        [
            e[(0, 0)],
            e[(1, 1)],
            e[(2, 2)],
            e[(0, 1)],
            e[(0, 2)],
            e[(1, 2)],
        ],
    ))
}

/// Linear estimate of the reference intrinsics (zero skew), or `None` when
/// the system is ill-conditioned or the conic is not a camera.
pub fn linear_estimate(
    homographies: &[Option<Matrix3<f64>>],
    width: u32,
    height: u32,
) -> Option<SharedIntrinsics> {
    // Condition: pixels → roughly [-1, 1] (T), H' = T H T⁻¹, K' = T K.
    let s = 2.0 / (width.max(height) as f64);
    let (cx, cy) = (0.5 * width as f64, 0.5 * height as f64);
    let t = Matrix3::new(s, 0.0, -s * cx, 0.0, s, -s * cy, 0.0, 0.0, 1.0);
    let t_inv = t.try_inverse()?;
    let mut ata = SMatrix::<f64, 6, 6>::zeros();
    let mut rows = 0usize;
    for h in homographies.iter().flatten() {
        let h = t * h * t_inv;
        // (Hᵀ W H)₁₂ = Σ_jk W_jk H_j1 H_k2, W symmetric with unknowns
        // [w11, w12, w13, w22, w23, w33].
        let a = |j: usize, k: usize| h[(j, 0)] * h[(k, 1)] + h[(k, 0)] * h[(j, 1)];
        let row = SVector::<f64, 6>::from([
            h[(0, 0)] * h[(0, 1)],
            a(0, 1),
            a(0, 2),
            h[(1, 0)] * h[(1, 1)],
            a(1, 2),
            h[(2, 0)] * h[(2, 1)],
        ]);
        let n = row.norm();
        if n < 1e-12 {
            continue;
        }
        let row = row / n;
        ata += row * row.transpose();
        rows += 1;
    }
    if rows < 5 {
        return None;
    }
    let eig = ata.symmetric_eigen();
    let mut idx: Vec<usize> = (0..6).collect();
    idx.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let (l1, l2, lmax) = (
        eig.eigenvalues[idx[0]].max(0.0),
        eig.eigenvalues[idx[1]].max(0.0),
        eig.eigenvalues[idx[5]],
    );
    // Singular values are square roots of AᵀA's eigenvalues.
    if lmax.is_nan() || lmax <= 0.0 || (l2 / lmax).sqrt() < MIN_CONDITION || l1 > 0.25 * l2 {
        return None;
    }
    let w = eig.eigenvectors.column(idx[0]);
    let omega = Matrix3::new(w[0], w[1], w[2], w[1], w[3], w[4], w[2], w[4], w[5]);
    let mut d = omega.try_inverse()?;
    if d[(2, 2)].abs() < 1e-12 {
        return None;
    }
    d /= d[(2, 2)];
    let (pcx, pcy) = (d[(0, 2)], d[(1, 2)]);
    let fx2 = d[(0, 0)] - pcx * pcx;
    let fy2 = d[(1, 1)] - pcy * pcy;
    if !(fx2 > 0.0 && fy2 > 0.0) {
        return None;
    }
    // Back to pixels: K = T⁻¹ K'.
    let (fx, fy) = (fx2.sqrt() / s, fy2.sqrt() / s);
    let est = SharedIntrinsics {
        reference_focal: fx,
        aspect: fy / fx,
        center: (pcx / s + cx, pcy / s + cy),
    };
    plausible(&est, width, height).then_some(est)
}

/// A camera whose principal point lies inside the frame, with a focal
/// length of 0.1–20 frame widths and an aspect ratio in [0.5, 2].
fn plausible(s: &SharedIntrinsics, width: u32, height: u32) -> bool {
    let w = width as f64;
    s.reference_focal.is_finite()
        && (0.1 * w..=20.0 * w).contains(&s.reference_focal)
        && (0.5..=2.0).contains(&s.aspect)
        && (0.0..=w).contains(&s.center.0)
        && (0.0..=height as f64).contains(&s.center.1)
}

/// Sum of squared orthogonality residuals over the frames (frames that do
/// not fit count 1 each).
fn cost(hs: &[&Matrix3<f64>], s: &SharedIntrinsics) -> f64 {
    hs.iter()
        .map(|h| frame_fit(h, s).map_or(1.0, |(_, _, e)| e.iter().map(|v| v * v).sum()))
        .sum()
}

fn from_vec(p: &[f64; 4], w: f64) -> SharedIntrinsics {
    SharedIntrinsics {
        reference_focal: p[0].exp(),
        aspect: p[1],
        center: (p[2] * w, p[3] * w),
    }
}

/// Largest standard deviation of the principal point (as a fraction of the
/// frame width) that the refinement accepts; above it the homographies do
/// not determine the principal point.
pub const MAX_PP_STD: f64 = 0.01;

/// Levenberg–Marquardt on `(ln f_r, aspect, c_x/w, c_y/w)` from `init`;
/// returns the estimate and the standard deviation of the principal point
/// (fraction of the width) from the Gauss–Newton covariance.
pub fn refine(
    homographies: &[Option<Matrix3<f64>>],
    init: SharedIntrinsics,
    width: u32,
) -> (SharedIntrinsics, f64) {
    let hs: Vec<&Matrix3<f64>> = homographies.iter().flatten().collect();
    let w = width as f64;
    let mut p = [
        init.reference_focal.ln(),
        init.aspect,
        init.center.0 / w,
        init.center.1 / w,
    ];
    let residuals = |p: &[f64; 4]| -> Vec<f64> {
        let s = from_vec(p, w);
        hs.iter()
            .flat_map(|h| frame_fit(h, &s).map_or([1.0; 6], |(_, _, e)| e))
            .collect()
    };
    let mut mu = 1e-3;
    let mut c = cost(&hs, &from_vec(&p, w));
    let mut last = None;
    for _ in 0..100 {
        let r0 = residuals(&p);
        let mut jtj = SMatrix::<f64, 4, 4>::zeros();
        let mut jtr = SVector::<f64, 4>::zeros();
        let mut jac: Vec<Vec<f64>> = Vec::with_capacity(4);
        for k in 0..4 {
            let eps = 1e-6 * p[k].abs().max(1e-3);
            let mut q = p;
            q[k] += eps;
            let r1 = residuals(&q);
            jac.push(r1.iter().zip(&r0).map(|(a, b)| (a - b) / eps).collect());
        }
        for a in 0..4 {
            for b in 0..4 {
                jtj[(a, b)] = jac[a].iter().zip(&jac[b]).map(|(x, y)| x * y).sum();
            }
            jtr[a] = jac[a].iter().zip(&r0).map(|(x, y)| x * y).sum();
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut m = jtj;
            for d in 0..4 {
                m[(d, d)] *= 1.0 + mu;
                m[(d, d)] += 1e-15;
            }
            let Some(step) = m.lu().solve(&(-jtr)) else {
                mu *= 10.0;
                continue;
            };
            let q = [
                p[0] + step[0],
                p[1] + step[1],
                p[2] + step[2],
                p[3] + step[3],
            ];
            let cq = cost(&hs, &from_vec(&q, w));
            if cq < c {
                p = q;
                c = cq;
                mu = (mu * 0.3).max(1e-12);
                improved = true;
                break;
            }
            mu *= 10.0;
        }
        if !improved || c < 1e-20 {
            let dof = (r0.len() as f64 - 4.0).max(1.0);
            last = Some((jtj, c / dof));
            break;
        }
        last = Some((jtj, c / (r0.len() as f64 - 4.0).max(1.0)));
    }
    let pp_std = last
        .and_then(|(jtj, var)| {
            let cov = jtj.try_inverse()? * var;
            Some(cov[(2, 2)].max(0.0).sqrt().max(cov[(3, 3)].max(0.0).sqrt()))
        })
        .unwrap_or(f64::INFINITY);
    (from_vec(&p, w), pp_std)
}

/// Linear self-calibration refined; `None` when ill-conditioned or implausible.
pub fn self_calibrate(
    homographies: &[Option<Matrix3<f64>>],
    width: u32,
    height: u32,
) -> Option<SharedIntrinsics> {
    let init = linear_estimate(homographies, width, height)?;
    let (s, pp_std) = refine(homographies, init, width);
    (plausible(&s, width, height) && pp_std <= MAX_PP_STD).then_some(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::augment::synthetic::procedural_camera;

    #[test]
    fn self_calibration_recovers_an_off_centre_non_square_zooming_camera() {
        let (hs, focal, pp, aspect) = procedural_camera(40, 640, 360);
        let lin = linear_estimate(&hs, 640, 360).unwrap();
        assert!(
            (lin.center.0 - pp.0).hypot(lin.center.1 - pp.1) < 5.0,
            "{lin:?}"
        );
        let s = self_calibrate(&hs, 640, 360).unwrap();
        assert!((s.center.0 - pp.0).hypot(s.center.1 - pp.1) < 1.0, "{s:?}");
        assert!((s.aspect - aspect).abs() < 0.005, "{s:?}");
        for (h, f) in hs.iter().zip(&focal) {
            let (fi, _, _) = frame_fit(h.as_ref().unwrap(), &s).unwrap();
            assert!((fi - f).abs() / f < 0.02, "{fi} vs {f}");
        }
    }

    #[test]
    fn pure_translations_and_too_few_frames_are_ill_conditioned() {
        let shift = |x: f64| Some(Matrix3::new(1.0, 0.0, x, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0));
        let hs: Vec<_> = (0..20).map(|i| shift(3.0 * i as f64)).collect();
        assert!(self_calibrate(&hs, 96, 64).is_none());
        let (hs, ..) = procedural_camera(40, 640, 360);
        assert!(self_calibrate(&hs[..3], 640, 360).is_none());
    }
}
