//! The χ² distribution with 3 degrees of freedom: CDF and its inverse, for
//! the X84 threshold of eq. 4.20.

/// erf by Abramowitz & Stegun 7.1.26 (|error| < 1.5e-7).
fn erf(x: f64) -> f64 {
    let s = x.signum();
    let x = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let y = 1.0
        - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736) * t
            + 0.254_829_592)
            * t
            * (-x * x).exp();
    s * y
}

/// P(X ≤ x) for X ~ χ²₃.
pub fn chi2_3_cdf(x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    erf((x / 2.0).sqrt()) - (2.0 * x / std::f64::consts::PI).sqrt() * (-x / 2.0).exp()
}

/// The `p`-quantile of χ²₃ (`0 < p < 1`), by bisection.
pub fn chi2_3_inv(p: f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 200.0f64);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if chi2_3_cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chi2_quantiles_match_published_tables() {
        // Standard table values for 3 degrees of freedom.
        for (p, q) in [(0.5, 2.366), (0.95, 7.815), (0.99, 11.345), (0.999, 16.266)] {
            assert!((chi2_3_inv(p) - q).abs() < 2e-3, "p={p}: {}", chi2_3_inv(p));
        }
    }
}
