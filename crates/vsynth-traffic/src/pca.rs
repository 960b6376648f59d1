//! PCA for high-dimensional data by the N×N Gram matrix (thesis eq. 2.2,
//! after Matusik): with `Y` the D×N zero-mean data, `B = YᵀY = VΛVᵀ`; the
//! basis is `U = Y V Λ^-½` and the coefficients `X = Λ^½ Vᵀ`; reconstruction
//! is `y = μ + U x` (eq. 2.3).

use nalgebra::{DMatrix, SymmetricEigen};
use rayon::prelude::*;

/// How many components to keep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keep {
    /// At most this many components.
    pub k: usize,
    /// When set, the fewest components reaching this fraction of the total energy (0..1], capped by `k`.
    pub energy: Option<f64>,
}

/// A PCA model in f32.
#[derive(Debug, Clone)]
pub struct Pca {
    pub dim: usize,
    pub mean: Vec<f32>,
    /// `k` basis vectors of length `dim`.
    pub basis: Vec<Vec<f32>>,
    /// Eigenvalues of the kept components (descending).
    pub eigenvalues: Vec<f64>,
    /// Coefficients per sample: `coeffs[n][i]`.
    pub coeffs: Vec<Vec<f32>>,
}

/// Fit a PCA to `samples` (all of length D). Components with eigenvalue below
/// `1e-10·λ_max` are dropped, so `k` never exceeds the data rank.
pub fn fit(samples: &[Vec<f32>], keep: Keep) -> Pca {
    let n = samples.len();
    let dim = samples.first().map(|s| s.len()).unwrap_or(0);
    let mut mean = vec![0f64; dim];
    for s in samples {
        for (m, v) in mean.iter_mut().zip(s) {
            *m += *v as f64;
        }
    }
    let mean: Vec<f32> = mean.iter().map(|m| (*m / n.max(1) as f64) as f32).collect();
    let centred: Vec<Vec<f32>> = samples
        .par_iter()
        .map(|s| s.iter().zip(&mean).map(|(v, m)| v - m).collect())
        .collect();
    let mut gram = DMatrix::<f64>::zeros(n, n);
    let entries: Vec<(usize, usize, f64)> = (0..n)
        .into_par_iter()
        .flat_map_iter(|i| {
            let centred = &centred;
            (i..n).map(move |j| {
                let d: f64 = centred[i]
                    .iter()
                    .zip(&centred[j])
                    .map(|(a, b)| *a as f64 * *b as f64)
                    .sum();
                (i, j, d)
            })
        })
        .collect();
    for (i, j, d) in entries {
        gram[(i, j)] = d;
        gram[(j, i)] = d;
    }
    let eig = SymmetricEigen::new(gram);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let lmax = order
        .first()
        .map(|&i| eig.eigenvalues[i])
        .unwrap_or(0.0)
        .max(0.0);
    let total: f64 = order.iter().map(|&i| eig.eigenvalues[i].max(0.0)).sum();
    let mut kept = Vec::new();
    let mut acc = 0.0;
    for &i in &order {
        let l = eig.eigenvalues[i];
        if kept.len() >= keep.k || l <= 1e-10 * lmax || l <= 0.0 {
            break;
        }
        if let Some(e) = keep.energy {
            if total > 0.0 && acc / total >= e {
                break;
            }
        }
        acc += l;
        kept.push(i);
    }
    let basis: Vec<Vec<f32>> = kept
        .par_iter()
        .map(|&i| {
            let s = 1.0 / eig.eigenvalues[i].sqrt();
            let mut u = vec![0f64; dim];
            for (nn, c) in centred.iter().enumerate() {
                let v = eig.eigenvectors[(nn, i)];
                for (uu, y) in u.iter_mut().zip(c) {
                    *uu += v * *y as f64;
                }
            }
            u.iter().map(|x| (x * s) as f32).collect()
        })
        .collect();
    let coeffs: Vec<Vec<f32>> = (0..n)
        .map(|nn| {
            kept.iter()
                .map(|&i| (eig.eigenvalues[i].sqrt() * eig.eigenvectors[(nn, i)]) as f32)
                .collect()
        })
        .collect();
    Pca {
        dim,
        mean,
        eigenvalues: kept.iter().map(|&i| eig.eigenvalues[i]).collect(),
        basis,
        coeffs,
    }
}

/// `μ + Σ_i x_i·u_i` (eq. 2.3), using the first `x.len()` components.
pub fn reconstruct(mean: &[f32], basis: &[Vec<f32>], x: &[f32]) -> Vec<f32> {
    let mut y = mean.to_vec();
    for (u, c) in basis.iter().zip(x) {
        for (yy, uu) in y.iter_mut().zip(u) {
            *yy += c * uu;
        }
    }
    y
}

/// Project a sample onto the basis: `x = Uᵀ(y − μ)`.
pub fn project(mean: &[f32], basis: &[Vec<f32>], y: &[f32]) -> Vec<f32> {
    basis
        .iter()
        .map(|u| {
            u.iter()
                .zip(y)
                .zip(mean)
                .map(|((a, b), m)| a * (b - m))
                .sum()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data() -> Vec<Vec<f32>> {
        (0..12)
            .map(|n| {
                let t = n as f32;
                (0..300)
                    .map(|d| {
                        let x = d as f32 / 300.0;
                        (x * 7.0 + t * 0.3).sin()
                            + 0.3 * (x * 31.0 * (1.0 + t * 0.05)).cos()
                            + 0.05 * ((d * 7 + n * 13) % 11) as f32
                    })
                    .collect()
            })
            .collect()
    }

    fn err(p: &Pca, s: &[Vec<f32>], k: usize) -> f64 {
        s.iter()
            .zip(&p.coeffs)
            .map(|(y, x)| {
                let r = reconstruct(&p.mean, &p.basis[..k], &x[..k]);
                r.iter()
                    .zip(y)
                    .map(|(a, b)| ((a - b) as f64).powi(2))
                    .sum::<f64>()
            })
            .sum()
    }

    #[test]
    fn reconstruction_error_decreases_with_k_and_is_exact_at_full_rank() {
        let s = data();
        let p = fit(
            &s,
            Keep {
                k: 50,
                energy: None,
            },
        );
        assert_eq!(p.basis.len(), s.len() - 1, "rank of zero-mean data is N-1");
        let mut last = f64::INFINITY;
        for k in 0..=p.basis.len() {
            let e = err(&p, &s, k);
            assert!(e <= last + 1e-6, "k={k}: {e} > {last}");
            last = e;
        }
        assert!(last < 1e-6, "full-rank error {last}");
    }

    #[test]
    fn the_basis_is_orthonormal_and_projection_recovers_the_coefficients() {
        let s = data();
        let p = fit(&s, Keep { k: 5, energy: None });
        for i in 0..5 {
            for j in 0..5 {
                let d: f32 = p.basis[i].iter().zip(&p.basis[j]).map(|(a, b)| a * b).sum();
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-3);
            }
        }
        let x = project(&p.mean, &p.basis, &s[3]);
        for (a, b) in x.iter().zip(&p.coeffs[3]) {
            assert!((a - b).abs() < 1e-3);
        }
        let pe = fit(
            &s,
            Keep {
                k: 50,
                energy: Some(0.5),
            },
        );
        assert!(pe.basis.len() < p.basis.len() + 6 && !pe.basis.is_empty());
    }
}
