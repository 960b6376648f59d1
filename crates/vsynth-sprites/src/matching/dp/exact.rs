//! The exact mode of the DP (thesis Table 3.1): every predecessor, searched
//! by blocks of [`BLOCK`] whose lower bound `min Prev' + min C(S_j, ·)` can
//! beat the best so far ([`block_search`]); worst case O(T·S²). Rows with a
//! jump penalty (the refinement's rules) scan the whole finite range.

use rayon::prelude::*;

use super::row::{upd, PrevView, Relax};
use crate::matching::cost::CostMatrix;
use crate::matching::scan::{block_search, row_min, row_min_with_jump, BlockSearch, BLOCK};

/// The exact solver: per-block minima of `C(S_j, ·)` (fixed) and of `Prev'`
/// (per row).
pub(super) struct Exact {
    /// Source frames.
    s: usize,
    /// Blocks per row.
    nb: usize,
    /// `block_min[j * nb + b] = min over k in block b of C(S_j, S_k)`.
    block_min: Vec<f32>,
    /// Per block, the minimum of `prev_up` / `prev_dn` of the current row.
    pmin_up: Vec<f32>,
    pmin_dn: Vec<f32>,
}

impl Exact {
    pub fn new(sc: &CostMatrix) -> Self {
        let (block_min, nb) = block_minima(sc);
        Self {
            s: sc.cols,
            nb,
            block_min,
            pmin_up: vec![f32::INFINITY; nb],
            pmin_dn: vec![f32::INFINITY; nb],
        }
    }

    /// The per-block minima of this row's `Prev'`.
    pub fn prepare(&mut self, prev_up: &[f32], prev_dn: &[f32]) {
        for b in 0..self.nb {
            let (lo, hi) = (b * BLOCK, ((b + 1) * BLOCK).min(self.s));
            self.pmin_up[b] = prev_up[lo..hi]
                .iter()
                .copied()
                .fold(f32::INFINITY, f32::min);
            self.pmin_dn[b] = prev_dn[lo..hi]
                .iter()
                .copied()
                .fold(f32::INFINITY, f32::min);
        }
    }
}

impl Relax for Exact {
    fn scratch_len(&self) -> usize {
        self.nb
    }

    #[inline]
    fn relax(
        &self,
        j: usize,
        mrow: &[f32],
        view: &PrevView<'_>,
        hint: usize,
        scratch: &mut [f32],
        best: &mut f32,
        bk: &mut usize,
    ) -> u64 {
        let (plo, phi) = (view.plo, view.phi);
        let (prev_up, prev_dn) = (view.prev_up, view.prev_dn);
        let mut evals = 0u64;
        if let Some((free, jw)) = view.jump {
            let (lo_up, hi_up) = (plo, j.min(phi));
            let (lo_dn, hi_dn) = ((j + 1).max(plo), phi);
            evals += (phi - plo) as u64;
            if lo_up < hi_up {
                let (v, k) = row_min_with_jump(
                    &prev_up[lo_up..hi_up],
                    &mrow[lo_up..hi_up],
                    lo_up,
                    j,
                    free,
                    jw,
                );
                upd(best, bk, lo_up + k, v);
            }
            if lo_dn < hi_dn {
                let (v, k) = row_min_with_jump(
                    &prev_dn[lo_dn..hi_dn],
                    &mrow[lo_dn..hi_dn],
                    lo_dn,
                    j,
                    free,
                    jw,
                );
                upd(best, bk, lo_dn + k, v);
            }
            return evals;
        }
        // Block lower bounds: a block of predecessors is scanned only if
        // min(Prev') + min(C(S_j, ·)) over the block can beat the best so far.
        let nb = self.nb;
        let bj = j / BLOCK;
        let (bs, be) = (bj * BLOCK, ((bj + 1) * BLOCK).min(self.s));
        if bs < j {
            let (v, k) = row_min(&prev_up[bs..j], &mrow[bs..j]);
            upd(best, bk, bs + k, v);
        }
        if j + 1 < be {
            let (v, k) = row_min(&prev_dn[j + 1..be], &mrow[j + 1..be]);
            upd(best, bk, j + 1 + k, v);
        }
        evals += (be - bs + nb) as u64;
        let search = BlockSearch {
            prev_up,
            prev_dn,
            row: mrow,
            pmin_up: &self.pmin_up,
            pmin_dn: &self.pmin_dn,
            row_block_min: &self.block_min[j * nb..(j + 1) * nb],
            own_block: bj,
            hint: if hint == usize::MAX {
                hint
            } else {
                hint / BLOCK
            },
        };
        evals + block_search(&search, scratch, best, bk)
    }
}

/// `out[j * nb + b] = min over k in block b of M[j][k]`.
fn block_minima(sc: &CostMatrix) -> (Vec<f32>, usize) {
    let s = sc.cols;
    let nb = s.div_ceil(BLOCK);
    let mut out = vec![0f32; sc.rows * nb];
    out.par_chunks_mut(nb.max(1))
        .enumerate()
        .for_each(|(j, o)| {
            let row = sc.row(j);
            for (b, v) in o.iter_mut().enumerate() {
                *v = row[b * BLOCK..((b + 1) * BLOCK).min(s)]
                    .iter()
                    .copied()
                    .fold(f32::INFINITY, f32::min);
            }
        });
    (out, nb)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn matrix(s: usize) -> CostMatrix {
        CostMatrix {
            rows: s,
            cols: s,
            data: (0..s * s)
                .map(|n| ((n * 37) % 101) as f32 + (n / s).abs_diff(n % s) as f32)
                .collect(),
        }
    }

    #[test]
    fn block_minima_are_the_minima_of_each_block_of_a_row() {
        let sc = matrix(40);
        let (m, nb) = block_minima(&sc);
        assert_eq!(nb, 40_usize.div_ceil(BLOCK));
        for j in 0..40 {
            for b in 0..nb {
                let want = sc.row(j)[b * BLOCK..((b + 1) * BLOCK).min(40)]
                    .iter()
                    .copied()
                    .fold(f32::INFINITY, f32::min);
                assert_eq!(m[j * nb + b], want);
            }
        }
    }

    #[test]
    fn the_block_search_finds_the_same_predecessor_as_a_full_scan() {
        let s = 70;
        let sc = matrix(s);
        let mut exact = Exact::new(&sc);
        let prev_up: Vec<f32> = (0..s).map(|k| ((k * 53) % 29) as f32).collect();
        let prev_dn: Vec<f32> = (0..s).map(|k| ((k * 31) % 23) as f32 + 0.5).collect();
        exact.prepare(&prev_up, &prev_dn);
        let view = PrevView {
            prev_up: &prev_up,
            prev_dn: &prev_dn,
            plo: 0,
            phi: s,
            jump: None,
        };
        let mut scratch = vec![f32::INFINITY; exact.scratch_len()];
        for j in 0..s {
            let mrow = sc.row(j);
            let (mut best, mut bk) = (f32::INFINITY, j);
            let evals = exact.relax(j, mrow, &view, usize::MAX, &mut scratch, &mut best, &mut bk);
            assert!(evals > 0);
            let want = (0..s)
                .filter(|&k| k != j)
                .map(|k| if k < j { prev_up[k] } else { prev_dn[k] } + mrow[k])
                .fold(f32::INFINITY, f32::min);
            assert_eq!(best, want, "j = {j}");
            let p = if bk < j { prev_up[bk] } else { prev_dn[bk] };
            assert_eq!(p + mrow[bk], best);
        }
    }

    #[test]
    fn a_jump_penalty_makes_far_predecessors_pay_per_frame() {
        let s = 20;
        let sc = CostMatrix {
            rows: s,
            cols: s,
            data: vec![0.0; s * s],
        };
        let exact = Exact::new(&sc);
        // Frame 0 is far cheaper in Prev, but 19 frames away.
        let mut prev: Vec<f32> = vec![1.0; s];
        prev[0] = 0.0;
        let view = PrevView {
            prev_up: &prev,
            prev_dn: &prev,
            plo: 0,
            phi: s,
            jump: Some((2.0, 1.0)),
        };
        let (mut best, mut bk) = (f32::INFINITY, 19);
        let evals = exact.relax(
            19,
            sc.row(19),
            &view,
            usize::MAX,
            &mut [],
            &mut best,
            &mut bk,
        );
        assert_eq!(evals, s as u64);
        // Frames 17 and 18 are within the free jump; the first of them wins.
        assert_eq!((best, bk), (1.0, 17));
    }
}
