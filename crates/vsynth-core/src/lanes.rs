//! Byte-lane kernels: sixteen colour samples compared with one colour in a
//! few SSE2 instructions (x86-64's baseline, so no runtime detection), with
//! a portable fallback that gives the same bits. The multi-modal background
//! test of the panorama crate (thesis §4.3.5) screens every observation of
//! a neighbourhood with [`near_mask`]; the crate itself forbids `unsafe`.

/// Samples per call.
pub const LANES: usize = 16;

/// Bit `i` set where sample `i` of the planes `r`, `g`, `b` is within
/// `reach[c]` of `p[c]` in every channel (`|v − p| ≤ reach`, integer).
#[inline]
pub fn near_mask(
    r: &[u8; LANES],
    g: &[u8; LANES],
    b: &[u8; LANES],
    p: [u8; 3],
    reach: [u8; 3],
) -> u16 {
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    {
        sse2::near_mask(r, g, b, p, reach)
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
    {
        portable_near_mask(r, g, b, p, reach)
    }
}

/// [`near_mask`] lane by lane.
#[cfg_attr(all(target_arch = "x86_64", target_feature = "sse2"), allow(dead_code))]
fn portable_near_mask(
    r: &[u8; LANES],
    g: &[u8; LANES],
    b: &[u8; LANES],
    p: [u8; 3],
    reach: [u8; 3],
) -> u16 {
    let mut m = 0u16;
    for i in 0..LANES {
        let near = r[i].abs_diff(p[0]) <= reach[0]
            && g[i].abs_diff(p[1]) <= reach[1]
            && b[i].abs_diff(p[2]) <= reach[2];
        m |= u16::from(near) << i;
    }
    m
}

#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
mod sse2 {
    use super::LANES;
    use std::arch::x86_64::*;

    #[inline]
    pub fn near_mask(
        r: &[u8; LANES],
        g: &[u8; LANES],
        b: &[u8; LANES],
        p: [u8; 3],
        reach: [u8; 3],
    ) -> u16 {
        // SAFETY: SSE2 is enabled for this target (the cfg above); the loads
        // read exactly the 16 bytes of each array (unaligned loads).
        unsafe {
            let over = |plane: &[u8; LANES], c: usize| {
                let v = _mm_loadu_si128(plane.as_ptr().cast());
                let q = _mm_set1_epi8(p[c] as i8);
                let d = _mm_or_si128(_mm_subs_epu8(v, q), _mm_subs_epu8(q, v));
                _mm_subs_epu8(d, _mm_set1_epi8(reach[c] as i8))
            };
            let all = _mm_or_si128(_mm_or_si128(over(r, 0), over(g, 1)), over(b, 2));
            _mm_movemask_epi8(_mm_cmpeq_epi8(all, _mm_setzero_si128())) as u16
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    #[test]
    fn the_mask_equals_the_lane_by_lane_comparison_on_random_samples() {
        let mut rng = SplitMix64::new(16);
        let mut set = 0u32;
        for _ in 0..2000 {
            let plane = |rng: &mut SplitMix64| {
                let mut a = [0u8; LANES];
                for v in &mut a {
                    *v = rng.below(256) as u8;
                }
                a
            };
            let (r, g, b) = (plane(&mut rng), plane(&mut rng), plane(&mut rng));
            let p = [0, 1, 2].map(|_| rng.below(256) as u8);
            let reach = [0, 1, 2].map(|_| [0, 1, 40, 120, 255][rng.below(5)] as u8);
            let m = near_mask(&r, &g, &b, p, reach);
            assert_eq!(m, portable_near_mask(&r, &g, &b, p, reach));
            set += m.count_ones();
        }
        // Both outcomes occur (the comparison is not vacuous).
        assert!(set > 1000 && set < 2000 * 16 - 1000, "{set}");
    }

    #[test]
    fn a_sample_exactly_at_the_reach_is_near_and_one_beyond_is_not() {
        let mut r = [100u8; LANES];
        r[3] = 110;
        r[4] = 111;
        r[5] = 90;
        r[6] = 89;
        let g = [7u8; LANES];
        let b = [250u8; LANES];
        let m = near_mask(&r, &g, &b, [100, 7, 250], [10, 0, 5]);
        assert_eq!(m, !((1 << 4) | (1 << 6)));
    }
}
