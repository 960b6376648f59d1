//! A tiny seeded generator (SplitMix64) so every pipeline's random choices
//! (RANSAC samples, procedural scenes, synthetic traffic) are reproducible
//! without an RNG dependency.

/// SplitMix64 (Steele, Lea & Flood 2014): fast, seedable, good enough for
/// sampling, textures and noise. The same seed always gives the same stream.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator whose first output follows state `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64 random bits.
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

    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Standard normal (Box–Muller on [`unit`](Self::unit)).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.unit().max(1e-300);
        let u2 = self.unit();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Uniform in `[0, 1)` as `f32` with 24 random bits (texture noise).
    pub fn unit_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Standard normal as `f32` (Box–Muller on [`unit_f32`](Self::unit_f32)).
    pub fn normal_f32(&mut self) -> f32 {
        let u1 = 1.0 - self.unit_f32(); // (0, 1], so ln is finite
        let u2 = self.unit_f32();
        (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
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

    #[test]
    fn the_stream_is_the_published_splitmix64_sequence() {
        // Reference outputs of SplitMix64 seeded with 0 (Vigna's splitmix64.c).
        let mut r = SplitMix64::new(0);
        assert_eq!(r.next_u64(), 0xe220_a839_7b1d_cdaf);
        assert_eq!(r.next_u64(), 0x6e78_9e6a_a1b9_65f4);
    }

    #[test]
    fn normals_have_zero_mean_and_unit_variance() {
        let mut r = SplitMix64::new(11);
        let xs: Vec<f64> = (0..20_000).map(|_| r.normal()).collect();
        let m = xs.iter().sum::<f64>() / xs.len() as f64;
        let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(m.abs() < 0.03 && (v - 1.0).abs() < 0.05, "{m} {v}");
        let ys: Vec<f32> = (0..20_000).map(|_| r.normal_f32()).collect();
        let m = ys.iter().sum::<f32>() / ys.len() as f32;
        assert!(m.abs() < 0.03, "{m}");
        assert!((0..1000).all(|_| (0.0..1.0).contains(&r.unit_f32())));
    }
}
