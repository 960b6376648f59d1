//! The pose-synthesis fallback of frame matching (thesis §3.4, used by the
//! §3.3.2 animation): target frames whose best source frame still poses badly
//! are synthesised from the source frames whose poses match them best.
//!
//! 1. [`select_fallback_frames`]: the worst matches above a cost threshold,
//!    worst first, at most `max_frames`;
//! 2. per selected frame, the `candidates` source frames nearest in pose
//!    ([`fallback_candidates`]), and the target skeleton moved and scaled onto
//!    the best of them ([`align_skeleton`]): matching is invariant to position
//!    and scale, pose synthesis is not;
//! 3. [`synthesize_fallback`] runs [`crate::synthesize_frame`] on each and
//!    keeps the frames it could not synthesise apart (they keep their matched
//!    source frame).

use std::collections::BTreeMap;

use image::RgbImage;
use serde::{Deserialize, Serialize};
use vsynth_core::video::FrameSource;
use vsynth_core::Progress;
use vsynth_skeleton::cost::PoseFeatures;
use vsynth_skeleton::cost::{cost_matrix, sequence_features, CostParams};
use vsynth_skeleton::{SkeletonFrame, SkeletonSequence, Topology};

use crate::{synthesize_frame, PoseError, PoseParams};

/// Parameters of the fallback ([`synthesize_fallback`]).
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FallbackParams {
    /// Target frames whose matched pose cost exceeds this are synthesised
    /// (None = never; else finite and ≥ 0).
    pub synthesize_above: Option<f32>,
    /// At most this many frames are synthesised, the worst first (default 50).
    pub max_frames: usize,
    /// Source frames offered to pose synthesis per target frame (default 24, ≥ 1).
    pub candidates: usize,
    /// Colour distance to the background plate above which a source pixel is
    /// the figure (default 30, > 0).
    pub plate_threshold: f32,
    /// Settings of the pose synthesis itself.
    #[cfg_attr(feature = "schema", schema(value_type = Object))]
    pub pose: PoseParams,
}

impl Default for FallbackParams {
    fn default() -> Self {
        Self {
            synthesize_above: None,
            max_frames: 50,
            candidates: 24,
            plate_threshold: 30.0,
            pose: PoseParams::default(),
        }
    }
}

impl FallbackParams {
    /// Check the bounds of every field; errors name the field.
    pub fn validate(&self) -> Result<(), PoseError> {
        if let Some(t) = self.synthesize_above {
            if !(t.is_finite() && t >= 0.0) {
                return Err(PoseError::invalid(
                    "synthesize_above",
                    "a finite non-negative pose cost",
                    t,
                ));
            }
        }
        if self.candidates == 0 {
            return Err(PoseError::invalid("candidates", "at least 1", 0));
        }
        if !(self.plate_threshold.is_finite() && self.plate_threshold > 0.0) {
            return Err(PoseError::invalid(
                "plate_threshold",
                "a finite positive colour distance",
                self.plate_threshold,
            ));
        }
        Ok(())
    }
}

/// What the fallback produced.
#[derive(Debug, Default)]
pub struct FallbackOutput {
    /// Synthesised frames by target frame index.
    pub frames: BTreeMap<usize, RgbImage>,
    /// Target frames that could not be synthesised, with the reason; they
    /// keep their matched source frame.
    pub failed: Vec<(usize, PoseError)>,
}

/// The target frames to synthesise: those whose matched cost exceeds
/// `params.synthesize_above`, worst first, at most `params.max_frames`.
pub fn select_fallback_frames(cost: &[f32], params: &FallbackParams) -> Vec<usize> {
    let mut worst: Vec<usize> = match params.synthesize_above {
        Some(t) => (0..cost.len()).filter(|&i| cost[i] > t).collect(),
        None => Vec::new(),
    };
    worst.sort_by(|&a, &b| cost[b].total_cmp(&cost[a]));
    worst.truncate(params.max_frames);
    worst
}

/// `target` moved and scaled onto `reference` (same root position, same mean
/// bone length): matching is invariant to both, pose synthesis is not.
/// Without a root joint in both frames `target` is returned unchanged.
pub fn align_skeleton(
    topology: &Topology,
    target: &SkeletonFrame,
    reference: &SkeletonFrame,
) -> SkeletonFrame {
    let bone = |f: &SkeletonFrame| -> f32 {
        let (mut sum, mut n) = (0.0f32, 0usize);
        for j in 0..topology.len() {
            if let (Some(a), Some(b)) = (
                f.joints.get(j).copied().flatten(),
                topology
                    .parent(j)
                    .and_then(|p| f.joints.get(p).copied().flatten()),
            ) {
                sum += ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
                n += 1;
            }
        }
        if n == 0 {
            1.0
        } else {
            sum / n as f32
        }
    };
    let root = (0..topology.len())
        .find(|&j| topology.parent(j).is_none())
        .unwrap_or(0);
    let (Some(rt), Some(rr)) = (
        target.joints.get(root).copied().flatten(),
        reference.joints.get(root).copied().flatten(),
    ) else {
        return target.clone();
    };
    let k = bone(reference) / bone(target).max(1e-6);
    SkeletonFrame {
        joints: target
            .joints
            .iter()
            .map(|p| p.map(|p| [rr[0] + k * (p[0] - rt[0]), rr[1] + k * (p[1] - rt[1])]))
            .collect(),
        confidence: None,
    }
}

/// The at most `count` source frames (of the first `available`) whose poses
/// are nearest to `target` by the eq. 3.3 cost, nearest first.
pub fn fallback_candidates(
    source_features: &[PoseFeatures],
    target_feature: &[PoseFeatures],
    cost: &CostParams,
    available: usize,
    count: usize,
) -> Vec<usize> {
    let costs = cost_matrix(target_feature, source_features, cost, 1.0);
    let mut cand: Vec<usize> = (0..source_features.len().min(available)).collect();
    cand.sort_by(|&a, &b| costs.get(0, a).total_cmp(&costs.get(0, b)));
    cand.truncate(count);
    cand
}

/// What the fallback reads: the skeletons, the source video they belong to
/// and its background plate.
pub struct FallbackInput<'a> {
    /// Skeletons of the source video's frames.
    pub source: &'a SkeletonSequence,
    /// The target motion.
    pub target: &'a SkeletonSequence,
    /// The pose cost the matching used (eq. 3.3).
    pub cost: &'a CostParams,
    /// The source video.
    pub video: &'a mut dyn FrameSource,
    /// Its static background (the temporal median).
    pub plate: &'a RgbImage,
}

/// Synthesise the target frames `frames` (from [`select_fallback_frames`])
/// from the source frames nearest in pose. A frame that cannot be
/// synthesised is listed in [`FallbackOutput::failed`]; cancellation and
/// errors reading the video stop the whole run.
pub fn synthesize_fallback(
    input: FallbackInput<'_>,
    frames: &[usize],
    params: &FallbackParams,
    progress: &dyn Progress,
) -> Result<FallbackOutput, PoseError> {
    params.validate()?;
    let FallbackInput {
        source,
        target,
        cost,
        video,
        plate,
    } = input;
    if let Some(&i) = frames.iter().find(|&&i| i >= target.len()) {
        return Err(PoseError::invalid(
            "frames",
            format!("target frames < {}", target.len()),
            i,
        ));
    }
    let mut out = FallbackOutput::default();
    if frames.is_empty() {
        return Ok(out);
    }
    let available = video.info().frame_count as usize;
    let sf = sequence_features(source, cost);
    let tf = sequence_features(target, cost);
    for (n, &i) in frames.iter().enumerate() {
        progress.report(
            "synthesize",
            n as f64 / frames.len() as f64,
            &format!("pose synthesis for target frame {i}"),
        );
        let cand = fallback_candidates(&sf, &tf[i..i + 1], cost, available, params.candidates);
        let images = cand
            .iter()
            .map(|&k| video.frame(k as u64))
            .collect::<Result<Vec<_>, _>>()?;
        let refs: Vec<&RgbImage> = images.iter().collect();
        let skels: Vec<SkeletonFrame> = cand.iter().map(|&k| source.frames[k].clone()).collect();
        let Some(&best) = cand.first() else {
            out.failed.push((
                i,
                PoseError::InputCount {
                    expected: "at least one source frame".into(),
                    got: 0,
                },
            ));
            continue;
        };
        let aligned = align_skeleton(&source.topology, &target.frames[i], &source.frames[best]);
        match synthesize_frame(
            &refs,
            &skels,
            plate,
            params.plate_threshold,
            &source.topology,
            &aligned,
            &params.pose,
            progress,
        ) {
            Ok(img) => {
                out.frames.insert(i, img);
            }
            Err(PoseError::Canceled) => return Err(PoseError::Canceled),
            Err(e) => out.failed.push((i, e)),
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use vsynth_core::video::MemorySource;
    use vsynth_core::NoProgress;
    use vsynth_skeleton::human21;

    fn pose(dx: f32, scale: f32) -> SkeletonFrame {
        let pts: Vec<[f32; 2]> = (0..21)
            .map(|j| {
                let (x, y) = ((j % 5) as f32 * 4.0, (j / 5) as f32 * 6.0);
                [dx + scale * x, 10.0 + scale * y]
            })
            .collect();
        SkeletonFrame::from_points(&pts)
    }

    #[test]
    fn the_worst_matches_above_the_threshold_are_selected_worst_first_up_to_the_cap() {
        let cost = [0.1, 0.9, 0.5, 0.7, 0.2];
        let p = FallbackParams {
            synthesize_above: Some(0.3),
            max_frames: 2,
            ..FallbackParams::default()
        };
        assert_eq!(select_fallback_frames(&cost, &p), vec![1, 3]);
        let all = FallbackParams {
            max_frames: 10,
            ..p.clone()
        };
        assert_eq!(select_fallback_frames(&cost, &all), vec![1, 3, 2]);
        assert!(select_fallback_frames(&cost, &FallbackParams::default()).is_empty());
    }

    #[test]
    fn an_aligned_skeleton_takes_the_reference_root_and_bone_length() {
        let topo = human21();
        let target = pose(100.0, 2.0);
        let reference = pose(5.0, 1.0);
        let a = align_skeleton(&topo, &target, &reference);
        let root = (0..topo.len())
            .find(|&j| topo.parent(j).is_none())
            .unwrap_or(0);
        let (ar, rr) = (a.joints[root].unwrap(), reference.joints[root].unwrap());
        assert!((ar[0] - rr[0]).abs() < 1e-4 && (ar[1] - rr[1]).abs() < 1e-4);
        // Same shape at half the scale: every joint lands on the reference's.
        for (p, q) in a.joints.iter().zip(&reference.joints) {
            let (p, q) = (p.unwrap(), q.unwrap());
            assert!(
                (p[0] - q[0]).abs() < 1e-3 && (p[1] - q[1]).abs() < 1e-3,
                "{p:?} {q:?}"
            );
        }
    }

    #[test]
    fn a_target_without_a_root_joint_is_left_unchanged() {
        let topo = human21();
        let mut target = pose(3.0, 1.0);
        let root = (0..topo.len())
            .find(|&j| topo.parent(j).is_none())
            .unwrap_or(0);
        target.joints[root] = None;
        assert_eq!(align_skeleton(&topo, &target, &pose(50.0, 3.0)), target);
    }

    #[test]
    fn candidates_are_the_nearest_poses_among_the_available_frames() {
        let topo = human21();
        // Poses differ in shape (horizontal stretch), not only in place and size.
        let stretched = |k: f32| {
            let mut f = pose(0.0, 1.0);
            for p in f.joints.iter_mut().flatten() {
                p[0] *= k;
            }
            f
        };
        let frames = vec![
            stretched(1.0),
            stretched(1.6),
            stretched(1.1),
            stretched(3.0),
        ];
        let source = SkeletonSequence::new(topo.clone(), 25.0, frames);
        let target = SkeletonSequence::new(topo, 25.0, vec![pose(40.0, 1.0)]);
        let cp = CostParams::default();
        let sf = sequence_features(&source, &cp);
        let tf = sequence_features(&target, &cp);
        let all = fallback_candidates(&sf, &tf, &cp, 4, 4);
        assert_eq!(all.len(), 4);
        assert_eq!(
            all[0], 0,
            "the identical pose (translated) comes first: {all:?}"
        );
        assert_eq!(fallback_candidates(&sf, &tf, &cp, 2, 4).len(), 2);
        assert_eq!(fallback_candidates(&sf, &tf, &cp, 4, 1), vec![all[0]]);
    }

    #[test]
    fn a_frame_that_cannot_be_synthesised_is_reported_and_the_run_goes_on() {
        let topo = human21();
        let source = SkeletonSequence::new(topo.clone(), 25.0, vec![pose(2.0, 1.0); 3]);
        let target = SkeletonSequence::new(topo, 25.0, vec![pose(2.0, 1.0); 2]);
        let images = vec![RgbImage::new(40, 50); 3];
        let mut video = MemorySource::new(images, 25.0).expect("frames");
        let plate = RgbImage::new(40, 50);
        // One candidate: pose synthesis needs at least two photos.
        let params = FallbackParams {
            synthesize_above: Some(0.0),
            candidates: 1,
            ..FallbackParams::default()
        };
        let out = synthesize_fallback(
            FallbackInput {
                source: &source,
                target: &target,
                cost: &CostParams::default(),
                video: &mut video,
                plate: &plate,
            },
            &[1, 0],
            &params,
            &NoProgress,
        )
        .expect("the run itself succeeds");
        assert!(out.frames.is_empty());
        let failed: Vec<usize> = out.failed.iter().map(|(i, _)| *i).collect();
        assert_eq!(failed, vec![1, 0]);
        assert!(matches!(out.failed[0].1, PoseError::InputCount { .. }));
    }

    #[test]
    fn bad_fallback_params_name_their_field() {
        use vsynth_core::{Classify, ErrorKind};
        let bad = FallbackParams {
            synthesize_above: Some(-1.0),
            ..FallbackParams::default()
        };
        let e = bad.validate().expect_err("negative threshold");
        assert_eq!(
            e.kind(),
            ErrorKind::Invalid {
                field: Some("synthesize_above".into())
            }
        );
        let zero = FallbackParams {
            candidates: 0,
            ..FallbackParams::default()
        };
        assert!(zero.validate().is_err());
        assert!(FallbackParams::default().validate().is_ok());
    }
}
