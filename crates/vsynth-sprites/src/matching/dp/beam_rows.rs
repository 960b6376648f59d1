//! The beam of the pruned mode (thesis Table 3.1, `states > 0`, symmetric
//! costs): a row is solved by [`crate::matching::beam`] in time proportional
//! to its few hundred states instead of S; the best matches of 64 target
//! rows are selected at once, in parallel.

use rayon::prelude::*;

use super::checks::infeasible;
use super::rows::Rows;
use super::state::DpState;
use crate::matching::beam::{self, BeamBuffers, BeamTables};
use crate::matching::cost::CostMatrix;
use crate::SpritesError;

/// Target rows whose best matches a beam selects together.
const STATE_BATCH_ROWS: usize = beam::STATE_BATCH;

/// The beam solver and its row-to-row buffers.
pub(super) struct BeamRows {
    tables: BeamTables,
    buf: BeamBuffers,
    /// States (best matches) kept per row.
    states: usize,
    /// Predecessors kept per row by lowest `Prev`.
    candidates: usize,
    /// The best matches of target rows `batch_start..batch_start + batch.len()`.
    batch: Vec<Vec<u32>>,
    batch_start: usize,
}

impl BeamRows {
    /// `knn`: the frames most similar to each source frame (the pruned mode's).
    pub fn new(sc: &CostMatrix, knn: &[u32], states: usize, candidates: usize) -> Self {
        let tables = BeamTables::new(sc, knn);
        let buf = BeamBuffers::new(&tables);
        Self {
            tables,
            buf,
            states,
            candidates,
            batch: Vec::new(),
            batch_start: 0,
        }
    }

    /// The next row was not a beam row: the buffers' previous row is stale.
    pub fn invalidate(&mut self) {
        self.buf.prev_valid = false;
    }

    /// Solve row `i` (of `targets`) into `state.next` / `state.linkback`
    /// and return the evaluations done. `cost` is row `i` of `rows`,
    /// `repeat` this row's repeat weight.
    #[allow(clippy::too_many_arguments)]
    pub fn row(
        &mut self,
        i: usize,
        targets: usize,
        rows: &Rows<'_>,
        sc: &CostMatrix,
        state: &mut DpState,
        cost: &[f32],
        repeat: f32,
        beta: f32,
    ) -> Result<u64, SpritesError> {
        if i >= self.batch_start + self.batch.len() {
            self.batch_start = i;
            let n = STATE_BATCH_ROWS.min(targets - i);
            self.batch.resize_with(n, Vec::new);
            self.batch.truncate(n);
            let states = self.states;
            self.batch.par_iter_mut().enumerate().for_each_init(
                || (Vec::new(), Vec::new()),
                |(keys, sample), (o, out)| {
                    beam::best_states(&rows.cost(i + o), states, keys, sample, out);
                },
            );
        }
        let s = state.sources();
        let DpState {
            prev,
            run,
            dir,
            next,
            next_run,
            next_dir,
            linkback,
            ..
        } = state;
        beam::row(
            &self.tables,
            sc,
            &beam::PrevRow {
                value: prev,
                run,
                dir,
            },
            &beam::RowParams {
                cost,
                states: &self.batch[i - self.batch_start],
                candidates: self.candidates,
                repeat,
                beta,
            },
            &mut self.buf,
            beam::NextRow {
                value: next,
                run: next_run,
                dir: next_dir,
                link: &mut linkback[(i - 1) * s..i * s],
            },
        )
        .ok_or_else(|| infeasible(format!("target {}", i - 1)))
    }
}
