//! Image-quality metrics shared by every pipeline: PSNR (the figure of
//! thesis §2.4, §3.5 and §4.5's comparisons) from a mean squared error.
//!
//! Callers that sum squared errors their own way (inside a mask, over a
//! model's footprint) compute the mean and call [`psnr`]; whole 8-bit buffers
//! use [`psnr_u8`].

/// PSNR in dB of a mean squared error `mse` against the signal's `peak`
/// (255 for 8-bit samples, 1 for a 0..1 scale): `10·log10(peak² / mse)`;
/// `f64::INFINITY` when `mse` is zero (identical signals).
pub fn psnr(mse: f64, peak: f64) -> f64 {
    if mse <= 0.0 {
        f64::INFINITY
    } else {
        10.0 * (peak * peak / mse).log10()
    }
}

/// Mean squared error of two equally long 8-bit buffers (0 when empty).
pub fn mse_u8(a: &[u8], b: &[u8]) -> f64 {
    if a.is_empty() {
        return 0.0;
    }
    a.iter()
        .zip(b)
        .map(|(x, y)| (f64::from(*x) - f64::from(*y)).powi(2))
        .sum::<f64>()
        / a.len() as f64
}

/// PSNR (dB, 8-bit peak) of two equally long 8-bit buffers, e.g. two frames'
/// `as_raw()`; `f64::INFINITY` when identical.
pub fn psnr_u8(a: &[u8], b: &[u8]) -> f64 {
    psnr(mse_u8(a, b), 255.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_buffers_are_infinitely_close_and_a_known_error_gives_its_decibels() {
        assert_eq!(psnr_u8(&[1, 2, 3], &[1, 2, 3]), f64::INFINITY);
        // An error of 1 on every sample: 10·log10(255²) ≈ 48.13 dB.
        let q = psnr_u8(&[10, 20, 30, 40], &[11, 19, 31, 39]);
        assert!((q - 48.130_803_608).abs() < 1e-6, "{q}");
        // A 0..1 scale: mse 0.01 is 20 dB.
        assert!((psnr(0.01, 1.0) - 20.0).abs() < 1e-12);
    }

    #[test]
    fn a_larger_error_gives_a_lower_psnr() {
        assert!(psnr(4.0, 255.0) < psnr(1.0, 255.0));
        assert_eq!(mse_u8(&[], &[]), 0.0);
    }
}
