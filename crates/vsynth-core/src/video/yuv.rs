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

/// Decode one Y'CbCr sample triple to RGB (rounded to nearest); the
/// reference for [`decode_row`].
#[cfg(test)]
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

/// Fixed-point (16.16) encode coefficients, BT.601 limited range.
const YR: i32 = 16_829; // 0.256788
const YG: i32 = 33_039; // 0.504129
const YB: i32 = 6_416; // 0.097906
const UR: i32 = -9_714; // -0.148223
const UG: i32 = -19_070; // -0.290993
const UB: i32 = 28_784; // 0.439216 (also VR)
const VG: i32 = -24_103; // -0.367788
const VB: i32 = -4_681; // -0.071427

/// Luma of an RGB pixel (rounded to nearest).
#[inline]
pub(crate) fn rgb_to_y(r: u8, g: u8, b: u8) -> u8 {
    let acc = YR * i32::from(r) + YG * i32::from(g) + YB * i32::from(b);
    (16 + ((acc + 32_768) >> 16)).clamp(0, 255) as u8
}

/// Chroma (Cb, Cr) of the mean of `n` pixels whose channel sums are given.
#[inline]
pub(crate) fn rgb_sum_to_uv(sr: u32, sg: u32, sb: u32, n: u32) -> (u8, u8) {
    let (r, g, b, n) = (sr as i32, sg as i32, sb as i32, n.max(1) as i32);
    let u = (UR * r + UG * g + UB * b) / n;
    let v = (UB * r + VG * g + VB * b) / n;
    (
        (128 + ((u + 32_768) >> 16)).clamp(0, 255) as u8,
        (128 + ((v + 32_768) >> 16)).clamp(0, 255) as u8,
    )
}

/// Chroma (Cb, Cr) of one RGB pixel.
#[cfg(test)]
pub(crate) fn rgb_to_uv(r: u8, g: u8, b: u8) -> (u8, u8) {
    rgb_sum_to_uv(r.into(), g.into(), b.into(), 1)
}

/// Decode one row of luma with per-pixel chroma (`step` = 1) or chroma
/// shared by horizontal pairs (`step` = 2) into interleaved RGB. Empty
/// chroma means grey (mono). The chroma terms are computed once per sample.
pub(crate) fn decode_row(luma: &[u8], u: &[u8], v: &[u8], step: usize, out: &mut [u8]) {
    let step = step.max(1);
    if u.is_empty() || v.is_empty() {
        for (px, &l) in out.chunks_exact_mut(3).zip(luma) {
            let g = clamp_u8(((i32::from(l) - 16) * KY + 32_768) >> 16);
            px.copy_from_slice(&[g, g, g]);
        }
        return;
    }
    let groups = out
        .chunks_mut(3 * step)
        .zip(luma.chunks(step))
        .zip(u.iter().zip(v));
    for ((px, ls), (&cu, &cv)) in groups {
        let (uu, vv) = (i32::from(cu) - 128, i32::from(cv) - 128);
        let (dr, dg, db) = (KRV * vv, -KGU * uu - KGV * vv, KBU * uu);
        for (p, &l) in px.chunks_exact_mut(3).zip(ls) {
            let yy = (i32::from(l) - 16) * KY + 32_768;
            p[0] = clamp_u8((yy + dr) >> 16);
            p[1] = clamp_u8((yy + dg) >> 16);
            p[2] = clamp_u8((yy + db) >> 16);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limited_range_black_white_and_primaries_map_as_bt601() {
        assert_eq!(yuv_to_rgb(16, 128, 128), [0, 0, 0]);
        assert_eq!(yuv_to_rgb(235, 128, 128), [255, 255, 255]);
        assert_eq!(rgb_to_y(255, 255, 255), 235);
        assert_eq!(rgb_to_y(0, 0, 0), 16);
        assert_eq!(rgb_to_uv(255, 255, 255), (128, 128));
        // Pure red: Y=81, Cb=90, Cr=240 in BT.601 limited range.
        assert_eq!(rgb_to_y(255, 0, 0), 81);
        assert_eq!(rgb_to_uv(255, 0, 0), (90, 240));
        assert_eq!(rgb_sum_to_uv(4 * 255, 0, 0, 4), (90, 240));
        let back = yuv_to_rgb(81, 90, 240);
        assert!(back[0] >= 253 && back[1] <= 2 && back[2] <= 2, "{back:?}");
    }

    #[test]
    fn row_decoding_matches_the_per_pixel_reference_for_all_layouts() {
        let luma: Vec<u8> = (0..7).map(|i| 10 + i * 37).collect();
        let (u, v) = ([0u8, 90, 200, 255], [255u8, 30, 128, 7]);
        let mut out = [0u8; 21];
        decode_row(&luma, &u, &v, 2, &mut out);
        for (x, px) in out.chunks(3).enumerate() {
            assert_eq!(px, yuv_to_rgb(luma[x], u[x / 2], v[x / 2]));
        }
        let (u1, v1): (Vec<u8>, Vec<u8>) = (0..7).map(|i| (i * 40, 255 - i * 30)).unzip();
        decode_row(&luma, &u1, &v1, 1, &mut out);
        for (x, px) in out.chunks(3).enumerate() {
            assert_eq!(px, yuv_to_rgb(luma[x], u1[x], v1[x]));
        }
        decode_row(&luma, &[], &[], 1, &mut out);
        for (x, px) in out.chunks(3).enumerate() {
            assert_eq!(px, yuv_to_rgb(luma[x], 128, 128));
        }
    }

    #[test]
    fn encoding_then_decoding_any_colour_stays_within_two_levels() {
        for r in (0..=255).step_by(15) {
            for g in (0..=255).step_by(15) {
                for b in (0..=255).step_by(15) {
                    let (u, v) = rgb_to_uv(r as u8, g as u8, b as u8);
                    let out = yuv_to_rgb(rgb_to_y(r as u8, g as u8, b as u8), u, v);
                    for (o, i) in out.iter().zip([r, g, b]) {
                        assert!((i32::from(*o) - i).abs() <= 2, "{r},{g},{b} -> {out:?}");
                    }
                }
            }
        }
    }
}
