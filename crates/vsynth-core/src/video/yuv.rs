//! BT.601 limited-range ("TV range") YCbCr <-> RGB, the convention ffmpeg
//! applies to Y4M, which carries no colour-matrix or range tag.

/// Fixed-point (16.16) decode coefficients: 255/219 for luma, and the
/// BT.601 chroma terms scaled by 255/224.
const KY: i32 = 76_309; // 1.164383
const KRV: i32 = 104_597; // 1.596027
const KGU: i32 = 25_675; // 0.391762
const KGV: i32 = 53_279; // 0.812968
const KBU: i32 = 132_201; // 2.017232

#[inline]
fn clamp_u8(v: i32) -> u8 {
    v.clamp(0, 255) as u8
}

/// Decode one Y'CbCr sample triple to RGB (rounded to nearest).
#[inline]
pub(crate) fn yuv_to_rgb(y: u8, u: u8, v: u8) -> [u8; 3] {
    let yy = (i32::from(y) - 16) * KY + 32_768;
    let uu = i32::from(u) - 128;
    let vv = i32::from(v) - 128;
    [
        clamp_u8((yy + KRV * vv) >> 16),
        clamp_u8((yy - KGU * uu - KGV * vv) >> 16),
        clamp_u8((yy + KBU * uu) >> 16),
    ]
}

/// Luma of an RGB triple (limited range), from f32 inputs so callers can
/// pass averages.
#[inline]
pub(crate) fn rgb_to_y(r: f32, g: f32, b: f32) -> u8 {
    let y = 16.0 + 0.256_788 * r + 0.504_129 * g + 0.097_906 * b;
    y.round().clamp(0.0, 255.0) as u8
}

/// Chroma (Cb, Cr) of an RGB triple (limited range).
#[inline]
pub(crate) fn rgb_to_uv(r: f32, g: f32, b: f32) -> (u8, u8) {
    let u = 128.0 - 0.148_223 * r - 0.290_993 * g + 0.439_216 * b;
    let v = 128.0 + 0.439_216 * r - 0.367_788 * g - 0.071_427 * b;
    (
        u.round().clamp(0.0, 255.0) as u8,
        v.round().clamp(0.0, 255.0) as u8,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limited_range_black_white_and_primaries_map_as_bt601() {
        assert_eq!(yuv_to_rgb(16, 128, 128), [0, 0, 0]);
        assert_eq!(yuv_to_rgb(235, 128, 128), [255, 255, 255]);
        assert_eq!(rgb_to_y(255.0, 255.0, 255.0), 235);
        assert_eq!(rgb_to_uv(255.0, 255.0, 255.0), (128, 128));
        // Pure red: Y=81, Cb=90, Cr=240 in BT.601 limited range.
        assert_eq!(rgb_to_y(255.0, 0.0, 0.0), 81);
        assert_eq!(rgb_to_uv(255.0, 0.0, 0.0), (90, 240));
        let back = yuv_to_rgb(81, 90, 240);
        assert!(back[0] >= 253 && back[1] <= 2 && back[2] <= 2, "{back:?}");
    }

    #[test]
    fn encoding_then_decoding_any_colour_stays_within_two_levels() {
        for r in (0..=255).step_by(15) {
            for g in (0..=255).step_by(15) {
                for b in (0..=255).step_by(15) {
                    let (rf, gf, bf) = (r as f32, g as f32, b as f32);
                    let (u, v) = rgb_to_uv(rf, gf, bf);
                    let out = yuv_to_rgb(rgb_to_y(rf, gf, bf), u, v);
                    for (o, i) in out.iter().zip([r, g, b]) {
                        assert!((i32::from(*o) - i).abs() <= 2, "{r},{g},{b} -> {out:?}");
                    }
                }
            }
        }
    }
}
