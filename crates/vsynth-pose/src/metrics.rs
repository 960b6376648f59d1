//! Image-quality metrics inside a mask: PSNR and SSIM (7×7 box windows on luma).

use image::RgbImage;
use vsynth_core::geometry::BinaryMask;

/// PSNR (dB, 8-bit peak) of `a` vs `b` over the pixels where `mask` is set
/// (RGB mean squared error); `f64::INFINITY` when identical, NaN for an empty mask.
pub fn psnr_masked(a: &RgbImage, b: &RgbImage, mask: &BinaryMask) -> f64 {
    let (mut se, mut n) = (0f64, 0usize);
    for (k, &m) in mask.data.iter().enumerate() {
        if !m {
            continue;
        }
        let (x, y) = ((k % mask.width) as u32, (k / mask.width) as u32);
        let (p, q) = (a.get_pixel(x, y), b.get_pixel(x, y));
        for c in 0..3 {
            se += (p[c] as f64 - q[c] as f64).powi(2);
        }
        n += 3;
    }
    if n == 0 {
        return f64::NAN;
    }
    vsynth_core::metrics::psnr(se / n as f64, 255.0)
}

/// Mean SSIM of the luma of `a` vs `b` over 7×7 windows centred on mask pixels.
pub fn ssim_masked(a: &RgbImage, b: &RgbImage, mask: &BinaryMask) -> f64 {
    let (w, h) = (mask.width, mask.height);
    let luma = |img: &RgbImage| -> Vec<f64> {
        img.pixels()
            .map(|p| 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64)
            .collect()
    };
    let (la, lb) = (luma(a), luma(b));
    let (c1, c2) = ((0.01f64 * 255.0).powi(2), (0.03f64 * 255.0).powi(2));
    let (mut s, mut n) = (0f64, 0usize);
    for y in 3..h.saturating_sub(3) {
        for x in 3..w.saturating_sub(3) {
            if !mask.get(x, y) {
                continue;
            }
            let (mut ma, mut mb, mut va, mut vb, mut cov) = (0f64, 0f64, 0f64, 0f64, 0f64);
            for yy in y - 3..=y + 3 {
                for xx in x - 3..=x + 3 {
                    let (p, q) = (la[yy * w + xx], lb[yy * w + xx]);
                    ma += p;
                    mb += q;
                    va += p * p;
                    vb += q * q;
                    cov += p * q;
                }
            }
            let k = 49.0;
            let (ma, mb) = (ma / k, mb / k);
            let (va, vb, cov) = (va / k - ma * ma, vb / k - mb * mb, cov / k - ma * mb);
            s += ((2.0 * ma * mb + c1) * (2.0 * cov + c2))
                / ((ma * ma + mb * mb + c1) * (va + vb + c2));
            n += 1;
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;

    #[test]
    fn psnr_and_ssim_are_perfect_on_identical_images_and_drop_with_noise() {
        let a = RgbImage::from_fn(32, 32, |x, y| Rgb([(x * 7) as u8, (y * 5) as u8, 90]));
        let mut b = a.clone();
        let m = BinaryMask::new(32, 32, true);
        assert!(psnr_masked(&a, &b, &m).is_infinite());
        assert!((ssim_masked(&a, &b, &m) - 1.0).abs() < 1e-9);
        for (x, y, p) in b.enumerate_pixels_mut() {
            if (x + y) % 2 == 0 {
                p[0] = p[0].saturating_add(10);
            }
        }
        // Half the red samples off by 10: MSE = 100 / 6 → 35.9 dB.
        let ps = psnr_masked(&a, &b, &m);
        assert!(
            (ps - 10.0 * (255.0f64.powi(2) * 6.0 / 100.0).log10()).abs() < 0.3,
            "{ps}"
        );
        assert!(ssim_masked(&a, &b, &m) < 0.999);
    }
}
