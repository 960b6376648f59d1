//! One DP row (thesis Table 3.1) outside a beam: for every source frame `j`
//! the repetition `k == j` plus the predecessors `k != j` a mode's
//! [`Relax`] offers, in parallel chunks of the row.

use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;

use super::state::DpState;
use crate::matching::cost::CostMatrix;

/// Keep `(v, k)` when `v` beats the best so far.
#[inline(always)]
pub(super) fn upd(best: &mut f32, bk: &mut usize, k: usize, v: f32) {
    if v < *best {
        *best = v;
        *bk = k;
    }
}

/// What a mode reads of the previous row for one target row.
pub(super) struct PrevView<'a> {
    /// `Prev'[k]` for an upward step from `k` (see [`DpState::prev_up`]).
    pub prev_up: &'a [f32],
    /// `Prev'[k]` for a downward step from `k`.
    pub prev_dn: &'a [f32],
    /// The finite range of `Prev`.
    pub plo: usize,
    pub phi: usize,
    /// `(free_jump, jump_weight)` of this row's jump penalty.
    pub jump: Option<(f32, f32)>,
}

/// A mode's search of the predecessors `k != j` of source frame `j`.
pub(super) trait Relax: Sync {
    /// Length of the per-chunk scratch buffer.
    fn scratch_len(&self) -> usize {
        0
    }

    /// Lower `best` (with its predecessor `bk`) by the predecessors `k != j`
    /// of `j`; `mrow` is `C(S_j, ·)`, `hint` the best predecessor of the
    /// previous `j` of the chunk (`usize::MAX` for none). Returns the
    /// predecessor evaluations done.
    #[allow(clippy::too_many_arguments)]
    fn relax(
        &self,
        j: usize,
        mrow: &[f32],
        view: &PrevView<'_>,
        hint: usize,
        scratch: &mut [f32],
        best: &mut f32,
        bk: &mut usize,
    ) -> u64;
}

/// One chunk of a DP row: (chunk index, (((next, run), dir), linkback)).
type RowChunk<'a> = (
    usize,
    (
        ((&'a mut [f32], &'a mut [u32]), &'a mut [i8]),
        &'a mut [u32],
    ),
);

/// Source frames per parallel chunk of a row.
const CHUNK: usize = 64;

/// The per-row inputs shared by every `j`.
pub(super) struct RowInput<'a> {
    /// Target row index (≥ 1).
    pub i: usize,
    /// `C(T_i, S_·)` with rules and locks applied.
    pub cost: &'a [f32],
    /// The repeat weight of this row (α times the rule's scale).
    pub repeat: f32,
    /// `C(S_j, S_j)` per `j`.
    pub diag: &'a [f32],
    pub plo: usize,
    pub phi: usize,
    pub jump: Option<(f32, f32)>,
}

/// Build row `input.i` into `state.next` / `state.linkback`, adding the
/// evaluations to `work`. `state.prev_up` / `prev_dn` must be filled.
pub(super) fn relax_row<R: Relax>(
    mode: &R,
    sc: &CostMatrix,
    state: &mut DpState,
    input: &RowInput<'_>,
    work: &AtomicU64,
) {
    let s = state.sources();
    let i = input.i;
    let DpState {
        prev,
        run,
        dir,
        prev_up,
        prev_dn,
        next,
        next_run,
        next_dir,
        linkback,
    } = state;
    let (prev, run, dir) = (&*prev, &*run, &*dir);
    let view = PrevView {
        prev_up: &prev_up[..],
        prev_dn: &prev_dn[..],
        plo: input.plo,
        phi: input.phi,
        jump: input.jump,
    };
    let link = &mut linkback[(i - 1) * s..i * s];
    let (cost_i, diag, repeat) = (input.cost, input.diag, input.repeat);
    let body = |(c, (((nv, nr), nd), lk)): RowChunk<'_>| {
        let mut evals = 0u64;
        let mut scratch = vec![f32::INFINITY; mode.scratch_len()];
        // The best predecessor of the previous state (a hint for the next).
        let mut hint = usize::MAX;
        for o in 0..nv.len() {
            let j = c * CHUNK + o;
            let w = cost_i[j];
            if !w.is_finite() {
                nv[o] = f32::INFINITY;
                nr[o] = 1;
                nd[o] = 0;
                lk[o] = j as u32;
                continue;
            }
            let mrow = sc.row(j);
            // k == j: repetition.
            let mut best = prev[j] + diag[j] + repeat * run[j] as f32;
            let mut bk = j;
            evals += mode.relax(j, mrow, &view, hint, &mut scratch, &mut best, &mut bk);
            nv[o] = best + w;
            lk[o] = bk as u32;
            hint = bk;
            if bk == j {
                nr[o] = run[j].saturating_add(1);
                nd[o] = dir[j];
            } else {
                nr[o] = 1;
                nd[o] = if bk < j { 1 } else { -1 };
            }
        }
        work.fetch_add(evals, Ordering::Relaxed);
    };
    next.par_chunks_mut(CHUNK)
        .zip(next_run.par_chunks_mut(CHUNK))
        .zip(next_dir.par_chunks_mut(CHUNK))
        .zip(link.par_chunks_mut(CHUNK))
        .enumerate()
        .for_each(body);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A mode that offers every predecessor, the plain O(S) scan.
    struct Every;

    impl Relax for Every {
        #[allow(clippy::needless_range_loop)]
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
            for k in view.plo..view.phi {
                if k != j {
                    let p = if k < j {
                        view.prev_up[k]
                    } else {
                        view.prev_dn[k]
                    };
                    upd(best, bk, k, p + mrow[k]);
                }
            }
            (view.phi - view.plo) as u64
        }
    }

    #[test]
    fn a_row_takes_the_cheapest_predecessor_with_runs_and_directions() {
        let s = 3;
        // C(S_j, S_k) = |j - k|, the diagonal free.
        let sc = CostMatrix {
            rows: s,
            cols: s,
            data: (0..s * s).map(|n| (n / s).abs_diff(n % s) as f32).collect(),
        };
        let mut st = DpState::new(vec![0.0, 10.0, 10.0], 2);
        st.directional(0.0);
        let diag = vec![0.0; s];
        let cost = [1.0, 1.0, f32::INFINITY];
        let work = AtomicU64::new(0);
        let input = RowInput {
            i: 1,
            cost: &cost,
            repeat: 0.5,
            diag: &diag,
            plo: 0,
            phi: s,
            jump: None,
        };
        relax_row(&Every, &sc, &mut st, &input, &work);
        // j = 0 repeats (0 + 0.5 run penalty), j = 1 steps up from 0, j = 2 is unreachable.
        assert_eq!(st.next, vec![1.5, 2.0, f32::INFINITY]);
        assert_eq!(st.linkback, vec![0, 0, 2]);
        assert_eq!(st.next_run, vec![2, 1, 1]);
        assert_eq!(st.next_dir, vec![0, 1, 0]);
        assert_eq!(work.load(Ordering::Relaxed), 6);
    }
}
