//! The DP's inner loop: `min_k (prev[k] + row[k])` with its argmin, written as
//! fixed-width lane arrays so the compiler emits packed min/blend
//! instructions; an AVX2 build of the same code is picked at run time.

const LANES: usize = 16;

#[inline(always)]
fn row_min_generic(prev: &[f32], row: &[f32]) -> (f32, usize) {
    let n = prev.len().min(row.len());
    let (prev, row) = (&prev[..n], &row[..n]);
    let mut best = [f32::INFINITY; LANES];
    let mut arg = [0u32; LANES];
    let chunks = n / LANES;
    for c in 0..chunks {
        let base = c * LANES;
        let p = &prev[base..base + LANES];
        let r = &row[base..base + LANES];
        for l in 0..LANES {
            let v = p[l] + r[l];
            let take = v < best[l];
            best[l] = if take { v } else { best[l] };
            arg[l] = if take { (base + l) as u32 } else { arg[l] };
        }
    }
    let mut b = f32::INFINITY;
    let mut a = 0usize;
    for l in 0..LANES {
        if best[l] < b || (best[l] == b && (arg[l] as usize) < a) {
            b = best[l];
            a = arg[l] as usize;
        }
    }
    for k in chunks * LANES..n {
        let v = prev[k] + row[k];
        if v < b {
            b = v;
            a = k;
        }
    }
    (b, a)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn row_min_avx2(prev: &[f32], row: &[f32]) -> (f32, usize) {
    row_min_generic(prev, row)
}

/// `(min, argmin)` of `prev[k] + row[k]` (the first index on ties; `(inf, 0)` when empty).
#[inline]
pub fn row_min(prev: &[f32], row: &[f32]) -> (f32, usize) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { row_min_avx2(prev, row) };
        }
    }
    row_min_generic(prev, row)
}

/// `min_k (prev[k] + row[k])` without the argmin: a pure lane-wise minimum
/// (inlined into the caller's loop; used on short blocks).
#[inline(always)]
pub fn min_sum(prev: &[f32], row: &[f32]) -> f32 {
    const L: usize = 8;
    let n = prev.len().min(row.len());
    let (prev, row) = (&prev[..n], &row[..n]);
    let mut acc = [f32::INFINITY; L];
    let chunks = n / L;
    for c in 0..chunks {
        let p = &prev[c * L..c * L + L];
        let r = &row[c * L..c * L + L];
        for l in 0..L {
            let v = p[l] + r[l];
            acc[l] = if v < acc[l] { v } else { acc[l] };
        }
    }
    let mut b = f32::INFINITY;
    for v in acc {
        b = if v < b { v } else { b };
    }
    for k in chunks * L..n {
        let v = prev[k] + row[k];
        b = if v < b { v } else { b };
    }
    b
}

/// Index of the first `k` with `prev[k] + row[k] == value` (0 when none).
#[inline]
pub fn position_of_sum(prev: &[f32], row: &[f32], value: f32) -> usize {
    prev.iter()
        .zip(row)
        .position(|(p, r)| p + r == value)
        .unwrap_or(0)
}

#[inline(always)]
fn min_update_generic(g: &mut [f32], gi: &mut [u32], row: &[f32], p: f32, k: u32) {
    let n = g.len().min(gi.len()).min(row.len());
    let (g, gi, row) = (&mut g[..n], &mut gi[..n], &row[..n]);
    for i in 0..n {
        let v = p + row[i];
        let take = v < g[i];
        g[i] = if take { v } else { g[i] };
        gi[i] = if take { k } else { gi[i] };
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn min_update_avx2(g: &mut [f32], gi: &mut [u32], row: &[f32], p: f32, k: u32) {
    min_update_generic(g, gi, row, p, k)
}

/// `g[i] = min(g[i], p + row[i])`, recording `k` in `gi[i]` where it wins
/// (one candidate predecessor applied to a run of target states).
#[inline]
pub fn min_update(g: &mut [f32], gi: &mut [u32], row: &[f32], p: f32, k: u32) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { min_update_avx2(g, gi, row, p, k) };
        }
    }
    min_update_generic(g, gi, row, p, k)
}

/// Like [`row_min`] with a jump penalty `weight · max(0, |j − (offset + k)| − free)`.
pub fn row_min_with_jump(
    prev: &[f32],
    row: &[f32],
    offset: usize,
    j: usize,
    free: f32,
    weight: f32,
) -> (f32, usize) {
    let mut b = f32::INFINITY;
    let mut a = 0;
    for (k, (p, r)) in prev.iter().zip(row).enumerate() {
        let d = ((offset + k) as f32 - j as f32).abs();
        let v = p + r + weight * (d - free).max(0.0);
        if v < b {
            b = v;
            a = k;
        }
    }
    (b, a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_min_finds_the_minimum_and_its_first_index() {
        let prev: Vec<f32> = (0..103).map(|i| ((i * 37) % 101) as f32).collect();
        let row: Vec<f32> = (0..103).map(|i| ((i * 13) % 7) as f32 * 0.5).collect();
        let (b, a) = row_min(&prev, &row);
        let (eb, ea) = prev.iter().zip(&row).map(|(p, r)| p + r).enumerate().fold(
            (f32::INFINITY, 0),
            |acc, (i, v)| if v < acc.0 { (v, i) } else { acc },
        );
        assert_eq!((b, a), (eb, ea));
        assert_eq!(row_min(&[], &[]).0, f32::INFINITY);
        let mut g = vec![5.0f32, 1.0, 3.0];
        let mut gi = vec![0u32; 3];
        min_update(&mut g, &mut gi, &[1.0, 1.0, 1.0], 1.0, 7);
        assert_eq!((g, gi), (vec![2.0, 1.0, 2.0], vec![7, 0, 7]));
        let (jb, ja) = row_min_with_jump(&[0.0, 0.0, 0.0], &[0.0, 0.0, 0.0], 10, 10, 0.0, 1.0);
        assert_eq!((jb, ja), (0.0, 0));
    }
}
