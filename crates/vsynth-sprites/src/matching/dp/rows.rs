//! The match-cost rows of the DP (thesis Table 3.1) as the solvers read them:
//! the refinement's per-target source ranges (§3.3.2.1) and the locks make
//! every other source frame unreachable, and the rules set how a row steps
//! from the one before.

use std::borrow::Cow;

use super::{DpProblem, StepRule};
use crate::matching::cost::CostMatrix;

/// How target row `i` steps from row `i − 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Step {
    /// Multiplier on the repeat penalty (1 without rules).
    pub repeat_scale: f32,
    /// `(free_jump, jump_weight)` of the jump penalty: only between rows of
    /// the same source range, and only when the weight is positive.
    pub jump: Option<(f32, f32)>,
}

/// The rows of one DP problem.
pub(super) struct Rows<'a> {
    match_cost: &'a CostMatrix,
    rules: Option<&'a [StepRule]>,
    lock_of: Vec<Option<usize>>,
}

impl<'a> Rows<'a> {
    /// `lock_of` as returned by [`super::checks::check`].
    pub fn new(problem: &DpProblem<'a>, lock_of: Vec<Option<usize>>) -> Self {
        Self {
            match_cost: problem.match_cost,
            rules: problem.rules,
            lock_of,
        }
    }

    /// True when row `i` is the match-cost row as it is (no rule, no lock).
    fn is_plain(&self, i: usize) -> bool {
        self.rules.is_none() && self.lock_of[i].is_none()
    }

    /// Row `i` with the source frames outside its rule's range, and all but
    /// the locked one of a locked row, at infinity.
    pub fn owned(&self, i: usize) -> Vec<f32> {
        let mc = self.match_cost;
        let mut row = mc.row(i).to_vec();
        if let Some(r) = self.rules {
            let q = r[i];
            row[..q.lo].iter_mut().for_each(|v| *v = f32::INFINITY);
            row[q.hi..].iter_mut().for_each(|v| *v = f32::INFINITY);
        }
        if let Some(si) = self.lock_of[i] {
            let keep = mc.get(i, si);
            row.iter_mut().for_each(|v| *v = f32::INFINITY);
            row[si] = keep;
        }
        row
    }

    /// Row `i`, borrowed when nothing changes it.
    pub fn cost(&self, i: usize) -> Cow<'a, [f32]> {
        if self.is_plain(i) {
            Cow::Borrowed(self.match_cost.row(i))
        } else {
            Cow::Owned(self.owned(i))
        }
    }

    /// How row `i ≥ 1` steps from row `i − 1`.
    pub fn step(&self, i: usize) -> Step {
        let Some(r) = self.rules else {
            return Step {
                repeat_scale: 1.0,
                jump: None,
            };
        };
        let q = r[i];
        let same_block = r[i - 1].lo == q.lo && r[i - 1].hi == q.hi;
        Step {
            repeat_scale: q.repeat_scale,
            jump: (same_block && q.jump_weight > 0.0).then_some((q.free_jump, q.jump_weight)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn matrix() -> CostMatrix {
        CostMatrix {
            rows: 3,
            cols: 4,
            data: (0..12).map(|v| v as f32).collect(),
        }
    }

    fn rule(lo: usize, hi: usize, jump_weight: f32) -> StepRule {
        StepRule {
            lo,
            hi,
            repeat_scale: 0.5,
            free_jump: 2.0,
            jump_weight,
        }
    }

    #[test]
    fn a_plain_row_is_borrowed_and_steps_without_penalty_changes() {
        let mc = matrix();
        let p = DpProblem {
            match_cost: &mc,
            source_cost: &mc,
            locks: &[],
            rules: None,
        };
        let rows = Rows::new(&p, vec![None; 3]);
        assert!(matches!(rows.cost(1), Cow::Borrowed(r) if r == [4.0, 5.0, 6.0, 7.0]));
        assert_eq!(
            rows.step(1),
            Step {
                repeat_scale: 1.0,
                jump: None
            }
        );
    }

    #[test]
    fn rules_and_locks_leave_only_the_allowed_sources_finite() {
        let mc = matrix();
        let rules = [rule(1, 3, 1.0), rule(1, 3, 1.0), rule(0, 2, 1.0)];
        let p = DpProblem {
            match_cost: &mc,
            source_cost: &mc,
            locks: &[],
            rules: Some(&rules),
        };
        let rows = Rows::new(&p, vec![None, Some(3), None]);
        let inf = f32::INFINITY;
        assert_eq!(rows.owned(0), vec![inf, 1.0, 2.0, inf]);
        // The lock wins over the rule's range.
        assert_eq!(rows.owned(1), vec![inf, inf, inf, 7.0]);
        assert_eq!(&rows.cost(2)[..], &[8.0, 9.0, inf, inf]);
    }

    #[test]
    fn the_jump_penalty_applies_within_one_source_range_only() {
        let mc = matrix();
        let rules = [rule(0, 4, 1.0), rule(0, 4, 1.0), rule(0, 3, 1.0)];
        let p = DpProblem {
            match_cost: &mc,
            source_cost: &mc,
            locks: &[],
            rules: Some(&rules),
        };
        let rows = Rows::new(&p, vec![None; 3]);
        assert_eq!(rows.step(1).jump, Some((2.0, 1.0)));
        assert_eq!(rows.step(1).repeat_scale, 0.5);
        assert_eq!(rows.step(2).jump, None);
        let free = [rule(0, 4, 0.0), rule(0, 4, 0.0), rule(0, 4, 0.0)];
        let p = DpProblem {
            rules: Some(&free),
            ..p
        };
        assert_eq!(Rows::new(&p, vec![None; 3]).step(1).jump, None);
    }
}
