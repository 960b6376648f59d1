//! The pruned mode of the DP (thesis Table 3.1, an approximation): per
//! target row only the `candidates` predecessors with the lowest `Prev`,
//! plus `j±3` and the 4 source frames most similar to `j`; O(T·S·K). With a
//! symmetric `C(S_j, S_k)` (the case for eq. 3.3) the candidate rows are read
//! contiguously for all `j` at once.

use rayon::prelude::*;

use super::row::{upd, PrevView, Relax};
use crate::matching::beam::{KNN, NEAR};
use crate::matching::cost::CostMatrix;
use crate::matching::scan::min_update;

/// Per-j precomputed candidates of the pruned mode.
const LOCAL: usize = 2 * NEAR + KNN;

/// The pruned solver.
pub(super) struct Pruned {
    /// Predecessors kept per row by lowest `Prev`.
    candidates: usize,
    /// `C(S_j, S_k) == C(S_k, S_j)` (sampled).
    symmetric: bool,
    /// `knn[j * KNN ..]`: the frames most similar to `j`.
    knn: Vec<u32>,
    /// Per j (symmetric, no beam): `j±NEAR` and the KNN with their costs.
    local: Vec<(u32, f32)>,
    /// This row's candidates, increasing.
    cand: Vec<usize>,
    /// Symmetric rows: per j the best candidate value and predecessor.
    gbest: Vec<f32>,
    gk: Vec<u32>,
}

impl Pruned {
    /// `with_local`: precompute the per-j neighbours (not needed under a beam).
    pub fn new(sc: &CostMatrix, candidates: usize, symmetric: bool, with_local: bool) -> Self {
        let s = sc.cols;
        let knn = nearest_sources(sc);
        // Per j: the neighbours j±NEAR and the KNN most similar frames with their
        // costs (a beam has its own tables).
        let local: Vec<(u32, f32)> = if symmetric && with_local {
            (0..s)
                .into_par_iter()
                .flat_map_iter(|j| {
                    let near =
                        (j.saturating_sub(NEAR)..(j + NEAR + 1).min(s)).filter(move |&k| k != j);
                    let sim = knn[j * KNN..(j + 1) * KNN].iter().map(|&k| k as usize);
                    let mut v: Vec<(u32, f32)> =
                        near.chain(sim).map(|k| (k as u32, sc.get(j, k))).collect();
                    v.resize(LOCAL, (j as u32, f32::INFINITY));
                    v
                })
                .collect()
        } else {
            Vec::new()
        };
        Self {
            candidates,
            symmetric,
            knn,
            local,
            cand: Vec::new(),
            gbest: vec![f32::INFINITY; s],
            gk: vec![0u32; s],
        }
    }

    /// The frames most similar to each source frame (`KNN` per frame).
    pub fn knn(&self) -> &[u32] {
        &self.knn
    }

    /// Choose this row's candidates among the finite range `plo..phi` of
    /// `prev` and, for symmetric costs without a jump penalty, the best
    /// candidate of every `j`.
    pub fn prepare(&mut self, sc: &CostMatrix, prev: &[f32], view: &PrevView<'_>) {
        let cand = &mut self.cand;
        cand.clear();
        cand.extend(view.plo..view.phi);
        let kk = self.candidates.min(cand.len());
        if kk < cand.len() {
            cand.select_nth_unstable_by(kk, |&a, &b| prev[a].total_cmp(&prev[b]));
            cand.truncate(kk);
        }
        cand.sort_unstable();
        if self.symmetric && view.jump.is_none() {
            // Best over the candidates k for every j, reading the rows
            // M[k][·] = M[·][k] contiguously (vectorised).
            let chunk = 256;
            let (cand, prev_up, prev_dn) = (&*cand, view.prev_up, view.prev_dn);
            self.gbest
                .par_chunks_mut(chunk)
                .zip(self.gk.par_chunks_mut(chunk))
                .enumerate()
                .for_each(|(c, (gb, gkk))| {
                    let j0 = c * chunk;
                    gb.iter_mut().for_each(|v| *v = f32::INFINITY);
                    let j1 = j0 + gb.len();
                    for &k in cand.iter() {
                        let row = &sc.row(k)[j0..j1];
                        // j < k: a downward step from k (prev_dn); j > k: upward (prev_up).
                        let split = k.clamp(j0, j1) - j0;
                        let after = (k + 1).clamp(j0, j1) - j0;
                        let segs = [(0, split, prev_dn[k]), (after, gb.len(), prev_up[k])];
                        for (lo, hi, p) in segs {
                            if lo < hi {
                                min_update(
                                    &mut gb[lo..hi],
                                    &mut gkk[lo..hi],
                                    &row[lo..hi],
                                    p,
                                    k as u32,
                                );
                            }
                        }
                    }
                });
        }
    }
}

impl Relax for Pruned {
    #[inline]
    fn relax(
        &self,
        j: usize,
        mrow: &[f32],
        view: &PrevView<'_>,
        _hint: usize,
        _scratch: &mut [f32],
        best: &mut f32,
        bk: &mut usize,
    ) -> u64 {
        let (prev_up, prev_dn, jump) = (view.prev_up, view.prev_dn, view.jump);
        if self.symmetric && jump.is_none() {
            // Candidate rows were scanned contiguously into gbest; the
            // per-j neighbours come with their costs precomputed.
            upd(best, bk, self.gk[j] as usize, self.gbest[j]);
            for &(k, m) in &self.local[j * LOCAL..(j + 1) * LOCAL] {
                let k = k as usize;
                if k != j {
                    let p = if k < j { prev_up[k] } else { prev_dn[k] };
                    upd(best, bk, k, p + m);
                }
            }
            return (self.cand.len() + LOCAL) as u64;
        }
        let jp = |k: usize| match jump {
            Some((free, jw)) => jw * ((k as f32 - j as f32).abs() - free).max(0.0),
            None => 0.0,
        };
        let s = mrow.len();
        let near = j.saturating_sub(NEAR)..(j + NEAR + 1).min(s);
        let similar = self.knn[j * KNN..(j + 1) * KNN].iter().map(|&k| k as usize);
        for k in self.cand.iter().copied().chain(near).chain(similar) {
            if k == j {
                continue;
            }
            let p = if k < j { prev_up[k] } else { prev_dn[k] };
            upd(best, bk, k, p + mrow[k] + jp(k));
        }
        (self.cand.len() + 2 * NEAR + 1 + KNN) as u64
    }
}

/// True when `M[j][k] == M[k][j]` on a grid of ~10⁶ sampled pairs (all pairs for small S).
pub(super) fn looks_symmetric(sc: &CostMatrix) -> bool {
    let s = sc.rows.min(sc.cols);
    let step = (s / 1000).max(1);
    (0..s)
        .into_par_iter()
        .step_by(step)
        .all(|j| (0..j).step_by(step).all(|k| sc.get(j, k) == sc.get(k, j)))
}

/// `out[j * KNN ..]` = the `KNN` source frames `k != j` with the smallest `M[j][k]`.
fn nearest_sources(sc: &CostMatrix) -> Vec<u32> {
    let mut out = vec![0u32; sc.rows * KNN];
    out.par_chunks_mut(KNN).enumerate().for_each(|(j, o)| {
        // One pass keeping the KNN smallest in a sorted array: far cheaper
        // than an indirect selection over the whole row.
        // Chunks of 64 whose (vectorised) minimum cannot enter are skipped.
        let mut best = [(f32::INFINITY, j as u32); KNN];
        for (c, chunk) in sc.row(j).chunks(64).enumerate() {
            let mut acc = [f32::INFINITY; 8];
            for part in chunk.chunks(8) {
                for (a, &v) in acc.iter_mut().zip(part) {
                    *a = if v < *a { v } else { *a };
                }
            }
            let m = acc
                .iter()
                .fold(f32::INFINITY, |m, &v| if v < m { v } else { m });
            if m >= best[KNN - 1].0 {
                continue;
            }
            for (o, &v) in chunk.iter().enumerate() {
                let k = c * 64 + o;
                if v < best[KNN - 1].0 && k != j {
                    let mut p = KNN - 1;
                    while p > 0 && best[p - 1].0 > v {
                        best[p] = best[p - 1];
                        p -= 1;
                    }
                    best[p] = (v, k as u32);
                }
            }
        }
        for (slot, b) in o.iter_mut().zip(best) {
            *slot = b.1;
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 1-D poses: `C(S_j, S_k) = (x_j − x_k)²`, symmetric.
    fn poses(xs: &[f32]) -> CostMatrix {
        CostMatrix {
            rows: xs.len(),
            cols: xs.len(),
            data: xs
                .iter()
                .flat_map(|a| xs.iter().map(move |b| (a - b).powi(2)))
                .collect(),
        }
    }

    #[test]
    fn the_nearest_sources_are_the_most_similar_other_frames_in_order() {
        let xs: Vec<f32> = (0..100).map(|j| ((j * 17) % 100) as f32).collect();
        let sc = poses(&xs);
        let knn = nearest_sources(&sc);
        for j in 0..100 {
            let mut want: Vec<(f32, usize)> = (0..100)
                .filter(|&k| k != j)
                .map(|k| (sc.get(j, k), k))
                .collect();
            want.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let got: Vec<f32> = knn[j * KNN..(j + 1) * KNN]
                .iter()
                .map(|&k| sc.get(j, k as usize))
                .collect();
            let costs: Vec<f32> = want[..KNN].iter().map(|w| w.0).collect();
            assert_eq!(got, costs, "j = {j}");
            assert!(knn[j * KNN..(j + 1) * KNN].iter().all(|&k| k as usize != j));
        }
    }

    #[test]
    fn symmetry_is_detected_and_an_asymmetric_matrix_is_not_taken_for_it() {
        let mut sc = poses(&[0.0, 1.0, 3.0, 7.0]);
        assert!(looks_symmetric(&sc));
        sc.data[1] += 1.0;
        assert!(!looks_symmetric(&sc));
    }

    #[test]
    fn the_contiguous_candidate_scan_equals_the_gathered_one() {
        let xs: Vec<f32> = (0..300).map(|j| ((j * 37) % 300) as f32 * 0.1).collect();
        let sc = poses(&xs);
        let prev: Vec<f32> = (0..300).map(|k| ((k * 53) % 97) as f32).collect();
        let prev_up: Vec<f32> = prev.iter().map(|p| p + 0.25).collect();
        let view = PrevView {
            prev_up: &prev_up,
            prev_dn: &prev,
            plo: 0,
            phi: 300,
            jump: None,
        };
        let mut sym = Pruned::new(&sc, 12, true, true);
        let mut gathered = Pruned::new(&sc, 12, false, false);
        sym.prepare(&sc, &prev, &view);
        gathered.prepare(&sc, &prev, &view);
        assert_eq!(sym.cand, gathered.cand);
        assert_eq!(sym.cand.len(), 12);
        for j in 0..300 {
            let mrow = sc.row(j);
            let (mut b1, mut k1) = (f32::INFINITY, j);
            let (mut b2, mut k2) = (f32::INFINITY, j);
            sym.relax(j, mrow, &view, usize::MAX, &mut [], &mut b1, &mut k1);
            gathered.relax(j, mrow, &view, usize::MAX, &mut [], &mut b2, &mut k2);
            assert_eq!(b1, b2, "j = {j}");
        }
    }
}
