//! Skeleton matching, thesis §3.3.2: the cost of eqs. 3.1–3.3 ([`cost`]), the
//! dynamic program of Table 3.1 ([`dp`]) and the block refinement of
//! §3.3.2.1 ([`refine`]). [`match_skeletons`] runs the whole pipeline.

mod beam;
pub use vsynth_skeleton::cost;
pub mod dp;
pub mod plot;
pub mod refine;
pub mod scan;

use std::ops::Range;

use vsynth_core::progress::SubProgress;
use vsynth_core::Progress;

pub use cost::{cost_matrix, sequence_features, skeleton_cost, CostMatrix, CostParams};
pub use dp::{freeze_and_fluctuations, DpMode, DpParams, DpResult};
pub use refine::RefineParams;

use crate::skeleton::{check_compatible, SkeletonSequence};
use crate::SpritesError;

/// Most source frames (the S×S cost matrix is `4·S²` bytes).
pub const MAX_SOURCE_FRAMES: usize = 12_000;
/// Most target frames.
pub const MAX_TARGET_FRAMES: usize = 200_000;

/// A user pin: target frame `target` must show source frame `source`.
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Lock {
    pub target: usize,
    pub source: usize,
}

/// Parameters of [`match_skeletons`].
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MatchParams {
    #[cfg_attr(feature = "schema", schema(default))]
    pub cost: CostParams,
    #[cfg_attr(feature = "schema", schema(default))]
    pub dp: DpParams,
    /// Weight of the smoothness term `C(S_j, S_k)` between consecutive choices.
    pub transition_weight: f32,
    #[cfg_attr(feature = "schema", schema(default))]
    pub refine: RefineParams,
    pub locks: Vec<Lock>,
}

impl Default for MatchParams {
    fn default() -> Self {
        Self {
            cost: CostParams::default(),
            dp: DpParams::default(),
            transition_weight: 1.0,
            refine: RefineParams::default(),
            locks: Vec::new(),
        }
    }
}

impl MatchParams {
    /// Check the ranges of every field (done by [`match_skeletons`] first;
    /// job adapters call it at submission).
    pub fn validate(&self) -> Result<(), SpritesError> {
        self.cost.validate()?;
        self.refine.validate()?;
        for (name, v) in [
            ("dp.repeat_weight", self.dp.repeat_weight),
            ("dp.fluctuation_weight", self.dp.fluctuation_weight),
            ("transition_weight", self.transition_weight),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SpritesError::invalid(name, "a finite number >= 0", v));
            }
        }
        Ok(())
    }
}

/// Result of [`match_skeletons`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MatchResult {
    /// Chosen source frame per target frame.
    pub chosen: Vec<usize>,
    /// Pose cost `C(T_i, S_chosen[i])` per target frame.
    pub cost: Vec<f32>,
    /// Lowest pose cost available per target frame (`min_j C(T_i, S_j)`).
    pub best_cost: Vec<f32>,
    /// DP objective of the final path.
    pub total_cost: f64,
    /// The global pass's choice (before refinement).
    pub first_pass: Vec<usize>,
    pub target_blocks: Vec<Range<usize>>,
    pub source_blocks: Vec<Range<usize>>,
    /// Source block index assigned to each target block (empty without refinement).
    pub block_assignment: Vec<usize>,
    pub max_freeze_frames: usize,
    pub fluctuations: usize,
}

/// Match a target skeleton sequence against source skeletons: returns the
/// source frame to show for every target frame.
pub fn match_skeletons(
    source: &SkeletonSequence,
    target: &SkeletonSequence,
    params: &MatchParams,
    progress: &dyn Progress,
) -> Result<MatchResult, SpritesError> {
    if target.is_empty() {
        return Err(SpritesError::EmptyTarget);
    }
    if source.is_empty() {
        return Err(SpritesError::EmptySource);
    }
    check_compatible(&source.topology, &target.topology)?;
    source.validate(None)?;
    target.validate(None)?;
    params.validate()?;
    if source.len() > MAX_SOURCE_FRAMES {
        return Err(SpritesError::LimitExceeded {
            what: "source frames".into(),
            limit: MAX_SOURCE_FRAMES as u64,
            got: source.len() as u64,
        });
    }
    if target.len() > MAX_TARGET_FRAMES {
        return Err(SpritesError::LimitExceeded {
            what: "target frames".into(),
            limit: MAX_TARGET_FRAMES as u64,
            got: target.len() as u64,
        });
    }
    if !(params.transition_weight.is_finite() && params.transition_weight >= 0.0) {
        return Err(SpritesError::invalid(
            "transition_weight",
            "a finite non-negative number",
            params.transition_weight,
        ));
    }
    for l in &params.locks {
        if l.target >= target.len() || l.source >= source.len() {
            return Err(SpritesError::invalid(
                "locks",
                format!("target < {} and source < {}", target.len(), source.len()),
                format!("target {} → source {}", l.target, l.source),
            ));
        }
    }
    crate::checkpoint(progress)?;
    progress.report("matching", 0.0, "features and cost matrices");
    let sf = sequence_features(source, &params.cost);
    let tf = sequence_features(target, &params.cost);
    let mc = cost_matrix(&tf, &sf, &params.cost, 1.0);
    let sc = cost_matrix(&sf, &sf, &params.cost, params.transition_weight);
    crate::checkpoint(progress)?;
    let locks: Vec<(usize, usize)> = params.locks.iter().map(|l| (l.target, l.source)).collect();
    let problem = dp::DpProblem {
        match_cost: &mc,
        source_cost: &sc,
        locks: &locks,
        rules: None,
    };
    let first = dp::solve(&problem, &params.dp, &SubProgress::new(progress, 0.1, 0.55))?;
    let (mut chosen, mut total) = (first.chosen.clone(), first.total_cost);
    let (mut tblocks, mut sblocks, mut assignment) = (
        std::iter::once(0..target.len()).collect::<Vec<_>>(),
        std::iter::once(0..source.len()).collect::<Vec<_>>(),
        vec![],
    );
    if params.refine.enabled {
        let tseq = refine::sequential_cost(&tf, &params.cost);
        let sseq = refine::sequential_cost(&sf, &params.cost);
        tblocks = refine::detect_blocks(&tseq, target.len(), &params.refine);
        sblocks = refine::detect_blocks(&sseq, source.len(), &params.refine);
        assignment = refine::vote(&tblocks, &sblocks, &first.chosen);
        let rules = refine::rules(&tblocks, &sblocks, &assignment, &params.refine);
        let restricted = dp::DpProblem {
            rules: Some(&rules),
            ..problem
        };
        match dp::solve(
            &restricted,
            &params.dp,
            &SubProgress::new(progress, 0.55, 1.0),
        ) {
            Ok(r) => {
                // Keep the refined path unless it fits the target clearly worse.
                let mean = |c: &[usize]| {
                    c.iter()
                        .enumerate()
                        .map(|(i, &j)| mc.get(i, j) as f64)
                        .sum::<f64>()
                        / c.len() as f64
                };
                let (before, after) = (mean(&first.chosen), mean(&r.chosen));
                if after <= before * (1.0 + params.refine.max_pose_cost_increase as f64) + 1e-3 {
                    chosen = r.chosen;
                    total = r.total_cost;
                } else {
                    progress.warn(&format!(
                        "refinement rejected: mean pose cost would rise from {before:.4} to {after:.4}"
                    ));
                    assignment.clear();
                }
            }
            Err(SpritesError::InvalidInput { .. }) => {
                // Locks outside the voted blocks make the restricted pass infeasible: keep the global pass.
                progress.warn("refinement skipped: the locks are incompatible with the detected motion blocks");
                assignment.clear();
            }
            Err(e) => return Err(e),
        }
    }
    let cost: Vec<f32> = chosen
        .iter()
        .enumerate()
        .map(|(i, &j)| mc.get(i, j))
        .collect();
    let best_cost: Vec<f32> = (0..target.len())
        .map(|i| mc.row(i).iter().copied().fold(f32::INFINITY, f32::min))
        .collect();
    let (max_freeze_frames, fluctuations) = freeze_and_fluctuations(&chosen);
    progress.report("matching", 1.0, "done");
    Ok(MatchResult {
        chosen,
        cost,
        best_cost,
        total_cost: total,
        first_pass: first.chosen,
        target_blocks: tblocks,
        source_blocks: sblocks,
        block_assignment: assignment,
        max_freeze_frames,
        fluctuations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::{human21, SkeletonError, SkeletonFrame};
    use vsynth_core::NoProgress;

    /// A figure whose left forearm angle is `a` and right arm `b`.
    fn pose(a: f32, b: f32) -> SkeletonFrame {
        let mut p = [[0.0f32; 2]; 21];
        let base = vsynth_scenes::puppet::rest_pose([100.0, 100.0], 1.0);
        p.copy_from_slice(&base);
        let el = p[crate::skeleton::joints::LEFT_ELBOW];
        p[crate::skeleton::joints::LEFT_WRIST] = [el[0] + 20.0 * a.cos(), el[1] + 20.0 * a.sin()];
        let re = p[crate::skeleton::joints::RIGHT_ELBOW];
        p[crate::skeleton::joints::RIGHT_WRIST] = [re[0] + 20.0 * b.cos(), re[1] + 20.0 * b.sin()];
        SkeletonFrame::from_points(&p)
    }

    #[test]
    fn matching_validates_inputs_with_structured_errors() {
        let s = SkeletonSequence::new(human21(), 25.0, vec![pose(0.0, 0.0)]);
        let empty = SkeletonSequence::new(human21(), 25.0, vec![]);
        let p = MatchParams::default();
        assert!(matches!(
            match_skeletons(&s, &empty, &p, &NoProgress),
            Err(SpritesError::EmptyTarget)
        ));
        let mut other = s.clone();
        other.topology.joints[3].name = "skull".into();
        assert!(matches!(
            match_skeletons(&s, &other, &p, &NoProgress),
            Err(SpritesError::Skeleton(
                SkeletonError::TopologyMismatch { .. }
            ))
        ));
        let bad = MatchParams {
            locks: vec![Lock {
                target: 0,
                source: 5,
            }],
            ..MatchParams::default()
        };
        assert!(match_skeletons(&s, &s, &bad, &NoProgress).is_err());
    }

    #[test]
    fn target_motion_is_matched_to_the_source_frames_showing_the_same_pose() {
        // Source: left arm sweeps (block 1), then right arm sweeps (block 2).
        let mut src = Vec::new();
        for i in 0..60 {
            src.push(pose(i as f32 * 0.05, 0.0));
        }
        for i in 0..60 {
            src.push(pose(0.0, 3.0 - i as f32 * 0.05));
        }
        // Target: the right-arm sweep at a slower pace, then the left at a faster one.
        let mut tgt = Vec::new();
        for i in 0..80 {
            tgt.push(pose(0.0, 3.0 - i as f32 * 0.0375));
        }
        for i in 0..30 {
            tgt.push(pose(i as f32 * 0.1, 0.0));
        }
        let s = SkeletonSequence::new(human21(), 25.0, src);
        let t = SkeletonSequence::new(human21(), 25.0, tgt);
        let r = match_skeletons(&s, &t, &MatchParams::default(), &NoProgress).unwrap();
        for i in 5..75 {
            assert!(r.chosen[i] >= 60, "target {i} → {}", r.chosen[i]);
        }
        for i in 85..110 {
            assert!(r.chosen[i] < 60, "target {i} → {}", r.chosen[i]);
        }
        let excess: f32 = r
            .cost
            .iter()
            .zip(&r.best_cost)
            .map(|(a, b)| a - b)
            .sum::<f32>()
            / r.cost.len() as f32;
        assert!(excess < 0.05, "{excess}");
        assert!(r.max_freeze_frames <= 4, "{:?}", r.chosen);
        let locked = MatchParams {
            locks: vec![Lock {
                target: 20,
                source: 3,
            }],
            ..MatchParams::default()
        };
        assert_eq!(
            match_skeletons(&s, &t, &locked, &NoProgress)
                .unwrap()
                .chosen[20],
            3
        );
    }
}
