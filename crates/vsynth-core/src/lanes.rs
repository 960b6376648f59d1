//! Byte-lane kernels: sixteen colour samples compared with one colour in a
//! few SSE2 instructions (x86-64's baseline, so no runtime detection), with
//! a portable fallback that gives the same bits. The multi-modal background
//! test of the panorama crate (thesis §4.3.5) screens every observation of
//! a neighbourhood with [`Near`]; that crate forbids `unsafe`.

/// Samples per call.
pub const LANES: usize = 16;

/// One colour and a per-channel reach, spread over the lanes once, to be
/// compared with many blocks of samples.
#[derive(Debug, Clone, Copy)]
pub struct Near {
    p: [[u8; LANES]; 3],
    reach: [[u8; LANES]; 3],
}

impl Near {
    /// The test `|v − p[c]| ≤ reach[c]` in every channel `c`.
    pub fn new(p: [u8; 3], reach: [u8; 3]) -> Self {
        Self {
            p: p.map(|v| [v; LANES]),
            reach: reach.map(|v| [v; LANES]),
        }
    }

    /// Bit `i` set where sample `i` of the planes `r`, `g`, `b` is near.
    #[inline]
    pub fn mask(&self, r: &[u8; LANES], g: &[u8; LANES], b: &[u8; LANES]) -> u16 {
        let mut diffs = [[0u8; LANES]; 3];
        self.mask_diffs(r, g, b, &mut diffs)
    }

    /// [`Near::mask`], and the per-channel absolute differences `|v − p|` of
    /// every lane in `diffs` (what a distance of the near samples is made of).
    #[inline]
    pub fn mask_diffs(
        &self,
        r: &[u8; LANES],
        g: &[u8; LANES],
        b: &[u8; LANES],
        diffs: &mut [[u8; LANES]; 3],
    ) -> u16 {
        #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
        {
            sse2::mask_diffs(self, [r, g, b], diffs)
        }
        #[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
        {
            self.portable_mask_diffs([r, g, b], diffs)
        }
    }

    /// [`Near::mask_diffs`] lane by lane.
    #[cfg_attr(all(target_arch = "x86_64", target_feature = "sse2"), allow(dead_code))]
    fn portable_mask_diffs(&self, planes: [&[u8; LANES]; 3], diffs: &mut [[u8; LANES]; 3]) -> u16 {
        let mut m = u16::MAX;
        for (c, plane) in planes.into_iter().enumerate() {
            for i in 0..LANES {
                let d = plane[i].abs_diff(self.p[c][i]);
                diffs[c][i] = d;
                if d > self.reach[c][i] {
                    m &= !(1 << i);
                }
            }
        }
        m
    }
}

#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
mod sse2 {
    use super::{Near, LANES};
    use std::arch::x86_64::*;

    #[inline]
    pub fn mask_diffs(near: &Near, planes: [&[u8; LANES]; 3], diffs: &mut [[u8; LANES]; 3]) -> u16 {
        // SAFETY: SSE2 is enabled for this target (the cfg above); every load
        // and store covers exactly one 16-byte array (unaligned accesses).
        unsafe {
            let mut over = _mm_setzero_si128();
            for c in 0..3 {
                let v = _mm_loadu_si128(planes[c].as_ptr().cast());
                let q = _mm_loadu_si128(near.p[c].as_ptr().cast());
                let d = _mm_or_si128(_mm_subs_epu8(v, q), _mm_subs_epu8(q, v));
                _mm_storeu_si128(diffs[c].as_mut_ptr().cast(), d);
                let r = _mm_loadu_si128(near.reach[c].as_ptr().cast());
                over = _mm_or_si128(over, _mm_subs_epu8(d, r));
            }
            _mm_movemask_epi8(_mm_cmpeq_epi8(over, _mm_setzero_si128())) as u16
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    #[test]
    fn the_mask_and_differences_equal_the_lane_by_lane_comparison_on_random_samples() {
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
            let near = Near::new(p, reach);
            let mut diffs = [[0u8; LANES]; 3];
            let m = near.mask_diffs(&r, &g, &b, &mut diffs);
            let mut want = 0u16;
            for i in 0..LANES {
                let ok = r[i].abs_diff(p[0]) <= reach[0]
                    && g[i].abs_diff(p[1]) <= reach[1]
                    && b[i].abs_diff(p[2]) <= reach[2];
                want |= u16::from(ok) << i;
                for (c, plane) in [r, g, b].iter().enumerate() {
                    assert_eq!(diffs[c][i], plane[i].abs_diff(p[c]));
                }
            }
            assert_eq!(m, want);
            assert_eq!(near.mask(&r, &g, &b), want);
            let mut d2 = [[0u8; LANES]; 3];
            assert_eq!(near.portable_mask_diffs([&r, &g, &b], &mut d2), want);
            assert_eq!(d2, diffs);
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
        let m = Near::new([100, 7, 250], [10, 0, 5]).mask(&r, &g, &b);
        assert_eq!(m, !((1 << 4) | (1 << 6)));
    }
}
