//! The one state every DP mode (thesis Table 3.1) works on: per source frame
//! `k`, the cost `Prev[k]` of the best path into `(i−1, k)` with the length of
//! its final run of `k` (the repeat penalty) and the direction of its last
//! non-zero step (the fluctuation penalty); the next row being built; and the
//! back-links of every row for the final backtrack.

use super::checks::infeasible;
use crate::SpritesError;

/// The rolling rows and the back-links of one DP.
pub(super) struct DpState {
    /// `Prev[k]`: best path cost into `(i − 1, k)`.
    pub prev: Vec<f32>,
    /// Length of the run of `k` ending that path.
    pub run: Vec<u32>,
    /// Direction of its last non-zero step: 1 up, −1 down, 0 none yet.
    pub dir: Vec<i8>,
    /// `Prev[k]` plus β when an upward step from `k` reverses its direction.
    pub prev_up: Vec<f32>,
    /// `Prev[k]` plus β when a downward step from `k` reverses its direction.
    pub prev_dn: Vec<f32>,
    /// The row being built (values, runs, directions).
    pub next: Vec<f32>,
    pub next_run: Vec<u32>,
    pub next_dir: Vec<i8>,
    /// `linkback[(i − 1) * s + j]`: the predecessor of `(i, j)`.
    pub linkback: Vec<u32>,
}

impl DpState {
    /// The state after target row 0 (`first`, one value per source frame) of
    /// a DP over `targets` rows.
    pub fn new(first: Vec<f32>, targets: usize) -> Self {
        let s = first.len();
        Self {
            prev: first,
            run: vec![1u32; s],
            dir: vec![0i8; s],
            prev_up: vec![0f32; s],
            prev_dn: vec![0f32; s],
            next: vec![0f32; s],
            next_run: vec![0u32; s],
            next_dir: vec![0i8; s],
            linkback: vec![0u32; targets.saturating_sub(1) * s],
        }
    }

    /// Source frames.
    pub fn sources(&self) -> usize {
        self.prev.len()
    }

    /// Fill `prev_up` / `prev_dn`: a step that reverses the direction of
    /// the last one costs `beta`.
    pub fn directional(&mut self, beta: f32) {
        for k in 0..self.prev.len() {
            self.prev_up[k] = self.prev[k] + if self.dir[k] < 0 { beta } else { 0.0 };
            self.prev_dn[k] = self.prev[k] + if self.dir[k] > 0 { beta } else { 0.0 };
        }
    }

    /// The range `plo..phi` of finite `Prev` (predecessors outside it cannot
    /// win); an error naming target `i − 1` when it is empty.
    pub fn finite_range(&self, i: usize) -> Result<(usize, usize), SpritesError> {
        let plo = self.prev.iter().position(|v| v.is_finite()).unwrap_or(0);
        let phi = self
            .prev
            .iter()
            .rposition(|v| v.is_finite())
            .map_or(0, |x| x + 1);
        if plo >= phi {
            return Err(infeasible(format!("target {}", i - 1)));
        }
        Ok((plo, phi))
    }

    /// The built row becomes `Prev`.
    pub fn advance(&mut self) {
        std::mem::swap(&mut self.prev, &mut self.next);
        std::mem::swap(&mut self.run, &mut self.next_run);
        std::mem::swap(&mut self.dir, &mut self.next_dir);
    }

    /// The best path through all `targets` rows and its cost.
    pub fn backtrack(&self, targets: usize) -> Result<(Vec<usize>, f32), SpritesError> {
        let s = self.sources();
        let (mut bj, mut bv) = (0usize, f32::INFINITY);
        for (j, &v) in self.prev.iter().enumerate() {
            if v < bv {
                bv = v;
                bj = j;
            }
        }
        if !bv.is_finite() {
            return Err(infeasible("the last target frame"));
        }
        let mut chosen = vec![0usize; targets];
        chosen[targets - 1] = bj;
        for i in (1..targets).rev() {
            chosen[i - 1] = self.linkback[(i - 1) * s + chosen[i]] as usize;
        }
        Ok((chosen, bv))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reversing_the_last_step_direction_costs_beta() {
        let mut st = DpState::new(vec![1.0, 2.0, 3.0], 2);
        st.dir = vec![1, -1, 0];
        st.directional(0.5);
        assert_eq!(st.prev_up, vec![1.0, 2.5, 3.0]);
        assert_eq!(st.prev_dn, vec![1.5, 2.0, 3.0]);
    }

    #[test]
    fn the_finite_range_bounds_the_reachable_sources_and_an_empty_one_is_an_error() {
        let inf = f32::INFINITY;
        let st = DpState::new(vec![inf, 1.0, inf, 2.0, inf], 3);
        assert_eq!(st.finite_range(1).expect("reachable"), (1, 4));
        let none = DpState::new(vec![inf; 3], 3);
        let e = none.finite_range(2).expect_err("unreachable");
        assert!(e.to_string().contains("target 1"), "{e}");
    }

    #[test]
    fn the_backtrack_follows_the_links_from_the_cheapest_last_state() {
        let mut st = DpState::new(vec![0.0; 3], 3);
        // Row 1: (1, j) comes from (0, 2 - j); row 2: (2, j) from (1, j).
        st.linkback = vec![2, 1, 0, 0, 1, 2];
        st.next = vec![5.0, 4.0, 6.0];
        st.advance();
        assert_eq!(st.prev, vec![5.0, 4.0, 6.0]);
        assert_eq!(st.backtrack(3).expect("finite"), (vec![1, 1, 1], 4.0));
        st.prev = vec![7.0, 9.0, 3.0];
        assert_eq!(st.backtrack(3).expect("finite"), (vec![0, 2, 2], 3.0));
        st.prev = vec![f32::INFINITY; 3];
        assert!(st.backtrack(3).is_err());
    }
}
