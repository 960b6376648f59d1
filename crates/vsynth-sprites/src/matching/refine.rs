//! Matching refinement by atomic motion blocks, thesis §3.3.2.1.
//!
//! Block boundaries are local maxima of the (smoothed) sequential matching
//! cost `c_t = C(X_t, X_{t+1})`. Each target block votes for the source block
//! that holds most of the frames the first pass chose for it; the second pass
//! restricts each target block to its source block, softens the repeat
//! penalty when the source block is shorter than the target block, allows
//! jumps of up to `src_len / tgt_len` frames when it is longer, and charges
//! `jump_weight` per frame for longer jumps inside a block.

use std::ops::Range;

use super::cost::{feature_cost, CostParams, PoseFeatures};
use super::dp::StepRule;
use super::MAX_SOURCE_FRAMES;
use crate::SpritesError;

/// Parameters of the refinement pass.
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RefineParams {
    /// Run the refinement at all.
    pub enabled: bool,
    /// Radius of the box filter applied to the sequential cost before peak picking.
    pub smoothing_radius: usize,
    /// Shortest block (frames); peaks closer than this are merged.
    pub min_block_len: usize,
    /// A peak must exceed the median sequential cost by this factor.
    pub peak_factor: f32,
    /// Cost per frame of a jump beyond the allowed one inside a block.
    pub jump_weight: f32,
    /// The refined path is kept only if its mean pose cost is at most this
    /// fraction above the global pass's (guards against missed block boundaries).
    pub max_pose_cost_increase: f32,
}

impl Default for RefineParams {
    fn default() -> Self {
        Self {
            enabled: true,
            smoothing_radius: 2,
            min_block_len: 10,
            peak_factor: 1.5,
            jump_weight: 0.05,
            max_pose_cost_increase: 0.25,
        }
    }
}

impl RefineParams {
    /// Check the ranges of every field.
    pub fn validate(&self) -> Result<(), SpritesError> {
        if self.smoothing_radius > MAX_SMOOTHING_RADIUS {
            return Err(SpritesError::invalid(
                "refine.smoothing_radius",
                format!("0..={MAX_SMOOTHING_RADIUS}"),
                self.smoothing_radius,
            ));
        }
        if self.min_block_len == 0 || self.min_block_len > MAX_SOURCE_FRAMES {
            return Err(SpritesError::invalid(
                "refine.min_block_len",
                format!("1..={MAX_SOURCE_FRAMES}"),
                self.min_block_len,
            ));
        }
        for (name, v) in [
            ("refine.peak_factor", self.peak_factor),
            ("refine.jump_weight", self.jump_weight),
            ("refine.max_pose_cost_increase", self.max_pose_cost_increase),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SpritesError::invalid(name, "a finite number >= 0", v));
            }
        }
        Ok(())
    }
}

/// Widest box filter on the sequential cost (frames each side).
pub const MAX_SMOOTHING_RADIUS: usize = 1000;

/// `c_t = C(X_t, X_{t+1})` for consecutive frames (length n−1).
pub fn sequential_cost(features: &[PoseFeatures], params: &CostParams) -> Vec<f32> {
    features
        .windows(2)
        .map(|w| feature_cost(&w[0], &w[1], params))
        .collect()
}

/// Split `0..n` into blocks at the local maxima of the sequential cost.
pub fn detect_blocks(seq_cost: &[f32], n: usize, params: &RefineParams) -> Vec<Range<usize>> {
    if n == 0 {
        return vec![];
    }
    let r = params.smoothing_radius;
    let m = seq_cost.len();
    let smooth: Vec<f32> = (0..m)
        .map(|t| {
            let (a, b) = (
                t.saturating_sub(r),
                t.saturating_add(r).saturating_add(1).min(m),
            );
            seq_cost[a..b].iter().sum::<f32>() / (b - a) as f32
        })
        .collect();
    let mut sorted = smooth.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
    let thr = median * params.peak_factor;
    let half = (params.min_block_len / 2).max(1);
    let mut cuts = Vec::new();
    for t in 0..m {
        let (a, b) = (t.saturating_sub(half), (t + half + 1).min(m));
        let v = smooth[t];
        // Strict on the left so plateaus yield one peak.
        let is_max =
            smooth[a..t].iter().all(|&x| x < v) && smooth[t + 1..b].iter().all(|&x| x <= v);
        if is_max && v > thr {
            // Place the cut at the raw maximum near the smoothed peak.
            let (ra, rb) = (
                t.saturating_sub(r),
                t.saturating_add(r).saturating_add(1).min(m),
            );
            let peak = (ra..rb)
                .max_by(|&x, &y| seq_cost[x].total_cmp(&seq_cost[y]))
                .unwrap_or(t);
            let cut = peak + 1;
            let last = cuts.last().copied().unwrap_or(0);
            if cut - last >= params.min_block_len && n - cut >= params.min_block_len {
                cuts.push(cut);
            }
        }
    }
    let mut blocks = Vec::new();
    let mut start = 0;
    for c in cuts {
        blocks.push(start..c);
        start = c;
    }
    blocks.push(start..n);
    blocks
}

/// For each target block the source block with most first-pass votes.
pub fn vote(
    target_blocks: &[Range<usize>],
    source_blocks: &[Range<usize>],
    first_pass: &[usize],
) -> Vec<usize> {
    target_blocks
        .iter()
        .map(|tb| {
            let mut votes = vec![0usize; source_blocks.len()];
            for &j in &first_pass[tb.clone()] {
                if let Some(b) = source_blocks.iter().position(|sb| sb.contains(&j)) {
                    votes[b] += 1;
                }
            }
            votes
                .iter()
                .enumerate()
                .max_by_key(|(i, v)| (**v, usize::MAX - *i))
                .map_or(0, |(i, _)| i)
        })
        .collect()
}

/// Per-target DP rules for the restricted second pass.
pub fn rules(
    target_blocks: &[Range<usize>],
    source_blocks: &[Range<usize>],
    assignment: &[usize],
    params: &RefineParams,
) -> Vec<StepRule> {
    let n: usize = target_blocks.iter().map(|b| b.len()).sum();
    let mut out = Vec::with_capacity(n);
    for (tb, &sbi) in target_blocks.iter().zip(assignment) {
        let sb = &source_blocks[sbi];
        let ratio = sb.len() as f32 / tb.len().max(1) as f32;
        let rule = StepRule {
            lo: sb.start,
            hi: sb.end,
            repeat_scale: ratio.min(1.0),
            free_jump: ratio.max(1.0).ceil(),
            jump_weight: params.jump_weight,
        };
        out.extend(std::iter::repeat_n(rule, tb.len()));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_split_at_the_peaks_of_the_sequential_cost() {
        let mut c = vec![0.1f32; 59];
        c[19] = 2.0;
        c[39] = 3.0;
        let b = detect_blocks(&c, 60, &RefineParams::default());
        assert_eq!(b, vec![0..20, 20..40, 40..60]);
        // Flat cost: one block.
        assert_eq!(
            detect_blocks(&[0.5; 29], 30, &RefineParams::default()),
            vec![0..30]
        );
    }

    #[test]
    fn votes_pick_the_source_block_chosen_most_and_rules_follow_block_lengths() {
        let tb = vec![0..4, 4..8];
        let sb = vec![0..10, 10..12];
        let a = vote(&tb, &sb, &[1, 2, 11, 3, 11, 11, 10, 5]);
        assert_eq!(a, vec![0, 1]);
        let r = rules(&tb, &sb, &a, &RefineParams::default());
        assert_eq!(r.len(), 8);
        assert_eq!(
            (r[0].lo, r[0].hi, r[0].free_jump, r[0].repeat_scale),
            (0, 10, 3.0, 1.0)
        );
        assert_eq!((r[5].lo, r[5].hi, r[5].repeat_scale), (10, 12, 0.5));
    }
}
