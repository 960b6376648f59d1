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

/// Predecessor block size of the exact mode's lower-bound pruning.
pub const BLOCK: usize = 16;

/// One target state's exact search over the predecessor blocks outside its
/// own block (see [`block_search`]).
pub struct BlockSearch<'a> {
    /// `Prev'` for upward steps (`k < j`) and downward steps (`k > j`), length S.
    pub prev_up: &'a [f32],
    pub prev_dn: &'a [f32],
    /// `C(S_j, S_·)`, length S.
    pub row: &'a [f32],
    /// Per block: `min Prev'` (up and down) and `min C(S_j, ·)`, length `S / BLOCK` rounded up.
    pub pmin_up: &'a [f32],
    pub pmin_dn: &'a [f32],
    pub row_block_min: &'a [f32],
    /// The block holding `j` (already scanned by the caller).
    pub own_block: usize,
    /// A block to scan first (e.g. the one holding the best predecessor of
    /// `j − 1`, usually near `j`'s); `usize::MAX` for none.
    pub hint: usize,
}

/// Exact `min_k (Prev'[k] + C(S_j, S_k))` over every block but `own_block`,
/// improving `(best, bk)` in place: a block is scanned only if its lower bound
/// `min Prev' + min C` beats the best so far: the hinted block first, then the
/// one with the lowest bound, then the rest in order.
/// `lbuf` is scratch of at least the block count. Returns the number of
/// `(j, k)` pairs evaluated (block bounds excluded).
///
/// Ties keep the earlier candidate in scan order, the same for every implementation.
#[inline]
pub fn block_search(a: &BlockSearch<'_>, lbuf: &mut [f32], best: &mut f32, bk: &mut usize) -> u64 {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { block_search_avx2(a, lbuf, best, bk) };
        }
    }
    block_search_generic(a, lbuf, best, bk)
}

/// Fill `lbuf[..nb]` with the per-block lower bounds (`inf` for the own block).
#[inline(always)]
fn block_bounds(a: &BlockSearch<'_>, lbuf: &mut [f32]) -> usize {
    let nb = a.row_block_min.len();
    let bj = a.own_block.min(nb);
    let lbuf = &mut lbuf[..nb];
    for ((l, p), m) in lbuf[..bj]
        .iter_mut()
        .zip(&a.pmin_up[..bj])
        .zip(&a.row_block_min[..bj])
    {
        *l = p + m;
    }
    if bj < nb {
        lbuf[bj] = f32::INFINITY;
        for ((l, p), m) in lbuf[bj + 1..]
            .iter_mut()
            .zip(&a.pmin_dn[bj + 1..nb])
            .zip(&a.row_block_min[bj + 1..nb])
        {
            *l = p + m;
        }
    }
    nb
}

/// The predecessors of block `b`: `(first k, Prev' slice, C slice)`.
#[inline(always)]
fn block_slices<'a>(a: &BlockSearch<'a>, b: usize) -> (usize, &'a [f32], &'a [f32]) {
    let s = a.row.len();
    let (lo, hi) = (b * BLOCK, ((b + 1) * BLOCK).min(s));
    let pr = if b < a.own_block {
        &a.prev_up[lo..hi]
    } else {
        &a.prev_dn[lo..hi]
    };
    (lo, pr, &a.row[lo..hi])
}

#[inline(always)]
fn block_search_generic(
    a: &BlockSearch<'_>,
    lbuf: &mut [f32],
    best: &mut f32,
    bk: &mut usize,
) -> u64 {
    let nb = block_bounds(a, lbuf);
    let mut evals = 0u64;
    let mut scan = |b: usize, best: &mut f32, bk: &mut usize| {
        let (lo, pr, r) = block_slices(a, b);
        let v = min_sum(pr, r);
        evals += pr.len() as u64;
        if v < *best {
            *best = v;
            *bk = lo + position_of_sum(pr, r, v);
        }
    };
    if a.hint < nb && lbuf[a.hint] < *best {
        scan(a.hint, best, bk);
        lbuf[a.hint] = f32::INFINITY;
    }
    let (mut fb, mut fl) = (usize::MAX, f32::INFINITY);
    for (b, &l) in lbuf[..nb].iter().enumerate() {
        if l < fl {
            fl = l;
            fb = b;
        }
    }
    if fb != usize::MAX && fl < *best {
        scan(fb, best, bk);
        lbuf[fb] = f32::INFINITY;
    }
    for (b, &l) in lbuf[..nb].iter().enumerate() {
        if l < *best {
            scan(b, best, bk);
        }
    }
    evals
}

/// AVX2 [`block_search`]: the bounds are compared eight at a time into a bit
/// mask and only the set bits are visited; a full block is two vectors whose
/// minimum is reduced horizontally only when some lane beats `best`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn block_search_avx2(
    a: &BlockSearch<'_>,
    lbuf: &mut [f32],
    best: &mut f32,
    bk: &mut usize,
) -> u64 {
    use std::arch::x86_64::*;
    const _: () = assert!(BLOCK == 16);
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn hmin(x: __m256) -> f32 {
        let m = _mm_min_ps(_mm256_castps256_ps128(x), _mm256_extractf128_ps::<1>(x));
        let m = _mm_min_ps(m, _mm_movehl_ps(m, m));
        let m = _mm_min_ss(m, _mm_shuffle_ps::<0b01>(m, m));
        _mm_cvtss_f32(m)
    }
    let nb = block_bounds(a, lbuf);
    let lbuf = &mut lbuf[..nb];
    let s = a.row.len();
    let mut evals = 0u64;
    let (up, dn, row) = (a.prev_up.as_ptr(), a.prev_dn.as_ptr(), a.row.as_ptr());
    let mut scan = |b: usize, best: &mut f32, bk: &mut usize| {
        let lo = b * BLOCK;
        if lo + BLOCK <= s {
            evals += BLOCK as u64;
            let pp = if b < a.own_block { up } else { dn }.add(lo);
            let rp = row.add(lo);
            let v0 = _mm256_add_ps(_mm256_loadu_ps(pp), _mm256_loadu_ps(rp));
            let v1 = _mm256_add_ps(_mm256_loadu_ps(pp.add(8)), _mm256_loadu_ps(rp.add(8)));
            let m = _mm256_min_ps(v0, v1);
            if _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(m, _mm256_set1_ps(*best))) != 0 {
                let v = hmin(m);
                let vv = _mm256_set1_ps(v);
                let e0 = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(v0, vv)) as u32;
                let e1 = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(v1, vv)) as u32;
                *best = v;
                *bk = lo + (e0 | (e1 << 8)).trailing_zeros() as usize;
            }
        } else {
            let (lo, pr, r) = block_slices(a, b);
            evals += pr.len() as u64;
            let v = min_sum(pr, r);
            if v < *best {
                *best = v;
                *bk = lo + position_of_sum(pr, r, v);
            }
        }
    };
    if a.hint < nb && lbuf[a.hint] < *best {
        scan(a.hint, best, bk);
        lbuf[a.hint] = f32::INFINITY;
    }
    // Then the most promising block, so `best` drops early.
    let lp = lbuf.as_ptr();
    let full = nb / 8 * 8;
    let mut acc = _mm256_set1_ps(f32::INFINITY);
    let mut i = 0;
    while i < full {
        acc = _mm256_min_ps(acc, _mm256_loadu_ps(lp.add(i)));
        i += 8;
    }
    let mut fl = hmin(acc);
    for &l in &lbuf[full..] {
        fl = if l < fl { l } else { fl };
    }
    if fl < *best {
        let fv = _mm256_set1_ps(fl);
        let mut fb = usize::MAX;
        let mut i = 0;
        while i < full {
            let e = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(_mm256_loadu_ps(lp.add(i)), fv));
            if e != 0 {
                fb = i + e.trailing_zeros() as usize;
                break;
            }
            i += 8;
        }
        if fb == usize::MAX {
            fb = full + lbuf[full..].iter().position(|&l| l == fl).unwrap_or(0);
        }
        scan(fb, best, bk);
        lbuf[fb] = f32::INFINITY;
    }
    let lp = lbuf.as_ptr();
    let mut base = 0;
    while base < nb {
        let mut m = if base + 8 <= nb {
            _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(
                _mm256_loadu_ps(lp.add(base)),
                _mm256_set1_ps(*best),
            )) as u32
        } else {
            let mut m = 0u32;
            for (o, &l) in lbuf[base..].iter().enumerate() {
                m |= ((l < *best) as u32) << o;
            }
            m
        };
        while m != 0 {
            let b = base + m.trailing_zeros() as usize;
            m &= m - 1;
            if *lp.add(b) < *best {
                scan(b, best, bk);
            }
        }
        base += 8;
    }
    evals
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

    #[test]
    fn block_search_finds_the_exact_minimum_outside_the_own_block_in_every_build() {
        let mut h = 0x9E37_79B9u32;
        let mut rnd = move || {
            h ^= h << 13;
            h ^= h >> 17;
            h ^= h << 5;
            (h >> 8) as f32 / (1u32 << 24) as f32
        };
        for s in [16usize, 100, 257, 600] {
            let nb = s.div_ceil(BLOCK);
            let prev_up: Vec<f32> = (0..s).map(|_| 3.0 * rnd()).collect();
            let mut prev_dn: Vec<f32> = prev_up.iter().map(|p| p + 0.5 * rnd()).collect();
            prev_dn[s / 3] = f32::INFINITY;
            let row: Vec<f32> = (0..s).map(|_| 2.0 * rnd()).collect();
            let bmin = |v: &[f32], b: usize| {
                v[b * BLOCK..((b + 1) * BLOCK).min(s)]
                    .iter()
                    .copied()
                    .fold(f32::INFINITY, f32::min)
            };
            let pmin_up: Vec<f32> = (0..nb).map(|b| bmin(&prev_up, b)).collect();
            let pmin_dn: Vec<f32> = (0..nb).map(|b| bmin(&prev_dn, b)).collect();
            let row_block_min: Vec<f32> = (0..nb).map(|b| bmin(&row, b)).collect();
            for j in [0, s / 2, s - 1] {
                let a = BlockSearch {
                    prev_up: &prev_up,
                    prev_dn: &prev_dn,
                    row: &row,
                    pmin_up: &pmin_up,
                    pmin_dn: &pmin_dn,
                    row_block_min: &row_block_min,
                    own_block: j / BLOCK,
                    hint: [usize::MAX, 0, nb - 1, nb][j % 4],
                };
                let (lo, hi) = (j / BLOCK * BLOCK, ((j / BLOCK + 1) * BLOCK).min(s));
                let mut want = (f32::INFINITY, usize::MAX);
                for k in (0..s).filter(|k| !(lo..hi).contains(k)) {
                    let v = if k < j { prev_up[k] } else { prev_dn[k] } + row[k];
                    if v < want.0 {
                        want = (v, k);
                    }
                }
                for start in [f32::INFINITY, want.0 + 0.01] {
                    let mut lbuf = vec![0.0; nb];
                    let (mut b1, mut k1) = (start, usize::MAX);
                    let (mut b2, mut k2) = (start, usize::MAX);
                    let e1 = block_search(&a, &mut lbuf, &mut b1, &mut k1);
                    let e2 = block_search_generic(&a, &mut lbuf, &mut b2, &mut k2);
                    assert_eq!((b1, k1), want, "s {s} j {j}");
                    assert_eq!((b1, k1, e1), (b2, k2, e2), "s {s} j {j}");
                }
            }
        }
    }
}
