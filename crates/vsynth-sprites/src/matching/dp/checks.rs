//! The checks of a DP problem (thesis Table 3.1) before it is solved: matrix
//! sizes, penalty weights, locks and the refinement's rules (§3.3.2.1).

use super::{DpMode, DpParams, DpProblem};
use crate::SpritesError;

/// Check `problem` and `params`; on success the lock of every target frame
/// (`Some(source)` for a pinned target frame).
pub(super) fn check(
    problem: &DpProblem<'_>,
    params: &DpParams,
) -> Result<Vec<Option<usize>>, SpritesError> {
    let mc = problem.match_cost;
    let sc = problem.source_cost;
    let (t, s) = (mc.rows, mc.cols);
    if t == 0 {
        return Err(SpritesError::EmptyTarget);
    }
    if s == 0 {
        return Err(SpritesError::EmptySource);
    }
    if sc.rows != s || sc.cols != s {
        return Err(SpritesError::invalid(
            "source_cost size",
            format!("{s}x{s}"),
            format!("{}x{}", sc.rows, sc.cols),
        ));
    }
    for (n, v) in [
        ("repeat_weight", params.repeat_weight),
        ("fluctuation_weight", params.fluctuation_weight),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(SpritesError::invalid(
                format!("dp.{n}"),
                "a finite non-negative number",
                v,
            ));
        }
    }
    if let DpMode::Pruned { candidates, .. } = params.mode {
        if candidates == 0 {
            return Err(SpritesError::invalid("dp.mode.candidates", "at least 1", 0));
        }
    }
    let mut lock_of = vec![None; t];
    for &(ti, si) in problem.locks {
        if ti >= t || si >= s {
            return Err(SpritesError::invalid(
                "locks",
                format!("target < {t} and source < {s}"),
                format!("({ti}, {si})"),
            ));
        }
        if lock_of[ti].is_some_and(|x| x != si) {
            return Err(SpritesError::invalid(
                "locks",
                "at most one source frame per target frame",
                format!("target {ti} locked twice"),
            ));
        }
        lock_of[ti] = Some(si);
    }
    if let Some(r) = problem.rules {
        if r.len() != t {
            return Err(SpritesError::invalid("rules.len()", t.to_string(), r.len()));
        }
        if let Some((i, _)) = r.iter().enumerate().find(|(_, q)| q.lo >= q.hi || q.hi > s) {
            return Err(SpritesError::invalid(
                format!("rules[{i}]"),
                format!("lo < hi <= {s}"),
                format!("{}..{}", r[i].lo, r[i].hi),
            ));
        }
    }
    Ok(lock_of)
}

/// The error of a DP whose locks and rules leave no reachable source frame
/// at target frame `at` (a description such as `target 3`).
pub(super) fn infeasible(at: impl ToString) -> SpritesError {
    SpritesError::invalid(
        "locks/rules",
        "a feasible frame order",
        format!("no reachable source frame at {}", at.to_string()),
    )
}

#[cfg(test)]
mod tests {
    use super::super::StepRule;
    use super::*;
    use crate::matching::cost::CostMatrix;
    use vsynth_core::{Classify, ErrorKind};

    fn square(n: usize) -> CostMatrix {
        CostMatrix {
            rows: n,
            cols: n,
            data: vec![0.0; n * n],
        }
    }

    fn field(e: SpritesError) -> Option<String> {
        match e.kind() {
            ErrorKind::Invalid { field } => field,
            other => panic!("not a field error: {other:?}"),
        }
    }

    #[test]
    fn locks_come_back_per_target_frame() {
        let (mc, sc) = (square(4), square(4));
        let p = DpProblem {
            match_cost: &mc,
            source_cost: &sc,
            locks: &[(2, 1), (2, 1), (0, 3)],
            rules: None,
        };
        assert_eq!(
            check(&p, &DpParams::default()).expect("valid"),
            vec![Some(3), None, Some(1), None]
        );
    }

    #[test]
    fn bad_sizes_weights_locks_and_rules_name_their_field() {
        let (mc, sc, small) = (square(3), square(3), square(2));
        let base = DpProblem {
            match_cost: &mc,
            source_cost: &sc,
            locks: &[],
            rules: None,
        };
        let d = DpParams::default();
        let sized = DpProblem {
            source_cost: &small,
            ..base
        };
        assert_eq!(
            field(check(&sized, &d).unwrap_err()).as_deref(),
            Some("source_cost size")
        );
        let negative = DpParams {
            fluctuation_weight: -1.0,
            ..d.clone()
        };
        assert_eq!(
            field(check(&base, &negative).unwrap_err()).as_deref(),
            Some("dp.fluctuation_weight")
        );
        let no_candidates = DpParams {
            mode: DpMode::Pruned {
                candidates: 0,
                states: 0,
            },
            ..d.clone()
        };
        assert_eq!(
            field(check(&base, &no_candidates).unwrap_err()).as_deref(),
            Some("dp.mode.candidates")
        );
        let twice = DpProblem {
            locks: &[(1, 0), (1, 2)],
            ..base
        };
        assert_eq!(
            field(check(&twice, &d).unwrap_err()).as_deref(),
            Some("locks")
        );
        let rule = StepRule {
            lo: 2,
            hi: 2,
            repeat_scale: 1.0,
            free_jump: 0.0,
            jump_weight: 0.0,
        };
        let rules = [rule; 3];
        let ruled = DpProblem {
            rules: Some(&rules),
            ..base
        };
        assert_eq!(
            field(check(&ruled, &d).unwrap_err()).as_deref(),
            Some("rules[0]")
        );
    }

    #[test]
    fn empty_matrices_are_their_own_errors() {
        let (mc, sc) = (square(0), square(0));
        let p = DpProblem {
            match_cost: &mc,
            source_cost: &sc,
            locks: &[],
            rules: None,
        };
        assert!(matches!(
            check(&p, &DpParams::default()),
            Err(SpritesError::EmptyTarget)
        ));
    }
}
