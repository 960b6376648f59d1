//! Body parts and body-part selection (thesis §3.4.1.1): the 21-joint skeleton
//! is split into torso, head, arms and legs; each target part is matched against
//! every input's part with the skeleton cost of §3.3.2 (angles and length ratios
//! of adjacent limbs, `vsynth_skeleton::cost`), keeping the winner or, when
//! costs differ by less than a threshold, all near-best candidates.

use vsynth_skeleton::cost::{feature_cost, pose_features, CostParams};
use vsynth_skeleton::{SkeletonFrame, Topology};

/// A body part of the 21-joint human skeleton.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Part {
    Torso,
    Head,
    LeftArm,
    RightArm,
    LeftLeg,
    RightLeg,
}

/// All parts, in index order.
pub const PARTS: [Part; 6] = [
    Part::Torso,
    Part::Head,
    Part::LeftArm,
    Part::RightArm,
    Part::LeftLeg,
    Part::RightLeg,
];

impl Part {
    /// Position in [`PARTS`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Debug colour of the part.
    pub fn colour(self) -> [u8; 3] {
        match self {
            Part::Torso => [220, 60, 60],
            Part::Head => [240, 200, 60],
            Part::LeftArm => [60, 110, 230],
            Part::RightArm => [60, 200, 110],
            Part::LeftLeg => [180, 90, 220],
            Part::RightLeg => [60, 200, 220],
        }
    }

    /// Drawing priority when parts overlap in the target (arms over torso, as in a photo).
    pub(crate) fn layer(self) -> u8 {
        match self {
            Part::Torso => 0,
            Part::LeftLeg | Part::RightLeg => 1,
            Part::Head => 2,
            Part::LeftArm | Part::RightArm => 3,
        }
    }
}

/// The part of limb `j` (the bone from `parent(j)` to `j`) in the human21 skeleton.
pub fn limb_part(j: usize) -> Option<Part> {
    Some(match j {
        1 | 2 | 5 | 9 | 13 | 17 => Part::Torso,
        3 | 4 => Part::Head,
        6..=8 => Part::LeftArm,
        10..=12 => Part::RightArm,
        14..=16 => Part::LeftLeg,
        18..=20 => Part::RightLeg,
        _ => return None,
    })
}

/// Joints at the ends of the bones of `part` (handles for its deformation).
pub fn part_joints(topology: &Topology, part: Part) -> Vec<usize> {
    let mut out = Vec::new();
    for j in 0..topology.len() {
        if limb_part(j) == Some(part) {
            if let Some(p) = topology.parent(j) {
                for k in [p, j] {
                    if !out.contains(&k) {
                        out.push(k);
                    }
                }
            }
        }
    }
    out
}

/// The outcome of matching one target part against all inputs.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PartChoice {
    pub part: Part,
    /// Skeleton cost of this part for every input.
    pub costs: Vec<f32>,
    /// Inputs retained for the part, best first: one = a unique winner
    /// (confident), several = ambiguous, to be fused.
    pub candidates: Vec<usize>,
}

impl PartChoice {
    /// True when the part has a unique winner.
    pub fn is_unique(&self) -> bool {
        self.candidates.len() == 1
    }
}

/// Match each part of `target` against each input skeleton (eq. 3.3 restricted
/// to the adjacent-limb pairs whose first limb belongs to the part) and keep the
/// inputs within `ambiguity` of the best cost.
pub fn select_parts(
    topology: &Topology,
    inputs: &[&SkeletonFrame],
    target: &SkeletonFrame,
    cost: &CostParams,
    ambiguity: f32,
) -> Vec<PartChoice> {
    let pairs = topology.adjacent_limb_pairs();
    PARTS
        .iter()
        .map(|&part| {
            let mine: Vec<(usize, usize)> = pairs
                .iter()
                .copied()
                .filter(|&(a, _)| limb_part(a) == Some(part))
                .collect();
            let tf = pose_features(topology, &mine, target, cost);
            let costs: Vec<f32> = inputs
                .iter()
                .map(|s| feature_cost(&pose_features(topology, &mine, s, cost), &tf, cost))
                .collect();
            let best = costs.iter().copied().fold(f32::INFINITY, f32::min);
            let mut candidates: Vec<usize> = (0..costs.len())
                .filter(|&i| costs[i] <= best + ambiguity)
                .collect();
            candidates.sort_by(|&a, &b| costs[a].total_cmp(&costs[b]));
            PartChoice {
                part,
                costs,
                candidates,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use vsynth_scenes::wardrobe;
    use vsynth_skeleton::human21;

    #[test]
    fn each_wardrobe_part_is_won_by_the_input_that_has_it() {
        let s = wardrobe::scene(80, 100, 3);
        let frames: Vec<SkeletonFrame> = s
            .inputs
            .iter()
            .map(|i| SkeletonFrame::from_points(&i.pose))
            .collect();
        let refs: Vec<&SkeletonFrame> = frames.iter().collect();
        let t = SkeletonFrame::from_points(&s.target.pose);
        let ch = select_parts(&human21(), &refs, &t, &CostParams::default(), 0.02);
        let get = |p: Part| ch.iter().find(|c| c.part == p).unwrap().candidates.clone();
        assert_eq!(get(Part::LeftArm), vec![0]);
        assert_eq!(get(Part::RightArm), vec![1]);
        assert_eq!(get(Part::LeftLeg), vec![2]);
        assert_eq!(get(Part::RightLeg), vec![2]);
        // Torso and head are the same in every input: ambiguous, all kept.
        assert_eq!(get(Part::Torso).len(), 3);
        assert_eq!(get(Part::Head).len(), 3);
    }

    #[test]
    fn every_limb_of_human21_has_a_part_and_parts_name_their_joints() {
        for j in 1..21 {
            assert!(limb_part(j).is_some());
        }
        assert_eq!(part_joints(&human21(), Part::LeftArm), vec![5, 6, 7, 8]);
    }
}
