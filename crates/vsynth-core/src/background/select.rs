//! Exact k-th smallest of many u8 samples, for many lanes at once.
//!
//! The answer is found bit by bit from the top: for bit `b`, count the
//! samples that agree with the answer's prefix above `b` and have a 0 at
//! `b`; if the remaining rank is below that count the bit is 0, otherwise
//! it is 1 and the count is skipped. Eight passes over the samples, each a
//! masked compare and add per sample: no branches, no histograms, and the
//! lanes are contiguous bytes so the loops vectorise. On x86-64 the full
//! blocks are compiled a second time for AVX2 and chosen at run time.

/// Lanes solved together: four cache lines per frame, enough for the
/// hardware to overlap the first pass's misses (measured: 64 lanes 1.34 s,
/// 128 lanes 1.1 s, 256 lanes 0.75-1.0 s for 200 frames of 1080p).
pub(crate) const LANES: usize = 256;

/// Frames counted in `u8` counters before they are flushed to `u32`.
const CHUNK: usize = 255;

/// For each lane `l < out.len()`, the `rank`-th smallest (0-based) of
/// `rows[f][off + l]` over all frames `f`. Every row must hold
/// `off + out.len()` bytes and `rank < rows.len()`.
pub(crate) fn select_lanes(rows: &[&[u8]], off: usize, rank: u32, out: &mut [u8]) {
    if out.len() == LANES && rows.iter().all(|r| r.len() >= off + LANES) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            unsafe { select_full_avx2(rows, off, rank, out) };
            return;
        }
        select_full(rows, off, rank, out);
    } else {
        select_partial(rows, off, rank, out);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn select_full_avx2(rows: &[&[u8]], off: usize, rank: u32, out: &mut [u8]) {
    select_full(rows, off, rank, out);
}

/// Full block: fixed-size arrays so counters and prefixes stay in registers.
#[inline(always)]
fn select_full(rows: &[&[u8]], off: usize, rank: u32, out: &mut [u8]) {
    let mut prefix = [0u8; LANES];
    let mut k = [rank; LANES];
    for bit in (0..8u32).rev() {
        let mask: u8 = 0xFF << bit;
        let mut count = [0u32; LANES];
        for chunk in rows.chunks(CHUNK) {
            let mut c8 = [0u8; LANES];
            for row in chunk {
                let Some(v) = row.get(off..off + LANES) else {
                    continue;
                };
                for l in 0..LANES {
                    c8[l] += u8::from(v[l] & mask == prefix[l]);
                }
            }
            for l in 0..LANES {
                count[l] += u32::from(c8[l]);
            }
        }
        for l in 0..LANES {
            let one = k[l] >= count[l];
            prefix[l] |= u8::from(one) << bit;
            k[l] -= if one { count[l] } else { 0 };
        }
    }
    out.copy_from_slice(&prefix);
}

/// Short tail block (fewer than [`LANES`] lanes): same algorithm, runtime length.
fn select_partial(rows: &[&[u8]], off: usize, rank: u32, out: &mut [u8]) {
    let len = out.len().min(LANES);
    let mut prefix = [0u8; LANES];
    let mut k = [rank; LANES];
    for bit in (0..8u32).rev() {
        let mask: u8 = 0xFF << bit;
        let mut count = [0u32; LANES];
        for row in rows {
            let Some(v) = row.get(off..off + len) else {
                continue;
            };
            for ((c, &x), &p) in count[..len].iter_mut().zip(v).zip(&prefix[..len]) {
                *c += u32::from(x & mask == p);
            }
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
    out[..len].copy_from_slice(&prefix[..len]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn naive(rows: &[&[u8]], off: usize, rank: u32, len: usize) -> Vec<u8> {
        (0..len)
            .map(|l| {
                let mut v: Vec<u8> = rows.iter().map(|r| r[off + l]).collect();
                v.sort_unstable();
                v[rank as usize]
            })
            .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 200,
            rng_seed: proptest::test_runner::RngSeed::Fixed(7),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]
        #[test]
        fn selection_matches_sorting_for_every_rank_and_lane_count(
            n in 1usize..600,
            len in 1usize..=LANES,
            seed in any::<u64>(),
            narrow in any::<bool>(),
        ) {
            let width = LANES + 3;
            let mut s = seed | 1;
            let data: Vec<u8> = (0..n * width).map(|_| {
                s ^= s << 13; s ^= s >> 7; s ^= s << 17;
                // Narrow value ranges make many ties, the hard case for rank bookkeeping.
                if narrow { 100 + (s % 4) as u8 } else { s as u8 }
            }).collect();
            let rows: Vec<&[u8]> = data.chunks(width).collect();
            for rank in [0, (n as u32 - 1) / 2, n as u32 - 1] {
                let mut out = vec![0u8; len];
                select_lanes(&rows, 2, rank, &mut out);
                prop_assert_eq!(out, naive(&rows, 2, rank, len));
            }
        }
    }
}
