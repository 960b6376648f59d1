//! A tiny seeded generator (SplitMix64) so RANSAC runs are reproducible
//! without an RNG dependency.

/// SplitMix64 (Steele, Lea & Flood 2014): fast, seedable, good enough for sampling.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`), by multiply-shift.
    pub fn below(&mut self, n: usize) -> usize {
        (((self.next_u64() >> 32) * n as u64) >> 32) as usize
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// `k` distinct indices from `0..n` (`k ≤ n`) into `out`.
    pub fn sample_distinct(&mut self, n: usize, k: usize, out: &mut Vec<usize>) {
        out.clear();
        while out.len() < k.min(n) {
            let c = self.below(n);
            if !out.contains(&c) {
                out.push(c);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_distinct_in_range_and_reproducible() {
        let (mut a, mut b) = (SplitMix64::new(7), SplitMix64::new(7));
        let (mut va, mut vb) = (Vec::new(), Vec::new());
        for _ in 0..100 {
            a.sample_distinct(10, 4, &mut va);
            b.sample_distinct(10, 4, &mut vb);
            assert_eq!(va, vb);
            assert!(va.iter().all(|&i| i < 10));
            let mut s = va.clone();
            s.sort();
            s.dedup();
            assert_eq!(s.len(), 4);
        }
        let m: f64 = (0..10000).map(|_| a.unit()).sum::<f64>() / 10000.0;
        assert!((m - 0.5).abs() < 0.02);
    }
}
