//! The beam rows of the pruned DP ([`super::dp`], `DpMode::Pruned` with
//! `states > 0` and a symmetric `C(S_j, S_k)`).
//!
//! A beam row keeps as states only the `states` source frames matching target
//! `i` best plus the successors `k..=k+3` of the candidate predecessors (the
//! `K` finite `Prev` with the lowest value), a few hundred of `S`. Everything
//! per row is proportional to that set, not to `S`:
//!
//! * the candidates are selected among the previous row's states (kept as a
//!   bit set), by `select_nth_unstable` on packed `(Prev bits, k)` keys;
//! * the states are a bit set of `S` bits (no sorting, no hashing); each
//!   64-state word is one task of the row, a zero byte (8 states) is skipped;
//! * a non-empty byte is solved as 8 lanes at once: the repetition, every
//!   candidate (8 contiguous costs of row `k`, by symmetry `C(S_j,S_k)` for
//!   the 8 `j`), the neighbours `j±1..3` (precomputed diagonals of the cost
//!   matrix, shifted `Prev'` loads) and the 4 most similar frames;
//! * the `states` best matches of each target frame are computed for 64
//!   target rows at a time in parallel, by a sampled threshold and a selection
//!   over the few hundred frames below it.
//!
//! The predecessors tried and the tie rule (earlier in the order repeat,
//! candidates by increasing `k`, `j−3..j+3`, similar frames) are those of the
//! row-at-a-time formulation, so the result is the same DP.

use rayon::prelude::*;

use super::cost::CostMatrix;

/// States solved together (one AVX2 vector of `f32`).
const LANES: usize = 8;
/// Neighbours `j±1..=NEAR` offered to every state.
pub(super) const NEAR: usize = 3;
/// Most similar source frames per source frame offered to every state.
pub(super) const KNN: usize = 4;
/// Offsets of the neighbours in the order they are tried (increasing `k`).
const OFFSETS: [isize; 2 * NEAR] = [-3, -2, -1, 1, 2, 3];
/// 64-state words per rayon task.
const MIN_WORDS_PER_TASK: usize = 16;
/// Target rows whose best matches are selected together (in parallel).
pub(super) const STATE_BATCH: usize = 64;

/// Per-problem tables of the beam rows (built once per solve).
pub(super) struct BeamTables {
    s: usize,
    /// `s` rounded up to a whole number of lanes.
    s8: usize,
    /// `band[d * s8 + j] = C(S_j, S_{j + OFFSETS[d]})` (inf out of range).
    band: Vec<f32>,
    /// `knn_k[c * s8 + j]`: the `c`-th most similar frame to `j`, `knn_m` its cost (inf if none).
    knn_k: Vec<u32>,
    knn_m: Vec<f32>,
    /// `C(S_j, S_j)`, padded to `s8`.
    diag: Vec<f32>,
}

impl BeamTables {
    pub(super) fn new(sc: &CostMatrix, knn: &[u32]) -> Self {
        let s = sc.rows;
        let s8 = s.div_ceil(LANES) * LANES;
        let mut band = vec![f32::INFINITY; 2 * NEAR * s8];
        band.par_chunks_mut(s8).enumerate().for_each(|(d, b)| {
            for (j, v) in b.iter_mut().enumerate().take(s) {
                let k = j as isize + OFFSETS[d];
                if (0..s as isize).contains(&k) {
                    *v = sc.get(j, k as usize);
                }
            }
        });
        let mut knn_k = vec![0u32; KNN * s8];
        let mut knn_m = vec![f32::INFINITY; KNN * s8];
        for j in 0..s {
            for c in 0..KNN {
                let k = knn[j * KNN + c] as usize;
                knn_k[c * s8 + j] = k as u32;
                if k != j {
                    knn_m[c * s8 + j] = sc.get(j, k);
                }
            }
        }
        let mut diag = vec![f32::INFINITY; s8];
        for (j, d) in diag.iter_mut().enumerate().take(s) {
            *d = sc.get(j, j);
        }
        Self {
            s,
            s8,
            band,
            knn_k,
            knn_m,
            diag,
        }
    }
}

/// Buffers reused by every beam row.
pub(super) struct BeamBuffers {
    /// `Prev'` for upward / downward steps, offset by `NEAR` (inf padding both sides).
    pu: Vec<f32>,
    pd: Vec<f32>,
    keys: Vec<u64>,
    /// Candidates (increasing `k`): index, `k·S`, `Prev'` up and down.
    ck: Vec<u32>,
    coff: Vec<usize>,
    cpu: Vec<f32>,
    cpd: Vec<f32>,
    /// States of this row and of the previous one (bit sets of `S` bits).
    bits: Vec<u64>,
    prev_bits: Vec<u64>,
    /// Whether `prev_bits` holds every finite state of `Prev` (false after a non-beam row).
    pub(super) prev_valid: bool,
}

impl BeamBuffers {
    pub(super) fn new(tabs: &BeamTables) -> Self {
        let words = tabs.s.div_ceil(64);
        Self {
            pu: vec![f32::INFINITY; tabs.s8 + 2 * NEAR],
            pd: vec![f32::INFINITY; tabs.s8 + 2 * NEAR],
            keys: Vec::new(),
            ck: Vec::new(),
            coff: Vec::new(),
            cpu: Vec::new(),
            cpd: Vec::new(),
            bits: vec![0; words],
            prev_bits: vec![0; words],
            prev_valid: false,
        }
    }
}

/// The previous row of the DP.
pub(super) struct PrevRow<'a> {
    pub value: &'a [f32],
    pub run: &'a [u32],
    pub dir: &'a [i8],
}

/// The row being computed (every slice of length `S`).
pub(super) struct NextRow<'a> {
    pub value: &'a mut [f32],
    pub run: &'a mut [u32],
    pub dir: &'a mut [i8],
    pub link: &'a mut [u32],
}

/// Row parameters.
pub(super) struct RowParams<'a> {
    /// `C(T_i, S_·)` with rules and locks applied.
    pub cost: &'a [f32],
    /// The `states` best matches of target `i` (any order).
    pub states: &'a [u32],
    pub candidates: usize,
    /// `α · repeat_scale`.
    pub repeat: f32,
    pub beta: f32,
}

/// Order-preserving `u32` image of an `f32` (total order).
#[inline(always)]
fn ord_key(v: f32) -> u32 {
    let b = v.to_bits();
    if b >> 31 == 1 {
        !b
    } else {
        b | 0x8000_0000
    }
}

/// Inverse of [`ord_key`].
#[inline(always)]
fn from_ord_key(k: u32) -> f32 {
    f32::from_bits(if k >> 31 == 1 { k & 0x7fff_ffff } else { !k })
}

/// One beam row. Returns the number of `(state, predecessor)` pairs evaluated,
/// or `None` when no state of the previous row is reachable.
pub(super) fn row(
    tabs: &BeamTables,
    sc: &CostMatrix,
    prev: &PrevRow<'_>,
    rp: &RowParams<'_>,
    buf: &mut BeamBuffers,
    next: NextRow<'_>,
) -> Option<u64> {
    let s = tabs.s;
    let beta = rp.beta;
    // Prev' of every source frame (vectorised; inf stays inf).
    for (((u, d), &p), &r) in buf.pu[NEAR..NEAR + s]
        .iter_mut()
        .zip(&mut buf.pd[NEAR..NEAR + s])
        .zip(prev.value)
        .zip(prev.dir)
    {
        *u = p + if r < 0 { beta } else { 0.0 };
        *d = p + if r > 0 { beta } else { 0.0 };
    }
    // Candidates: the K finite Prev with the lowest value.
    buf.keys.clear();
    if buf.prev_valid {
        for (w, &word) in buf.prev_bits.iter().enumerate() {
            let mut m = word;
            while m != 0 {
                let k = w * 64 + m.trailing_zeros() as usize;
                m &= m - 1;
                let p = prev.value[k];
                if p.is_finite() {
                    buf.keys.push(((ord_key(p) as u64) << 32) | k as u64);
                }
            }
        }
    } else {
        for (k, &p) in prev.value.iter().enumerate() {
            if p.is_finite() {
                buf.keys.push(((ord_key(p) as u64) << 32) | k as u64);
            }
        }
    }
    if buf.keys.is_empty() {
        return None;
    }
    if rp.candidates < buf.keys.len() {
        buf.keys.select_nth_unstable(rp.candidates);
        buf.keys.truncate(rp.candidates);
    }
    buf.ck.clear();
    buf.ck.extend(buf.keys.iter().map(|&x| x as u32));
    buf.ck.sort_unstable();
    buf.coff.clear();
    buf.coff.extend(buf.ck.iter().map(|&k| k as usize * s));
    buf.cpu.clear();
    buf.cpu
        .extend(buf.ck.iter().map(|&k| buf.pu[NEAR + k as usize]));
    buf.cpd.clear();
    buf.cpd
        .extend(buf.ck.iter().map(|&k| buf.pd[NEAR + k as usize]));
    // States: the best matches of target i and the successors of the candidates.
    buf.bits.iter_mut().for_each(|w| *w = 0);
    for &j in rp.states {
        buf.bits[j as usize / 64] |= 1 << (j % 64);
    }
    for &k in &buf.ck {
        for j in k as usize..(k as usize + NEAR + 1).min(s) {
            buf.bits[j / 64] |= 1 << (j % 64);
        }
    }
    let work = std::sync::atomic::AtomicU64::new(0);
    {
        let ctx = Ctx {
            tabs,
            data: &sc.data,
            prev,
            rp,
            pu: &buf.pu,
            pd: &buf.pd,
            ck: &buf.ck,
            coff: &buf.coff,
            cpu: &buf.cpu,
            cpd: &buf.cpd,
        };
        let bits = &buf.bits;
        let per_state = (buf.ck.len() + 2 * NEAR + KNN) as u64;
        next.value
            .par_chunks_mut(64)
            .zip(next.run.par_chunks_mut(64))
            .zip(next.dir.par_chunks_mut(64))
            .zip(next.link.par_chunks_mut(64))
            .enumerate()
            .with_min_len(MIN_WORDS_PER_TASK)
            .for_each(|(w, (((nv, nr), nd), lk))| {
                let word = bits[w];
                let mut evals = 0u64;
                if word == 0 {
                    nv.fill(f32::INFINITY);
                    nr.fill(1);
                    nd.fill(0);
                    for (l, lk) in lk.iter_mut().enumerate() {
                        *lk = (w * 64 + l) as u32;
                    }
                    return;
                }
                for (b, (((nv, nr), nd), lk)) in nv
                    .chunks_mut(LANES)
                    .zip(nr.chunks_mut(LANES))
                    .zip(nd.chunks_mut(LANES))
                    .zip(lk.chunks_mut(LANES))
                    .enumerate()
                {
                    let j0 = w * 64 + b * LANES;
                    let mask = (word >> (b * LANES)) as u8;
                    let (g, gi) = if mask == 0 {
                        ([f32::INFINITY; LANES], [0; LANES])
                    } else {
                        ctx.block(j0)
                    };
                    for l in 0..nv.len() {
                        let j = j0 + l;
                        let wc = rp.cost[j];
                        if mask >> l & 1 == 1 && wc.is_finite() {
                            evals += per_state;
                            let bk = gi[l] as usize;
                            nv[l] = g[l] + wc;
                            lk[l] = bk as u32;
                            if bk == j {
                                nr[l] = prev.run[j].saturating_add(1);
                                nd[l] = prev.dir[j];
                            } else {
                                nr[l] = 1;
                                nd[l] = if bk < j { 1 } else { -1 };
                            }
                        } else {
                            nv[l] = f32::INFINITY;
                            nr[l] = 1;
                            nd[l] = 0;
                            lk[l] = j as u32;
                        }
                    }
                }
                work.fetch_add(evals, std::sync::atomic::Ordering::Relaxed);
            });
    }
    std::mem::swap(&mut buf.bits, &mut buf.prev_bits);
    buf.prev_valid = true;
    Some(work.into_inner())
}

/// What one 8-state block needs.
struct Ctx<'a> {
    tabs: &'a BeamTables,
    data: &'a [f32],
    prev: &'a PrevRow<'a>,
    rp: &'a RowParams<'a>,
    pu: &'a [f32],
    pd: &'a [f32],
    ck: &'a [u32],
    coff: &'a [usize],
    cpu: &'a [f32],
    cpd: &'a [f32],
}

/// `LANES` values of `v` from `at` (inf past the end).
#[inline(always)]
fn load(v: &[f32], at: usize) -> [f32; LANES] {
    match v.get(at..at + LANES) {
        Some(x) => x.try_into().unwrap(),
        None => {
            let mut o = [f32::INFINITY; LANES];
            for (l, o) in o.iter_mut().enumerate() {
                *o = v.get(at + l).copied().unwrap_or(f32::INFINITY);
            }
            o
        }
    }
}

#[inline(always)]
fn take(g: &mut [f32; LANES], gi: &mut [u32; LANES], v: [f32; LANES], k: [u32; LANES]) {
    for l in 0..LANES {
        let t = v[l] < g[l];
        g[l] = if t { v[l] } else { g[l] };
        gi[l] = if t { k[l] } else { gi[l] };
    }
}

impl Ctx<'_> {
    /// Best value and predecessor of states `j0..j0 + LANES` (lanes past `S` are garbage).
    #[inline]
    fn block(&self, j0: usize) -> ([f32; LANES], [u32; LANES]) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2 (checked just above).
                return unsafe { self.block_avx2(j0) };
            }
        }
        self.block_generic(j0)
    }

    /// [`Self::block_generic`] with explicit AVX2 vectors (the same
    /// operations in the same order, so bit-identical results).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn block_avx2(&self, j0: usize) -> ([f32; LANES], [u32; LANES]) {
        use std::arch::x86_64::*;
        let t = self.tabs;
        let s = t.s;
        if j0 + LANES > s {
            return self.block_generic(j0);
        }
        #[inline(always)]
        unsafe fn take(gv: &mut __m256, gk: &mut __m256i, v: __m256, k: __m256i) {
            let m = _mm256_cmp_ps::<_CMP_LT_OQ>(v, *gv);
            *gv = _mm256_min_ps(v, *gv);
            *gk = _mm256_castps_si256(_mm256_blendv_ps(
                _mm256_castsi256_ps(*gk),
                _mm256_castsi256_ps(k),
                m,
            ));
        }
        let prev = self.prev;
        assert!(prev.value.len() >= s && prev.run.len() >= s && t.diag.len() >= s);
        // SAFETY (all loads below): j0 + 8 <= S and every table is at least
        // S (+ padding) long, asserted here and by construction.
        let jl = _mm256_add_epi32(
            _mm256_set1_epi32(j0 as i32),
            _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
        );
        let pv = _mm256_loadu_ps(prev.value.as_ptr().add(j0));
        let dg = _mm256_loadu_ps(t.diag.as_ptr().add(j0));
        let run = _mm256_cvtepi32_ps(_mm256_loadu_si256(
            prev.run.as_ptr().add(j0) as *const __m256i
        ));
        let mut gv = _mm256_add_ps(
            _mm256_add_ps(pv, dg),
            _mm256_mul_ps(_mm256_set1_ps(self.rp.repeat), run),
        );
        let mut gk = jl;
        let n = self.ck.len();
        let lo = self.ck.partition_point(|&k| (k as usize) < j0);
        let hi = self.ck.partition_point(|&k| (k as usize) < j0 + LANES);
        assert!(self.coff.len() == n && self.cpu.len() == n && self.cpd.len() == n);
        assert!(self.data.len() >= s * s);
        let base = self.data.as_ptr().add(j0);
        let uniform = |gv: &mut __m256, gk: &mut __m256i, r: std::ops::Range<usize>, p: &[f32]| {
            for c in r {
                // coff = k·S with k < S: the 8 floats at k·S + j0 are in the matrix.
                let row = _mm256_loadu_ps(base.add(*self.coff.get_unchecked(c)));
                let v = _mm256_add_ps(_mm256_set1_ps(*p.get_unchecked(c)), row);
                take(
                    gv,
                    gk,
                    v,
                    _mm256_set1_epi32(*self.ck.get_unchecked(c) as i32),
                );
            }
        };
        uniform(&mut gv, &mut gk, 0..lo, self.cpu);
        if lo < hi {
            let mut g = [0f32; LANES];
            let mut gi = [0u32; LANES];
            _mm256_storeu_ps(g.as_mut_ptr(), gv);
            _mm256_storeu_si256(gi.as_mut_ptr() as *mut __m256i, gk);
            self.inside(j0, lo..hi, &mut g, &mut gi);
            gv = _mm256_loadu_ps(g.as_ptr());
            gk = _mm256_loadu_si256(gi.as_ptr() as *const __m256i);
        }
        uniform(&mut gv, &mut gk, hi..n, self.cpd);
        // Neighbours.
        assert!(self.pu.len() >= t.s8 + 2 * NEAR && self.pd.len() >= t.s8 + 2 * NEAR);
        assert!(t.band.len() >= 2 * NEAR * t.s8 && t.knn_k.len() >= KNN * t.s8);
        assert!(t.knn_m.len() >= KNN * t.s8);
        for (d, &o) in OFFSETS.iter().enumerate() {
            let at = (NEAR + j0).wrapping_add_signed(o);
            let p = if o < 0 {
                _mm256_loadu_ps(self.pu.as_ptr().add(at))
            } else {
                _mm256_loadu_ps(self.pd.as_ptr().add(at))
            };
            let m = _mm256_loadu_ps(t.band.as_ptr().add(d * t.s8 + j0));
            let k = _mm256_add_epi32(jl, _mm256_set1_epi32(o as i32));
            take(&mut gv, &mut gk, _mm256_add_ps(p, m), k);
        }
        // Similar frames (k < S, so the gathers stay inside Prev').
        for c in 0..KNN {
            let ks = _mm256_loadu_si256(t.knn_k.as_ptr().add(c * t.s8 + j0) as *const __m256i);
            let m = _mm256_loadu_ps(t.knn_m.as_ptr().add(c * t.s8 + j0));
            let up = _mm256_i32gather_ps::<4>(self.pu.as_ptr().add(NEAR), ks);
            let dn = _mm256_i32gather_ps::<4>(self.pd.as_ptr().add(NEAR), ks);
            let below = _mm256_castsi256_ps(_mm256_cmpgt_epi32(jl, ks));
            let p = _mm256_blendv_ps(dn, up, below);
            take(&mut gv, &mut gk, _mm256_add_ps(p, m), ks);
        }
        let mut g = [0f32; LANES];
        let mut gi = [0u32; LANES];
        _mm256_storeu_ps(g.as_mut_ptr(), gv);
        _mm256_storeu_si256(gi.as_mut_ptr() as *mut __m256i, gk);
        (g, gi)
    }

    #[inline(always)]
    fn block_generic(&self, j0: usize) -> ([f32; LANES], [u32; LANES]) {
        let (mut g, mut gi) = self.repeat(j0);
        let n = self.ck.len();
        // Candidates below, inside and above the block (ck is increasing).
        let lo = self.ck.partition_point(|&k| (k as usize) < j0);
        let hi = self.ck.partition_point(|&k| (k as usize) < j0 + LANES);
        let full = j0 + LANES <= self.tabs.s;
        // Tried in increasing k: below the block every state steps up from k
        // (Prev' up), above it down.
        self.uniform(j0, 0..lo, self.cpu, full, &mut g, &mut gi);
        self.inside(j0, lo..hi, &mut g, &mut gi);
        self.uniform(j0, hi..n, self.cpd, full, &mut g, &mut gi);
        self.local(j0, &mut g, &mut gi);
        (g, gi)
    }

    /// `k == j`: the repetition.
    #[inline(always)]
    fn repeat(&self, j0: usize) -> ([f32; LANES], [u32; LANES]) {
        let prev = self.prev;
        let pv = load(prev.value, j0);
        let dg = load(&self.tabs.diag, j0);
        let mut g = [f32::INFINITY; LANES];
        let mut gi = [0u32; LANES];
        for l in 0..LANES {
            let r = prev.run.get(j0 + l).copied().unwrap_or(1);
            g[l] = pv[l] + dg[l] + self.rp.repeat * r as f32;
            gi[l] = (j0 + l) as u32;
        }
        (g, gi)
    }

    /// Candidates `range` outside the block, all with the step cost `p[c]`:
    /// row `k` of the (symmetric) matrix holds `C(S_j, S_k)` for the 8 states.
    #[inline(always)]
    fn uniform(
        &self,
        j0: usize,
        range: std::ops::Range<usize>,
        p: &[f32],
        full: bool,
        g: &mut [f32; LANES],
        gi: &mut [u32; LANES],
    ) {
        if range.is_empty() {
            return;
        }
        #[cfg(target_arch = "x86_64")]
        {
            if full && std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2 (checked just above).
                return unsafe { self.uniform_avx2(j0, range, p, g, gi) };
            }
        }
        let s = self.tabs.s;
        for c in range {
            let row = load(&self.data[self.coff[c]..self.coff[c] + s], j0);
            let mut v = [0f32; LANES];
            for l in 0..LANES {
                v[l] = p[c] + row[l];
            }
            take(g, gi, v, [self.ck[c]; LANES]);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn uniform_avx2(
        &self,
        j0: usize,
        range: std::ops::Range<usize>,
        p: &[f32],
        g: &mut [f32; LANES],
        gi: &mut [u32; LANES],
    ) {
        use std::arch::x86_64::*;
        let (ck, coff, p) = (
            &self.ck[range.clone()],
            &self.coff[range.clone()],
            &p[range],
        );
        let n = ck.len().min(coff.len()).min(p.len());
        let s = self.tabs.s;
        assert!(j0 + LANES <= s && self.data.len() >= s * s);
        let base = self.data.as_ptr().add(j0);
        let mut gv = _mm256_loadu_ps(g.as_ptr());
        let mut gk = _mm256_loadu_si256(gi.as_ptr() as *const __m256i);
        for c in 0..n {
            debug_assert!(coff[c] <= s * (s - 1));
            // SAFETY: coff = k·S with k < S and j0 + 8 <= S, so the 8 floats
            // at k·S + j0 lie inside the S×S matrix (asserted above).
            let row = _mm256_loadu_ps(base.add(*coff.get_unchecked(c)));
            let v = _mm256_add_ps(_mm256_set1_ps(*p.get_unchecked(c)), row);
            let t = _mm256_cmp_ps::<_CMP_LT_OQ>(v, gv);
            gv = _mm256_min_ps(v, gv);
            gk = _mm256_castps_si256(_mm256_blendv_ps(
                _mm256_castsi256_ps(gk),
                _mm256_castsi256_ps(_mm256_set1_epi32(*ck.get_unchecked(c) as i32)),
                t,
            ));
        }
        _mm256_storeu_ps(g.as_mut_ptr(), gv);
        _mm256_storeu_si256(gi.as_mut_ptr() as *mut __m256i, gk);
    }

    /// Candidates inside the block: states below k step down from it, above it up.
    #[inline(always)]
    fn inside(
        &self,
        j0: usize,
        range: std::ops::Range<usize>,
        g: &mut [f32; LANES],
        gi: &mut [u32; LANES],
    ) {
        let s = self.tabs.s;
        for c in range {
            let k = self.ck[c] as usize;
            let row = load(&self.data[self.coff[c]..self.coff[c] + s], j0);
            let rel = k - j0;
            let mut v = [0f32; LANES];
            for l in 0..LANES {
                let p = if l < rel {
                    self.cpd[c]
                } else if l > rel {
                    self.cpu[c]
                } else {
                    f32::INFINITY
                };
                v[l] = p + row[l];
            }
            take(g, gi, v, [k as u32; LANES]);
        }
    }

    /// Neighbours `j−3..j+3` (Prev' shifted by the offset plus a diagonal of
    /// the matrix), then the most similar frames.
    #[inline(always)]
    fn local(&self, j0: usize, g: &mut [f32; LANES], gi: &mut [u32; LANES]) {
        let t = self.tabs;
        let mut jl = [0u32; LANES];
        for (l, v) in jl.iter_mut().enumerate() {
            *v = (j0 + l) as u32;
        }
        for (d, &o) in OFFSETS.iter().enumerate() {
            let at = (NEAR + j0).wrapping_add_signed(o);
            let p = if o < 0 {
                load(self.pu, at)
            } else {
                load(self.pd, at)
            };
            let m = load(&t.band[d * t.s8..(d + 1) * t.s8], j0);
            let mut v = [0f32; LANES];
            let mut kk = [0u32; LANES];
            for l in 0..LANES {
                v[l] = p[l] + m[l];
                kk[l] = jl[l].wrapping_add_signed(o as i32);
            }
            take(g, gi, v, kk);
        }
        for c in 0..KNN {
            let ks = load_u32(&t.knn_k[c * t.s8..(c + 1) * t.s8], j0);
            let m = load(&t.knn_m[c * t.s8..(c + 1) * t.s8], j0);
            let mut v = [0f32; LANES];
            for l in 0..LANES {
                let k = ks[l] as usize;
                let p = if ks[l] < jl[l] {
                    self.pu[NEAR + k]
                } else {
                    self.pd[NEAR + k]
                };
                v[l] = p + m[l];
            }
            take(g, gi, v, ks);
        }
    }
}

#[inline(always)]
fn load_u32(v: &[u32], at: usize) -> [u32; LANES] {
    v[at..at + LANES].try_into().unwrap()
}

/// The `n` finite entries of `row` with the lowest value (ties: lower index),
/// in no particular order, into `out`. `keys` and `sample` are scratch.
pub(super) fn best_states(
    row: &[f32],
    n: usize,
    keys: &mut Vec<u64>,
    sample: &mut Vec<u32>,
    out: &mut Vec<u32>,
) {
    out.clear();
    keys.clear();
    // A threshold from every 8th value that leaves ~1.5·n frames below it.
    sample.clear();
    sample.extend(
        row.iter()
            .step_by(8)
            .filter(|v| v.is_finite())
            .map(|&v| ord_key(v)),
    );
    let want = n / 8 + n / 16 + 4;
    let mut thr = f32::INFINITY;
    if want < sample.len() {
        let (_, t, _) = sample.select_nth_unstable(want);
        thr = from_ord_key(*t);
    }
    loop {
        below(row, thr, keys);
        if keys.len() >= n || thr == f32::INFINITY {
            break;
        }
        keys.clear();
        thr = f32::INFINITY;
    }
    if n < keys.len() {
        keys.select_nth_unstable(n);
        keys.truncate(n);
    }
    out.extend(keys.iter().map(|&x| x as u32));
}

/// Push the key of every finite `row[j] <= thr`: compared 8 at a time into a
/// bit mask, only the hits are visited.
fn below(row: &[f32], thr: f32, keys: &mut Vec<u64>) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { below_avx2(row, thr, keys) };
        }
    }
    below_generic(row, thr, keys)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn below_avx2(row: &[f32], thr: f32, keys: &mut Vec<u64>) {
    use std::arch::x86_64::*;
    let n = row.len() / LANES * LANES;
    let t = _mm256_set1_ps(thr);
    let inf = _mm256_set1_ps(f32::INFINITY);
    let abs = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff));
    for c in (0..n).step_by(LANES) {
        // SAFETY: c + 8 <= row.len().
        let v = _mm256_loadu_ps(row.as_ptr().add(c));
        let ok = _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_LE_OQ>(v, t),
            _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_and_ps(v, abs), inf),
        );
        let mut m = _mm256_movemask_ps(ok) as u32;
        while m != 0 {
            let j = c + m.trailing_zeros() as usize;
            m &= m - 1;
            keys.push(((ord_key(row[j]) as u64) << 32) | j as u64);
        }
    }
    for (j, &v) in row.iter().enumerate().skip(n) {
        if v <= thr && v.is_finite() {
            keys.push(((ord_key(v) as u64) << 32) | j as u64);
        }
    }
}

#[inline(always)]
fn below_generic(row: &[f32], thr: f32, keys: &mut Vec<u64>) {
    let chunks = row.chunks_exact(LANES);
    let tail = chunks.remainder();
    for (c, ch) in chunks.enumerate() {
        let mut m = 0u32;
        for (l, &v) in ch.iter().enumerate() {
            m |= (((v <= thr) & (v.abs() < f32::INFINITY)) as u32) << l;
        }
        while m != 0 {
            let j = c * LANES + m.trailing_zeros() as usize;
            m &= m - 1;
            keys.push(((ord_key(row[j]) as u64) << 32) | j as u64);
        }
    }
    let base = row.len() - tail.len();
    for (o, &v) in tail.iter().enumerate() {
        if v <= thr && v.is_finite() {
            keys.push(((ord_key(v) as u64) << 32) | (base + o) as u64);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn best_states_are_the_lowest_finite_values_with_ties_by_index() {
        let mut h = 0x9e37_79b9u32;
        let row: Vec<f32> = (0..1003)
            .map(|j| {
                h ^= h << 13;
                h ^= h >> 17;
                h ^= h << 5;
                match j % 97 {
                    0 => f32::INFINITY,
                    1 => 0.5, // ties
                    _ => (h >> 8) as f32 / (1u32 << 24) as f32,
                }
            })
            .collect();
        let (mut k, mut s, mut out) = (Vec::new(), Vec::new(), Vec::new());
        for n in [1, 7, 50, 300, 990, 2000] {
            best_states(&row, n, &mut k, &mut s, &mut out);
            let mut want: Vec<u32> = (0..row.len() as u32)
                .filter(|&j| row[j as usize].is_finite())
                .collect();
            want.sort_by(|&a, &b| row[a as usize].total_cmp(&row[b as usize]).then(a.cmp(&b)));
            want.truncate(n);
            want.sort_unstable();
            out.sort_unstable();
            assert_eq!(out, want, "n = {n}");
        }
    }
}
