//! Autoregressive extrapolation of PCA coefficients (thesis §2.3.1.4, after
//! Fitzgibbon and Schneider & Neumaier's ARfit): per coefficient an AR(p) model
//! with intercept, `x_t = w + Σ_j a_j x_{t−j} + ε`, fitted by least squares on
//! every window of observed samples; the order p is chosen by Schwarz's
//! Bayesian criterion (SBC) over a common effective sample. Gaps are filled by
//! forecasting forward from the data before them and backward (a model fitted
//! on the reversed series) from the data after them, blended across the gap.

use nalgebra::{DMatrix, DVector};

/// A fitted AR(p) model.
#[derive(Debug, Clone, PartialEq)]
pub struct ArModel {
    pub intercept: f64,
    /// `a_1..a_p` (lag 1 first).
    pub coeffs: Vec<f64>,
    /// Residual variance.
    pub noise_var: f64,
}

impl ArModel {
    pub fn order(&self) -> usize {
        self.coeffs.len()
    }

    /// Forecast `steps` values after `history` (oldest first; needs `order()` values).
    pub fn forecast(&self, history: &[f64], steps: usize) -> Vec<f64> {
        let mut buf = history.to_vec();
        let mut out = Vec::with_capacity(steps);
        for _ in 0..steps {
            let n = buf.len();
            let mut v = self.intercept;
            for (j, a) in self.coeffs.iter().enumerate() {
                v += a * buf.get(n.wrapping_sub(j + 1)).copied().unwrap_or(0.0);
            }
            buf.push(v);
            out.push(v);
        }
        out
    }
}

fn lsq(series: &[Option<f64>], p: usize, pmax: usize) -> Option<(ArModel, usize)> {
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut rhs = Vec::new();
    for t in pmax..series.len() {
        let Some(y) = series[t] else { continue };
        let lags: Option<Vec<f64>> = (1..=pmax).map(|j| series[t - j]).collect();
        let Some(lags) = lags else { continue };
        let mut row = vec![1.0];
        row.extend_from_slice(&lags[..p]);
        rows.push(row);
        rhs.push(y);
    }
    let n = rows.len();
    if n < p + 2 {
        return None;
    }
    let a = DMatrix::from_fn(n, p + 1, |i, j| rows[i][j]);
    let b = DVector::from_vec(rhs);
    // A small ridge keeps nearly constant series solvable.
    let ata = a.transpose() * &a + DMatrix::identity(p + 1, p + 1) * 1e-9;
    let atb = a.transpose() * &b;
    let sol = ata.lu().solve(&atb)?;
    let res = &b - &a * &sol;
    let var = res.norm_squared() / n as f64;
    Some((
        ArModel {
            intercept: sol[0],
            coeffs: sol.iter().skip(1).copied().collect(),
            noise_var: var,
        },
        n,
    ))
}

/// Fit an AR model to a series with missing values, choosing the order in
/// `1..=max_order` by SBC. None when there are too few complete windows.
pub fn fit_ar(series: &[Option<f64>], max_order: usize) -> Option<ArModel> {
    // An order beyond the series length has no sample: start from there.
    let mut pmax = max_order.clamp(1, series.len().max(1));
    // Shrink the maximal order until there is a usable effective sample.
    while pmax > 1 && lsq(series, pmax, pmax).is_none_or(|(_, n)| n < 3 * (pmax + 1)) {
        pmax -= 1;
    }
    let mut best: Option<(f64, ArModel)> = None;
    for p in 1..=pmax {
        let Some((m, n)) = lsq(series, p, pmax) else {
            continue;
        };
        let sbc = (m.noise_var.max(1e-300)).ln() + (p + 1) as f64 * (n as f64).ln() / n as f64;
        if best.as_ref().is_none_or(|(b, _)| sbc < *b) {
            best = Some((sbc, m));
        }
    }
    best.map(|(_, m)| m)
}

/// Fill the missing values of `series` by forward/backward AR extrapolation
/// (blended in interior gaps). Values are clamped to the observed range widened by
/// `slack` times its width. A series with fewer than 2 observations is filled
/// with its only value (or 0).
pub fn fill_gaps(series: &[Option<f64>], max_order: usize, slack: f64) -> Vec<f64> {
    let obs: Vec<f64> = series.iter().flatten().copied().collect();
    if obs.len() < 2 {
        let v = obs.first().copied().unwrap_or(0.0);
        return vec![v; series.len()];
    }
    let lo = obs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = obs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = (lo - slack * (hi - lo), hi + slack * (hi - lo));
    let rev: Vec<Option<f64>> = series.iter().rev().copied().collect();
    let fwd = fit_ar(series, max_order);
    let bwd = fit_ar(&rev, max_order);
    let n = series.len();
    let mut out: Vec<f64> = series.iter().map(|v| v.unwrap_or(f64::NAN)).collect();
    let mut t = 0;
    while t < n {
        if series[t].is_some() {
            t += 1;
            continue;
        }
        let g0 = t;
        while t < n && series[t].is_none() {
            t += 1;
        }
        let g1 = t; // gap is g0..g1
        let len = g1 - g0;
        let before: Vec<f64> = series[..g0]
            .iter()
            .rev()
            .map_while(|v| *v)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect();
        let after: Vec<f64> = series[g1..].iter().map_while(|v| *v).collect();
        let f = match (&fwd, before.is_empty()) {
            (Some(m), false) if before.len() >= m.order() => Some(m.forecast(&before, len)),
            (_, false) => Some(vec![*before.last().unwrap_or(&0.0); len]),
            _ => None,
        };
        let b = match (&bwd, after.is_empty()) {
            (Some(m), false) if after.len() >= m.order() => {
                let hist: Vec<f64> = after.iter().rev().copied().collect();
                let mut v = m.forecast(&hist, len);
                v.reverse();
                Some(v)
            }
            (_, false) => Some(vec![after[0]; len]),
            _ => None,
        };
        for i in 0..len {
            let v = match (&f, &b) {
                (Some(f), Some(b)) => {
                    let w = (i + 1) as f64 / (len + 1) as f64;
                    (1.0 - w) * f[i] + w * b[i]
                }
                (Some(f), None) => f[i],
                (None, Some(b)) => b[i],
                (None, None) => 0.0,
            };
            out[g0 + i] = if v.is_finite() {
                v.clamp(lo, hi)
            } else {
                (lo + hi) / 2.0
            };
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ar2(n: usize) -> Vec<f64> {
        // x_t = 0.5 + 1.6 x_{t-1} − 0.8 x_{t-2} + e_t with a deterministic pseudo-random drive.
        let mut x = vec![1.0, 1.5];
        for t in 2..n {
            let h = vsynth_core::rng::SplitMix64::new(t as u64).next_u64();
            let e = ((h >> 40) as f64 / (1u64 << 24) as f64 - 0.5) * 0.2;
            x.push(0.5 + 1.6 * x[t - 1] - 0.8 * x[t - 2] + e);
        }
        x
    }

    fn damped(n: usize) -> Vec<f64> {
        // Noise-free AR(2) with roots of modulus 0.98: a slowly decaying oscillation around 2.
        let (r, w) = (0.98f64, 0.25f64);
        let (a1, a2) = (2.0 * r * w.cos(), -r * r);
        let mut x = vec![3.0, 3.2];
        for t in 2..n {
            x.push(2.0 * (1.0 - a1 - a2) + a1 * x[t - 1] + a2 * x[t - 2]);
        }
        x
    }

    #[test]
    fn a_known_ar2_signal_gets_order_two_and_its_coefficients() {
        let x: Vec<Option<f64>> = ar2(400).into_iter().map(Some).collect();
        let m = fit_ar(&x, 6).unwrap();
        assert_eq!(m.order(), 2, "{m:?}");
        assert!(
            (m.coeffs[0] - 1.6).abs() < 0.05 && (m.coeffs[1] + 0.8).abs() < 0.05,
            "{m:?}"
        );
    }

    #[test]
    fn extrapolating_an_ar2_signal_forward_and_backward_matches_it() {
        let truth = damped(100);
        let mut s: Vec<Option<f64>> = truth.iter().copied().map(Some).collect();
        for v in s.iter_mut().skip(85) {
            *v = None;
        }
        for v in s.iter_mut().take(10) {
            *v = None;
        }
        let f = fill_gaps(&s, 6, 0.5);
        for t in (0..10).chain(85..100) {
            assert!(
                (f[t] - truth[t]).abs() < 0.02,
                "t={t}: {} vs {}",
                f[t],
                truth[t]
            );
        }
        for t in 10..85 {
            assert_eq!(f[t], truth[t]);
        }
    }

    #[test]
    fn an_interior_gap_blends_both_directions() {
        let truth: Vec<f64> = (0..60).map(|t| (t as f64 * 0.2).sin()).collect();
        let mut s: Vec<Option<f64>> = truth.iter().copied().map(Some).collect();
        for v in s.iter_mut().take(35).skip(25) {
            *v = None;
        }
        let f = fill_gaps(&s, 4, 0.5);
        for t in 25..35 {
            assert!((f[t] - truth[t]).abs() < 0.01, "t={t}");
        }
    }
}
