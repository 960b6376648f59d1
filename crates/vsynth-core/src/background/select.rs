//! Exact k-th smallest of many u8 samples, for many lanes at once.
//!
//! The answer is found bit by bit from the top: for bit `b`, count the
//! samples that agree with the answer's prefix above `b` and have a 0 at
//! `b`; if the remaining rank is below that count the bit is 0, otherwise
//! it is 1 and the count is skipped. Eight passes over the samples, each a
//! masked compare and add per sample: no branches, no histograms, and the
//! lanes are contiguous bytes so the loops vectorise.

/// Lanes solved together (one cache line per frame).
pub(crate) const LANES: usize = 64;

/// Frames counted in `u8` counters before they are flushed to `u32`.
const CHUNK: usize = 255;

/// For each lane `l < out.len()`, the `rank`-th smallest (0-based) of
/// `data[f * stride + off + l]` over frames `f < n`.
pub(crate) fn select_lanes(
    data: &[u8],
    n: usize,
    stride: usize,
    off: usize,
    rank: u32,
    out: &mut [u8],
) {
    let len = out.len();
    debug_assert!(len <= LANES && n > 0 && (rank as usize) < n);
    let mut prefix = [0u8; LANES];
    let mut k = [rank; LANES];
    for bit in (0..8u32).rev() {
        let mask: u8 = 0xFF << bit;
        let mut count = [0u32; LANES];
        let mut start = 0;
        while start < n {
            let end = (start + CHUNK).min(n);
            let mut c8 = [0u8; LANES];
            for f in start..end {
                let base = f * stride + off;
                let row = &data[base..base + len];
                for ((c, &v), &p) in c8[..len].iter_mut().zip(row).zip(&prefix[..len]) {
                    *c += u8::from(v & mask == p);
                }
            }
            for (c, &c8) in count[..len].iter_mut().zip(&c8[..len]) {
                *c += u32::from(c8);
            }
            start = end;
        }
        for ((p, kk), &c) in prefix[..len]
            .iter_mut()
            .zip(&mut k[..len])
            .zip(&count[..len])
        {
            let one = *kk >= c;
            *p |= u8::from(one) << bit;
            *kk -= if one { c } else { 0 };
        }
    }
    out.copy_from_slice(&prefix[..len]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn naive(data: &[u8], n: usize, stride: usize, off: usize, rank: u32, len: usize) -> Vec<u8> {
        (0..len)
            .map(|l| {
                let mut v: Vec<u8> = (0..n).map(|f| data[f * stride + off + l]).collect();
                v.sort_unstable();
                v[rank as usize]
            })
            .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, rng_seed: proptest::test_runner::RngSeed::Fixed(7), ..ProptestConfig::default() })]
        #[test]
        fn selection_matches_sorting_for_every_rank_and_lane_count(
            n in 1usize..600,
            len in 1usize..=LANES,
            seed in any::<u64>(),
            narrow in any::<bool>(),
        ) {
            let stride = LANES + 3;
            let mut s = seed | 1;
            let data: Vec<u8> = (0..n * stride + LANES).map(|_| {
                s ^= s << 13; s ^= s >> 7; s ^= s << 17;
                // Narrow value ranges make many ties, the hard case for rank bookkeeping.
                if narrow { 100 + (s % 4) as u8 } else { s as u8 }
            }).collect();
            for rank in [0, (n as u32 - 1) / 2, n as u32 - 1] {
                let mut out = vec![0u8; len];
                select_lanes(&data, n, stride, 2, rank, &mut out);
                prop_assert_eq!(out, naive(&data, n, stride, 2, rank, len));
            }
        }
    }
}
