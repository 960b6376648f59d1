//! Normalised direct linear transform [Hartley 97] and transfer errors.

use nalgebra::{DMatrix, Matrix3, SMatrix, SVector, Vector3};

use crate::optim::standardize;
use crate::CoreError;

/// `π(H·[p, 1]ᵀ)`; non-finite when `p` maps to infinity.
#[inline]
pub fn apply(h: &Matrix3<f64>, p: [f64; 2]) -> [f64; 2] {
    let v = h * Vector3::new(p[0], p[1], 1.0);
    [v.x / v.z, v.y / v.z]
}

/// One-sided transfer error `‖π(H·src) − dst‖²`.
#[inline]
pub fn transfer_error(h: &Matrix3<f64>, src: [f64; 2], dst: [f64; 2]) -> f64 {
    let q = apply(h, src);
    let e = (q[0] - dst[0]).powi(2) + (q[1] - dst[1]).powi(2);
    if e.is_finite() {
        e
    } else {
        f64::INFINITY
    }
}

/// Symmetric transfer error `‖π(H·src) − dst‖² + ‖π(H⁻¹·dst) − src‖²` (squared pixels).
#[inline]
pub fn symmetric_transfer_error(
    h: &Matrix3<f64>,
    h_inv: &Matrix3<f64>,
    src: [f64; 2],
    dst: [f64; 2],
) -> f64 {
    transfer_error(h, src, dst) + transfer_error(h_inv, dst, src)
}

/// The homography `H` with `dst ≈ π(H·src)` minimising the algebraic error
/// after Hartley normalisation of both point sets. Needs ≥ 4 pairs in general
/// position; the result is scaled so `H[(2,2)] = 1` when possible.
pub fn fit_dlt(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Result<Matrix3<f64>, CoreError> {
    if src.len() != dst.len() {
        return Err(CoreError::invalid(
            "dst.len()",
            src.len().to_string(),
            dst.len(),
        ));
    }
    if src.len() < 4 {
        return Err(CoreError::invalid(
            "correspondences",
            "at least 4",
            src.len(),
        ));
    }
    let ts = standardize(src)?;
    let td = standardize(dst)?;
    let n = src.len();
    let rows = (2 * n).max(9);
    let mut a = DMatrix::<f64>::zeros(rows, 9);
    for (k, (s, d)) in src.iter().zip(dst).enumerate() {
        let [x, y] = ts.apply(*s);
        let [u, v] = td.apply(*d);
        let r0 = 2 * k;
        let r1 = r0 + 1;
        // [0ᵀ, -xᵀ, v·xᵀ] and [xᵀ, 0ᵀ, -u·xᵀ]
        a[(r0, 3)] = -x;
        a[(r0, 4)] = -y;
        a[(r0, 5)] = -1.0;
        a[(r0, 6)] = v * x;
        a[(r0, 7)] = v * y;
        a[(r0, 8)] = v;
        a[(r1, 0)] = x;
        a[(r1, 1)] = y;
        a[(r1, 2)] = 1.0;
        a[(r1, 6)] = -u * x;
        a[(r1, 7)] = -u * y;
        a[(r1, 8)] = -u;
    }
    let svd = a.svd(false, true);
    let vt = svd
        .v_t
        .ok_or_else(|| CoreError::invalid("correspondences", "a solvable system", "SVD failed"))?;
    let sv = &svd.singular_values;
    // Index of the smallest and second-smallest singular values.
    let mut order: Vec<usize> = (0..sv.len()).collect();
    order.sort_by(|&i, &j| sv[i].total_cmp(&sv[j]));
    let (i0, i1) = (order[0], order[1]);
    if sv[i1] <= 1e-9 * sv[order[sv.len() - 1]].max(1e-300) {
        return Err(CoreError::invalid(
            "correspondences",
            "points in general position",
            "a degenerate (e.g. collinear) configuration",
        ));
    }
    let hrow = vt.row(i0);
    let hn = Matrix3::new(
        hrow[0], hrow[1], hrow[2], hrow[3], hrow[4], hrow[5], hrow[6], hrow[7], hrow[8],
    );
    let h = td.t_inv * hn * ts.t;
    Ok(normalize_scale(h))
}

/// [`fit_dlt`] for many pairs (RANSAC's re-fit on a consensus set): the
/// same algebraic least-squares solution, the eigenvector of the smallest
/// eigenvalue of the 9×9 normal matrix `AᵀA` accumulated pair by pair after
/// Hartley normalisation, instead of an SVD of the `2n × 9` matrix `A`.
/// `None` when the two smallest eigenvalues are not well separated from
/// zero (a degenerate set).
pub(crate) fn fit_dlt_normal(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    if src.len() != dst.len() || src.len() < 4 {
        return None;
    }
    let ts = standardize(src).ok()?;
    let td = standardize(dst).ok()?;
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for (s, d) in src.iter().zip(dst) {
        let [x, y] = ts.apply(*s);
        let [u, v] = td.apply(*d);
        let r0 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        let r1 = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u];
        for a in 0..9 {
            for b in a..9 {
                ata[(a, b)] += r0[a] * r0[b] + r1[a] * r1[b];
            }
        }
    }
    for a in 0..9 {
        for b in 0..a {
            ata[(a, b)] = ata[(b, a)];
        }
    }
    let eig = ata.symmetric_eigen();
    let ev = &eig.eigenvalues;
    let mut order: [usize; 9] = std::array::from_fn(|i| i);
    order.sort_by(|&i, &j| ev[i].total_cmp(&ev[j]));
    // σ = √λ: the SVD test σ₁ ≤ 1e-9 σ_max, loosened to what λ resolves.
    if ev[order[1]] <= 1e-12 * ev[order[8]].max(1e-300) {
        return None;
    }
    let h = eig.eigenvectors.column(order[0]);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let out = normalize_scale(td.t_inv * hn * ts.t);
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// The homography through exactly four pairs (RANSAC's minimal sample):
/// the same map as [`fit_dlt`] on them, found by solving the 8×8 system
/// with `Hn[2,2] = 1` after Hartley normalisation instead of an SVD.
/// `None` when the system is singular (degenerate sample).
pub(crate) fn fit_four(src: &[[f64; 2]; 4], dst: &[[f64; 2]; 4]) -> Option<Matrix3<f64>> {
    // Hartley normalisation (centroid to the origin, mean distance √2).
    fn norm(p: &[[f64; 2]; 4]) -> Option<(f64, f64, f64)> {
        let cx = (p[0][0] + p[1][0] + p[2][0] + p[3][0]) * 0.25;
        let cy = (p[0][1] + p[1][1] + p[2][1] + p[3][1]) * 0.25;
        let d: f64 = p
            .iter()
            .map(|q| ((q[0] - cx) * (q[0] - cx) + (q[1] - cy) * (q[1] - cy)).sqrt())
            .sum::<f64>()
            * 0.25;
        (d > 1e-12).then(|| (std::f64::consts::SQRT_2 / d, cx, cy))
    }
    let (ss, scx, scy) = norm(src)?;
    let (sd, dcx, dcy) = norm(dst)?;
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut b = SVector::<f64, 8>::zeros();
    for k in 0..4 {
        let (x, y) = (ss * (src[k][0] - scx), ss * (src[k][1] - scy));
        let (u, v) = (sd * (dst[k][0] - dcx), sd * (dst[k][1] - dcy));
        let (r0, r1) = (2 * k, 2 * k + 1);
        a[(r0, 0)] = x;
        a[(r0, 1)] = y;
        a[(r0, 2)] = 1.0;
        a[(r0, 6)] = -u * x;
        a[(r0, 7)] = -u * y;
        b[r0] = u;
        a[(r1, 3)] = x;
        a[(r1, 4)] = y;
        a[(r1, 5)] = 1.0;
        a[(r1, 6)] = -v * x;
        a[(r1, 7)] = -v * y;
        b[r1] = v;
    }
    let h = a.lu().solve(&b)?;
    if !h.iter().all(|v| v.is_finite()) {
        return None;
    }
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], 1.0);
    let ts = Matrix3::new(ss, 0.0, -ss * scx, 0.0, ss, -ss * scy, 0.0, 0.0, 1.0);
    let td_inv = Matrix3::new(1.0 / sd, 0.0, dcx, 0.0, 1.0 / sd, dcy, 0.0, 0.0, 1.0);
    Some(normalize_scale(td_inv * hn * ts))
}

/// Scale so `H[(2,2)] = 1` when that entry is not tiny, else to unit Frobenius norm.
pub(crate) fn normalize_scale(h: Matrix3<f64>) -> Matrix3<f64> {
    let s = h[(2, 2)];
    if s.abs() > 1e-12 * h.norm() {
        h / s
    } else {
        h / h.norm()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn random_h(p: &[f64; 8]) -> Matrix3<f64> {
        // A well-conditioned homography around the identity for 640×480 images.
        Matrix3::new(
            1.0 + 0.2 * p[0],
            0.2 * p[1],
            60.0 * p[2],
            0.2 * p[3],
            1.0 + 0.2 * p[4],
            60.0 * p[5],
            4e-4 * p[6],
            4e-4 * p[7],
            1.0,
        )
    }

    #[test]
    fn four_points_are_mapped_exactly() {
        let src = [[0.0, 0.0], [100.0, 0.0], [100.0, 80.0], [0.0, 80.0]];
        let dst = [[10.0, 5.0], [120.0, -3.0], [95.0, 90.0], [-4.0, 70.0]];
        let h = fit_dlt(&src, &dst).unwrap();
        for (s, d) in src.iter().zip(&dst) {
            let q = apply(&h, *s);
            assert!(
                (q[0] - d[0]).abs() < 1e-8 && (q[1] - d[1]).abs() < 1e-8,
                "{q:?} {d:?}"
            );
        }
    }

    #[test]
    fn collinear_points_are_rejected_as_degenerate() {
        let src = [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0], [4.0, 4.0]];
        assert!(fit_dlt(&src, &src).is_err());
        assert!(fit_dlt(&src[..3], &src[..3]).is_err());
    }

    #[test]
    fn symmetric_transfer_error_is_zero_for_exact_pairs_and_grows_with_offset() {
        let h = random_h(&[0.1, -0.2, 0.3, 0.1, 0.0, -0.4, 0.5, -0.3]);
        let hi = h.try_inverse().unwrap();
        let s = [100.0, 200.0];
        let d = apply(&h, s);
        assert!(symmetric_transfer_error(&h, &hi, s, d) < 1e-18);
        let e = symmetric_transfer_error(&h, &hi, s, [d[0] + 2.0, d[1]]);
        assert!(e > 4.0 && e < 12.0, "{e}");
    }

    proptest! {
        #[test]
        fn dlt_recovers_random_homographies_from_noiseless_points(
            p in proptest::array::uniform8(-1.0f64..1.0),
            pts in proptest::collection::vec((0.0f64..640.0, 0.0f64..480.0), 6..30)
        ) {
            let h = random_h(&p);
            let src: Vec<[f64; 2]> = pts.iter().map(|&(x, y)| [x, y]).collect();
            // Skip near-degenerate point clouds (tiny spread).
            let spread = src.iter().map(|q| (q[0] - src[0][0]).abs() + (q[1] - src[0][1]).abs()).fold(0.0, f64::max);
            prop_assume!(spread > 50.0);
            let dst: Vec<[f64; 2]> = src.iter().map(|q| apply(&h, *q)).collect();
            if let Ok(est) = fit_dlt(&src, &dst) {
                for (s, d) in src.iter().zip(&dst) {
                    let q = apply(&est, *s);
                    prop_assert!((q[0] - d[0]).abs() < 1e-6 && (q[1] - d[1]).abs() < 1e-6);
                }
                prop_assert!((est - h).norm() < 1e-6 * h.norm().max(1.0) * 100.0);
            }
        }
    }

    proptest! {
        #[test]
        fn the_four_point_solve_is_the_dlt_of_the_same_sample(
            p in proptest::array::uniform8(-1.0f64..1.0),
            q in proptest::array::uniform8(0.0f64..1.0)
        ) {
            let h = random_h(&p);
            let src = [
                [q[0] * 300.0, q[1] * 200.0],
                [340.0 + q[2] * 300.0, q[3] * 200.0],
                [340.0 + q[4] * 300.0, 260.0 + q[5] * 200.0],
                [q[6] * 300.0, 260.0 + q[7] * 200.0],
            ];
            let dst = src.map(|s| apply(&h, s));
            let a = fit_four(&src, &dst).unwrap();
            let b = fit_dlt(&src, &dst).unwrap();
            prop_assert!((a - b).norm() < 1e-8 * b.norm(), "{a} vs {b}");
        }
    }

    proptest! {
        #[test]
        fn the_normal_equation_fit_matches_the_svd_fit_on_noisy_points(
            p in proptest::array::uniform8(-1.0f64..1.0),
            pts in proptest::collection::vec((0.0f64..640.0, 0.0f64..480.0, -0.5f64..0.5, -0.5f64..0.5), 20..200)
        ) {
            let h = random_h(&p);
            let src: Vec<[f64; 2]> = pts.iter().map(|&(x, y, _, _)| [x, y]).collect();
            let spread = src.iter().map(|q| (q[0] - src[0][0]).abs() + (q[1] - src[0][1]).abs()).fold(0.0, f64::max);
            prop_assume!(spread > 100.0);
            let dst: Vec<[f64; 2]> = pts
                .iter()
                .map(|&(x, y, nx, ny)| {
                    let q = apply(&h, [x, y]);
                    [q[0] + nx, q[1] + ny]
                })
                .collect();
            let a = fit_dlt_normal(&src, &dst).unwrap();
            let b = fit_dlt(&src, &dst).unwrap();
            for q in [[0.0, 0.0], [640.0, 480.0], [320.0, 240.0]] {
                let (u, v) = (apply(&a, q), apply(&b, q));
                prop_assert!((u[0] - v[0]).hypot(u[1] - v[1]) < 1e-6, "{u:?} vs {v:?}");
            }
        }
    }

    #[test]
    fn the_normal_equation_fit_rejects_collinear_points() {
        let src: Vec<[f64; 2]> = (0..10).map(|i| [i as f64, 2.0 * i as f64]).collect();
        assert!(fit_dlt_normal(&src, &src).is_none());
    }
}
