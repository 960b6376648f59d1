//! Semi-automatic joint tracking, thesis §3.3.1.
//!
//! The user marks the joints in the first frame; every joint is tracked into
//! each next frame with the pyramidal Lucas–Kanade tracker of
//! [`vsynth_core::track`]. A track that fails (forward–backward error,
//! residual, texture) is *lost*: the joint is re-acquired by tracking from the
//! last good frame's image, and user corrections restart it. Chained
//! frame-to-frame tracking drifts (each frame's template is cut where the
//! last estimate was), so every result is re-aligned to the joint's *key
//! template* (first frame or latest correction) with a robust, Tukey-weighted
//! Lucas–Kanade step, kept when most of the window matches the key and the
//! shift is small (the drift-corrected template update of Matthews, Ishikawa
//! and Baker, 2004). Frames the user
//! marks as occluded, and lost frames, are filled by linear interpolation
//! between the good frames before and after (held at the ends). Each joint
//! gets a confidence: tracked ≈ 1 (lowered by the forward–backward error),
//! corrected 1, interpolated 0.3, and 0 when no later good frame exists (the
//! joint then follows its parent rigidly from its last good position).
//!
//! A correction need not re-track the whole clip: [`resume()`] continues an
//! earlier result from the corrected frame `k` ([`TrackParams::resume_from`],
//! the [`previous`] module): frames before `k` are copied from it
//! and the tracker's state at `k` is rebuilt from it, so frames `k..` are what
//! a full [`track`] with the same params gives, bit for bit.

use std::collections::BTreeMap;
use std::sync::Arc;

use image::Rgb;
use vsynth_core::track::{track_points, LkParams, LkPyramid};
use vsynth_core::video::FrameSource;
use vsynth_core::{Frame, Progress};

use crate::skeleton::{SkeletonError, SkeletonFrame, SkeletonSequence, Topology};
use crate::SpritesError;

pub mod previous;
pub use previous::PreviousTrack;

/// A user correction: joint `joint` is at `position` in frame `frame`.
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JointCorrection {
    pub frame: usize,
    pub joint: usize,
    pub position: [f32; 2],
}

/// A user mark: joints (all when `joints` is empty) are occluded in frames `start..=end`.
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OcclusionMark {
    pub start: usize,
    pub end: usize,
    #[serde(default)]
    pub joints: Vec<usize>,
}

/// The fields of [`TrackParams`] that decide where the tracker puts a joint,
/// as recorded in a result ([`TrackParams::tracker_settings`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerSettings {
    pub lk: LkParams,
    pub predict_velocity: bool,
    pub max_limb_stretch: f32,
    pub drift_correction: bool,
    pub max_drift_correction: f32,
    pub min_key_support: f32,
}

impl TrackerSettings {
    /// The name of the first setting that differs from `other`'s, with both values.
    pub fn first_difference(&self, other: &Self) -> Option<(&'static str, String, String)> {
        let d = |name: &'static str, a: &dyn std::fmt::Debug, b: &dyn std::fmt::Debug| {
            Some((name, format!("{a:?}"), format!("{b:?}")))
        };
        if self.lk != other.lk {
            return d("lk", &self.lk, &other.lk);
        }
        if self.predict_velocity != other.predict_velocity {
            return d(
                "predict_velocity",
                &self.predict_velocity,
                &other.predict_velocity,
            );
        }
        if self.max_limb_stretch != other.max_limb_stretch {
            return d(
                "max_limb_stretch",
                &self.max_limb_stretch,
                &other.max_limb_stretch,
            );
        }
        if self.drift_correction != other.drift_correction {
            return d(
                "drift_correction",
                &self.drift_correction,
                &other.drift_correction,
            );
        }
        if self.max_drift_correction != other.max_drift_correction {
            return d(
                "max_drift_correction",
                &self.max_drift_correction,
                &other.max_drift_correction,
            );
        }
        if self.min_key_support != other.min_key_support {
            return d(
                "min_key_support",
                &self.min_key_support,
                &other.min_key_support,
            );
        }
        None
    }
}

/// Parameters of [`track`] (JSON with every field optional).
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackParams {
    /// The Lucas–Kanade settings (window, levels, failure thresholds).
    #[cfg_attr(feature = "schema", schema(default))]
    pub lk: LkParams,
    /// Corrections (restart points), any order.
    pub corrections: Vec<JointCorrection>,
    pub occlusions: Vec<OcclusionMark>,
    /// Track only frames `0..max_frames` (None = all).
    pub max_frames: Option<usize>,
    /// Predict each joint's next position from its last velocity (helps fast limbs).
    pub predict_velocity: bool,
    /// A tracked joint farther from its parent than this factor times the
    /// first-frame limb length (+2 px) is treated as a failed track.
    pub max_limb_stretch: f32,
    /// Re-align every frame-to-frame result to the joint's key template (its
    /// first frame or latest user correction) with a robust Lucas–Kanade step
    /// (the drift-corrected template update of Matthews et al. 2004).
    pub drift_correction: bool,
    /// A drift correction that moves the point farther than this (pixels) is
    /// distrusted and the frame-to-frame result kept.
    pub max_drift_correction: f32,
    /// Least fraction of the window that must match the key template
    /// (intensity residual < 0.03) for a drift correction to be trusted.
    pub min_key_support: f32,
    /// Fail (rather than succeed with a warning) when the fraction of tracked
    /// joint-frames ([`TrackResult::tracked_fraction`]) is below this (0..=1).
    #[serde(default)]
    pub min_tracked_fraction: Option<f64>,
    /// Continue an earlier result of the same video from this frame (which
    /// must have a correction in `corrections`): frames before it are copied
    /// from the previous result, the video is tracked from it on ([`resume()`]).
    /// None = track the whole clip.
    #[serde(default)]
    pub resume_from: Option<usize>,
}

impl Default for TrackParams {
    fn default() -> Self {
        Self {
            lk: LkParams {
                window_radius: 4,
                levels: 4,
                search_radius: 12,
                max_fb_error: 1.0,
                max_residual: 0.15,
                ..LkParams::default()
            },
            corrections: Vec::new(),
            occlusions: Vec::new(),
            max_frames: None,
            predict_velocity: true,
            max_limb_stretch: 1.25,
            drift_correction: true,
            max_drift_correction: 2.0,
            min_key_support: 0.5,
            min_tracked_fraction: None,
            resume_from: None,
        }
    }
}

impl TrackParams {
    /// The settings that decide where the tracker puts a joint (not the
    /// corrections, occlusion marks, frame range or pass threshold). A result
    /// records them (`settings` of its document) so that [`resume()`] can
    /// refuse to continue it with other settings.
    pub fn tracker_settings(&self) -> TrackerSettings {
        TrackerSettings {
            lk: self.lk.clone(),
            predict_velocity: self.predict_velocity,
            max_limb_stretch: self.max_limb_stretch,
            drift_correction: self.drift_correction,
            max_drift_correction: self.max_drift_correction,
            min_key_support: self.min_key_support,
        }
    }

    /// Check the ranges of every field (the tracker does this first; job
    /// adapters call it at submission so a bad request is refused up front).
    pub fn validate(&self) -> Result<(), SpritesError> {
        self.lk.validate().map_err(|e| match e {
            vsynth_core::CoreError::InvalidInput {
                field,
                expected,
                got,
            } => SpritesError::InvalidInput {
                field: format!("lk.{field}"),
                expected,
                got,
            },
            other => other.into(),
        })?;
        for (name, v, lo) in [
            ("max_limb_stretch", self.max_limb_stretch, 1.0),
            ("max_drift_correction", self.max_drift_correction, 0.0),
        ] {
            if !(v.is_finite() && v >= lo) {
                return Err(SpritesError::invalid(
                    name,
                    format!("a finite number >= {lo}"),
                    v,
                ));
            }
        }
        if let Some(m) = self
            .min_tracked_fraction
            .filter(|m| !(0.0..=1.0).contains(m))
        {
            return Err(SpritesError::invalid(
                "min_tracked_fraction",
                "a fraction in 0..=1",
                m,
            ));
        }
        if !(0.0..=1.0).contains(&self.min_key_support) {
            return Err(SpritesError::invalid(
                "min_key_support",
                "a fraction in 0..=1",
                self.min_key_support,
            ));
        }
        for (i, c) in self.corrections.iter().enumerate() {
            if !crate::skeleton::coordinate_ok(c.position) {
                return Err(SpritesError::invalid(
                    format!("corrections[{i}].position"),
                    format!(
                        "finite coordinates within ±{}",
                        crate::skeleton::MAX_COORDINATE
                    ),
                    format!("{:?}", c.position),
                ));
            }
        }
        for (i, o) in self.occlusions.iter().enumerate() {
            if o.start > o.end {
                return Err(SpritesError::invalid(
                    format!("occlusions[{i}]"),
                    "start <= end",
                    format!("{}..={}", o.start, o.end),
                ));
            }
        }
        if let Some(k) = self.resume_from {
            if !self.corrections.iter().any(|c| c.frame == k) {
                return Err(SpritesError::invalid(
                    "resume_from",
                    "a frame with a correction in `corrections` (tracking restarts from it)",
                    format!("frame {k}, which has none"),
                ));
            }
        }
        Ok(())
    }
}

/// How a joint position of one frame was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointSource {
    Initial,
    Tracked,
    Corrected,
    Interpolated,
    Held,
}

/// Output of [`track`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TrackResult {
    /// One skeleton per frame with per-joint confidence.
    pub sequence: SkeletonSequence,
    /// `sources[frame][joint]`.
    pub sources: Vec<Vec<JointSource>>,
    /// Number of joint-frames where tracking failed.
    pub failures: usize,
    /// Fraction of the joint-frames tracked after the first frame (neither failed nor
    /// marked occluded count as examined; 1 when none was).
    pub tracked_fraction: f64,
    /// Per joint, the first frame where its tracking failed (None = never).
    pub first_failure: Vec<Option<usize>>,
    /// The frame a [`resume()`] started from (None for a full [`track`]).
    pub resumed_from: Option<usize>,
    /// Frames this run computed: all of them for a full track, the frames
    /// from `resumed_from` on for a resume (the others were copied).
    pub tracked_frames: usize,
    /// Frames read from the video.
    pub decoded_frames: usize,
    /// Of those, the frames before `resumed_from` (the anchors and key
    /// templates of the tracker's state: typically frame 0 and the frame
    /// before the resume); empty for a full track.
    pub decoded_before_resume: Vec<usize>,
    /// The tracker settings of this run ([`TrackParams::tracker_settings`]).
    pub settings: TrackerSettings,
}

impl TrackResult {
    /// The `skeletons` document of a `sprites.track` job: the skeleton
    /// sequence (with per-joint confidence), `sources[frame][joint]`, and
    /// `settings` (the tracker settings of the run), and `tracking` (tracked
    /// and lost fractions, failures, each joint's first failure by name, and
    /// which frames this run tracked and read).
    /// [`PreviousTrack::from_json`] reads it back.
    pub fn to_document(&self) -> Result<serde_json::Value, SpritesError> {
        let mut doc: serde_json::Value = serde_json::from_str(&self.sequence.to_json()?)?;
        doc["sources"] = serde_json::to_value(&self.sources)?;
        doc["settings"] = serde_json::to_value(&self.settings)?;
        let first: serde_json::Map<String, serde_json::Value> = self
            .sequence
            .topology
            .joints
            .iter()
            .zip(&self.first_failure)
            .map(|(j, f)| (j.name.clone(), serde_json::json!(f)))
            .collect();
        doc["tracking"] = serde_json::json!({
            "tracked_fraction": self.tracked_fraction,
            "lost_fraction": 1.0 - self.tracked_fraction,
            "failures": self.failures,
            "first_failure": first,
            "resumed_from": self.resumed_from,
            "tracked_frames": self.tracked_frames,
            "copied_frames": self.sequence.len() - self.tracked_frames,
            "decoded_frames": self.decoded_frames,
            "decoded_before_resume": self.decoded_before_resume,
        });
        Ok(doc)
    }
}

const CONF_INTERPOLATED: f32 = 0.3;

/// Track the joints of `initial` (frame 0) through `source`.
pub fn track(
    source: &mut dyn FrameSource,
    topology: &Topology,
    initial: &SkeletonFrame,
    params: &TrackParams,
    progress: &dyn Progress,
) -> Result<TrackResult, SpritesError> {
    if let Some(k) = params.resume_from {
        return Err(SpritesError::invalid(
            "resume_from",
            "no frame without the previous result to resume (see `resume`)",
            k,
        ));
    }
    run(source, topology, initial, params, None, progress)
}

/// Re-track from frame `params.resume_from` (`k`, which has a correction)
/// on, continuing `previous`, the result of an earlier run on the same video
/// with the same settings and the same edits before `k`.
///
/// Frames `< k` are `previous`'s, verbatim (positions, confidences,
/// sources). The tracker's state at `k` (each joint's last good frame and
/// position, velocity and key template) is rebuilt from `previous`, so the
/// frames `>= k` equal those of a full [`track`] with `params` (see the
/// [`previous`] module for the exact conditions). The video is
/// read from `k` on, plus the few earlier frames that state points to (each
/// joint's last good frame and key template: typically `k - 1` and 0).
/// `failures` and `tracked_fraction` count the frames `>= k` only.
pub fn resume(
    source: &mut dyn FrameSource,
    topology: &Topology,
    initial: &SkeletonFrame,
    params: &TrackParams,
    previous: &PreviousTrack,
    progress: &dyn Progress,
) -> Result<TrackResult, SpritesError> {
    if params.resume_from.is_none() {
        return Err(SpritesError::invalid(
            "resume_from",
            "the frame to resume from (it needs a correction)",
            "none",
        ));
    }
    run(source, topology, initial, params, Some(previous), progress)
}

/// Frame 0's joints: `initial` with the frame-0 corrections applied.
pub(crate) fn first_frame(
    initial: &SkeletonFrame,
    params: &TrackParams,
    nj: usize,
) -> Vec<Option<[f32; 2]>> {
    let mut first: Vec<Option<[f32; 2]>> = initial.joints.clone();
    for c in params.corrections.iter().filter(|c| c.frame == 0) {
        if c.joint < nj && c.joint < first.len() {
            first[c.joint] = Some(c.position);
        }
    }
    first
}

/// The number of frames a run tracks: the video's, capped by `max_frames`.
pub fn frames_to_track(params: &TrackParams, video_frames: u64) -> usize {
    params
        .max_frames
        .map_or(video_frames as usize, |m| m.min(video_frames as usize))
}

fn pyramid(
    source: &mut dyn FrameSource,
    f: usize,
    levels: usize,
    decoded: &mut usize,
) -> Result<Arc<LkPyramid>, SpritesError> {
    *decoded += 1;
    Ok(Arc::new(LkPyramid::from_frame(
        &source.frame(f as u64)?,
        levels,
    )))
}

fn run(
    source: &mut dyn FrameSource,
    topology: &Topology,
    initial: &SkeletonFrame,
    params: &TrackParams,
    previous: Option<&PreviousTrack>,
    progress: &dyn Progress,
) -> Result<TrackResult, SpritesError> {
    topology.validate()?;
    params.validate()?;
    let info = source.info().clone();
    let n_frames = frames_to_track(params, info.frame_count);
    if n_frames == 0 {
        return Err(SpritesError::Core(vsynth_core::CoreError::NoFrames));
    }
    let nj = topology.len();
    if initial.joints.len() != nj {
        return Err(SkeletonError::JointCount {
            frame: 0,
            expected: nj,
            got: initial.joints.len(),
        }
        .into());
    }
    let first = first_frame(initial, params, nj);
    let missing: Vec<String> = (0..nj)
        .filter(|&j| first[j].is_none())
        .map(|j| topology.name(j).to_string())
        .collect();
    if !missing.is_empty() {
        return Err(SpritesError::MissingFirstFrameJoints { joints: missing });
    }
    let check_in = |frame: usize, joint: usize, p: [f32; 2]| -> Result<(), SpritesError> {
        let ok = p[0].is_finite()
            && p[1].is_finite()
            && p[0] >= 0.0
            && p[1] >= 0.0
            && p[0] <= info.width as f32
            && p[1] <= info.height as f32;
        if ok {
            Ok(())
        } else {
            Err(SkeletonError::BadJoint {
                frame,
                joint,
                name: topology.name(joint).to_string(),
                expected: format!("a point inside the {}x{} frame", info.width, info.height),
                got: format!("[{}, {}]", p[0], p[1]),
            }
            .into())
        }
    };
    for (j, p) in first.iter().enumerate() {
        check_in(0, j, p.unwrap_or([f32::NAN, f32::NAN]))?;
    }
    let mut corrections: Vec<Vec<(usize, [f32; 2])>> = vec![Vec::new(); n_frames];
    for c in &params.corrections {
        if c.joint >= nj {
            return Err(SpritesError::invalid(
                "corrections[].joint",
                format!("< {nj}"),
                c.joint,
            ));
        }
        if c.frame < n_frames {
            check_in(c.frame, c.joint, c.position)?;
            corrections[c.frame].push((c.joint, c.position));
        }
    }
    let mut occluded = vec![vec![false; nj]; n_frames];
    for o in &params.occlusions {
        if o.start > o.end {
            return Err(SpritesError::invalid(
                "occlusions[]",
                "start <= end",
                format!("{}..={}", o.start, o.end),
            ));
        }
        if let Some(&j) = o.joints.iter().find(|&&j| j >= nj) {
            return Err(SpritesError::invalid(
                "occlusions[].joints",
                format!("< {nj}"),
                j,
            ));
        }
        for row in occluded
            .iter_mut()
            .take(o.end.min(n_frames.saturating_sub(1)) + 1)
            .skip(o.start)
        {
            if o.joints.is_empty() {
                row.iter_mut().for_each(|v| *v = true);
            } else {
                for &j in &o.joints {
                    row[j] = true;
                }
            }
        }
    }
    let resume_at = match previous {
        Some(prev) => {
            prev.validate(params, topology, initial, n_frames)?;
            params.resume_from.filter(|&k| k > 0)
        }
        None => None,
    };

    let levels = params.lk.levels;
    let mut decoded = 0usize;
    let mut decoded_before_resume = Vec::new();
    let mut pos: Vec<Vec<Option<[f32; 2]>>> = vec![vec![None; nj]; n_frames];
    let mut conf = vec![vec![0.0f32; nj]; n_frames];
    let mut src = vec![vec![JointSource::Held; nj]; n_frames];
    let mut velocity = vec![[0.0f32; 2]; nj];
    let mut first_failure: Vec<Option<usize>> = vec![None; nj];
    // Per joint: anchor (pyramid, frame, position) of the last good
    // observation, and the key template (pyramid of the frame where the user
    // placed it, and where) that every frame-to-frame result is re-aligned
    // to, so the template drift of chained tracking does not accumulate.
    let mut anchor: Vec<(Arc<LkPyramid>, usize, [f32; 2])>;
    let mut key: Vec<(Arc<LkPyramid>, [f32; 2])>;
    let start = match (resume_at, previous) {
        (Some(k), Some(prev)) => {
            let state = previous::restore(prev, k, &first, &corrections);
            // The frames the state points to, each read once.
            let mut wanted: Vec<usize> = state
                .anchor
                .iter()
                .map(|a| a.0)
                .chain(state.key.iter().map(|a| a.0))
                .collect();
            wanted.sort_unstable();
            wanted.dedup();
            let mut pyramids = BTreeMap::new();
            for f in wanted {
                crate::checkpoint(progress)?;
                pyramids.insert(f, pyramid(source, f, levels, &mut decoded)?);
                decoded_before_resume.push(f);
            }
            let get = |f: usize| {
                pyramids
                    .get(&f)
                    .cloned()
                    .ok_or_else(|| SpritesError::invalid("resume_from", "a frame read", f))
            };
            anchor = state
                .anchor
                .iter()
                .map(|&(f, p)| Ok((get(f)?, f, p)))
                .collect::<Result<_, SpritesError>>()?;
            key = state
                .key
                .iter()
                .map(|&(f, p)| Ok((get(f)?, p)))
                .collect::<Result<_, SpritesError>>()?;
            velocity = state.velocity;
            for (f, row) in state.pos.into_iter().enumerate() {
                pos[f] = row;
            }
            for (j, f) in prev.first_failure.iter().enumerate().take(nj) {
                first_failure[j] = f.filter(|&f| f < k);
            }
            k
        }
        _ => {
            let pyr0 = pyramid(source, 0, levels, &mut decoded)?;
            for j in 0..nj {
                pos[0][j] = first[j];
                conf[0][j] = 1.0;
                src[0][j] = if params
                    .corrections
                    .iter()
                    .any(|c| c.frame == 0 && c.joint == j)
                {
                    JointSource::Corrected
                } else {
                    JointSource::Initial
                };
            }
            anchor = (0..nj)
                .map(|j| (pyr0.clone(), 0, first[j].unwrap_or([0.0, 0.0])))
                .collect();
            key = (0..nj)
                .map(|j| (pyr0.clone(), first[j].unwrap_or([0.0, 0.0])))
                .collect();
            1
        }
    };
    let order = parent_first_order(topology);
    let lk_wide = LkParams {
        search_radius: params.lk.search_radius.saturating_mul(2).min(64),
        ..params.lk.clone()
    };
    let rest_len: Vec<f32> = (0..nj)
        .map(
            |j| match (first[j], topology.parent(j).and_then(|p| first[p])) {
                (Some(a), Some(b)) => ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt(),
                _ => f32::INFINITY,
            },
        )
        .collect();
    let mut failures = 0;
    let mut examined = 0usize;
    for f in start..n_frames {
        crate::checkpoint(progress)?;
        if f % 8 == 0 {
            progress.report(
                "tracking",
                (f - start) as f64 / (n_frames - start) as f64,
                &format!("frame {f} of {n_frames}"),
            );
        }
        let pyr = pyramid(source, f, levels, &mut decoded)?;
        // Joints in parent-first order so a child can use its parent's new position.
        for &j in &order {
            if occluded[f][j] {
                continue;
            }
            examined += 1;
            let (a, af, ap) = (anchor[j].0.clone(), anchor[j].1, anchor[j].2);
            let gap = (f - af) as f32;
            let mut guesses = vec![ap];
            if params.predict_velocity {
                let v = velocity[j];
                guesses.push([ap[0] + v[0] * gap, ap[1] + v[1] * gap]);
            }
            // Rigid limb: the parent's displacement since the anchor frame.
            if let Some(par) = topology.parent(j) {
                if let (Some(pn), Some(pa)) = (pos[f][par], pos[af][par]) {
                    guesses.push([ap[0] + pn[0] - pa[0], ap[1] + pn[1] - pa[1]]);
                }
            }
            // Guesses closer than 2 px to an earlier one add nothing.
            let mut distinct: Vec<[f32; 2]> = Vec::new();
            for g in guesses {
                if distinct
                    .iter()
                    .all(|d| (d[0] - g[0]).abs() + (d[1] - g[1]).abs() > 2.0)
                {
                    distinct.push(g);
                }
            }
            // A joint lost for a while is searched in a wider area.
            let lk = if gap > 1.0 && params.lk.search_radius > 0 {
                &lk_wide
            } else {
                &params.lk
            };
            let mut best: Option<vsynth_core::track::TrackedPoint> = None;
            for g in &distinct {
                let r = track_points(&a, &pyr, &[ap], Some(&[*g]), lk)?[0];
                if r.is_ok()
                    && best.is_none_or(|b| {
                        r.residual + 0.02 * r.fb_error < b.residual + 0.02 * b.fb_error
                    })
                {
                    best = Some(r);
                }
            }
            // Kinematic sanity: a 2D limb may shorten (foreshortening) but not grow
            // much beyond its first-frame length; a jump that does is a false match.
            let best = best.filter(|r| {
                let Some(par) = topology.parent(j) else {
                    return true;
                };
                let Some(pp) = pos[f][par] else { return true };
                let l = ((r.position[0] - pp[0]).powi(2) + (r.position[1] - pp[1]).powi(2)).sqrt();
                l <= rest_len[j] * params.max_limb_stretch + 2.0
            });
            match best {
                Some(r) => {
                    // Drift correction: re-align to the key template; trusted only
                    // when most of the window still matches it and the shift is small.
                    let corrected = if params.drift_correction {
                        let (kpyr, kp) = (&key[j].0, key[j].1);
                        let radius = params.lk.window_radius as isize;
                        align_to_key(kpyr, kp, &pyr, r.position, radius).filter(|(q, support)| {
                            *support >= params.min_key_support
                                && (q[0] - r.position[0]).powi(2) + (q[1] - r.position[1]).powi(2)
                                    <= params.max_drift_correction.powi(2)
                        })
                    } else {
                        None
                    };
                    pos[f][j] = Some(corrected.map_or(r.position, |(q, _)| q));
                    conf[f][j] =
                        (1.0 - r.fb_error / params.lk.max_fb_error.max(1e-6) * 0.5).clamp(0.5, 1.0);
                    src[f][j] = JointSource::Tracked;
                }
                None => {
                    failures += 1;
                    first_failure[j].get_or_insert(f);
                }
            }
        }
        for &(j, p) in &corrections[f] {
            key[j] = (pyr.clone(), p);
            pos[f][j] = Some(p);
            conf[f][j] = 1.0;
            src[f][j] = JointSource::Corrected;
        }
        for j in 0..nj {
            if let Some(p) = pos[f][j] {
                let (_, af, ap) = &anchor[j];
                let gap = (f - af) as f32;
                velocity[j] = [(p[0] - ap[0]) / gap, (p[1] - ap[1]) / gap];
                anchor[j] = (pyr.clone(), f, p);
            }
        }
    }
    // Fill gaps by interpolation between good frames (parents first, so a
    // joint lost for good can follow its parent rigidly).
    for &j in &order {
        let good: Vec<usize> = (0..n_frames).filter(|&f| pos[f][j].is_some()).collect();
        for f in 0..n_frames {
            if pos[f][j].is_some() {
                continue;
            }
            let k = good.partition_point(|&g| g < f);
            let before = k.checked_sub(1).map(|i| good[i]);
            let after = good.get(k).copied();
            match (before, after) {
                (Some(a), Some(b)) => {
                    let (pa, pb) = (pos[a][j].unwrap_or_default(), pos[b][j].unwrap_or_default());
                    let t = (f - a) as f32 / (b - a) as f32;
                    pos[f][j] = Some([pa[0] + t * (pb[0] - pa[0]), pa[1] + t * (pb[1] - pa[1])]);
                    conf[f][j] = CONF_INTERPOLATED;
                    src[f][j] = JointSource::Interpolated;
                }
                (Some(a), None) => {
                    let last = pos[a][j].unwrap_or_default();
                    let follow = topology
                        .parent(j)
                        .and_then(|par| Some((pos[f][par]?, pos[a][par]?)));
                    pos[f][j] = Some(match follow {
                        Some((pn, pa)) => [last[0] + pn[0] - pa[0], last[1] + pn[1] - pa[1]],
                        None => last,
                    });
                    conf[f][j] = 0.0;
                    src[f][j] = JointSource::Held;
                }
                _ => {}
            }
        }
    }
    progress.report("tracking", 1.0, "done");
    let mut frames: Vec<SkeletonFrame> = pos
        .into_iter()
        .zip(conf)
        .map(|(joints, c)| SkeletonFrame {
            joints,
            confidence: Some(c),
        })
        .collect();
    // A resume keeps the frames before `k` exactly as they were (the fill
    // above also ran over them, as a full track's does, so that the frames
    // from `k` on that follow a parent filled there are a full track's).
    if let (Some(k), Some(prev)) = (resume_at, previous) {
        frames[..k].clone_from_slice(&prev.sequence.frames[..k]);
        src[..k].clone_from_slice(&prev.sources[..k]);
    }
    let tracked_fraction = if examined == 0 {
        1.0
    } else {
        1.0 - failures as f64 / examined as f64
    };
    if let Some(min) = params
        .min_tracked_fraction
        .filter(|m| tracked_fraction < *m)
    {
        let first: Vec<String> = (0..nj)
            .filter_map(|j| first_failure[j].map(|f| (f, j)))
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .take(5)
            .map(|(f, j)| format!("`{}` at frame {f}", topology.joints[j].name))
            .collect();
        return Err(SpritesError::TrackingLost {
            tracked: 100.0 * tracked_fraction,
            required: 100.0 * min,
            first: first.join(", "),
        });
    }
    let k = resume_at.unwrap_or(0);
    Ok(TrackResult {
        sequence: SkeletonSequence::new(topology.clone(), info.fps, frames),
        sources: src,
        failures,
        tracked_fraction,
        first_failure,
        resumed_from: previous.and(params.resume_from),
        tracked_frames: n_frames - k,
        decoded_frames: decoded,
        decoded_before_resume,
        settings: params.tracker_settings(),
    })
}

/// Robust Lucas–Kanade alignment at full resolution of the `(2r+1)²` window
/// around `kp` in `key` to `img`, starting at `start` (inverse compositional,
/// Tukey weights on the intensity residual with a MAD scale, so pixels of
/// another part that moved differently over the window, e.g. an overlapping
/// child marker, stop pulling the point). Returns the aligned position and
/// the fraction of window pixels that match the template there (residual
/// below [`KEY_MATCH_RESIDUAL`]); None when the system is singular or the
/// point leaves the image.
fn align_to_key(
    key: &LkPyramid,
    kp: [f32; 2],
    img: &LkPyramid,
    start: [f32; 2],
    r: isize,
) -> Option<([f32; 2], f32)> {
    let (kimg, kgx, kgy) = (&key.images[0], key.grad_x(0), key.grad_y(0));
    let iimg = &img.images[0];
    let (w, h) = (iimg.width as f32, iimg.height as f32);
    let n = ((2 * r + 1) * (2 * r + 1)) as usize;
    let mut offs = Vec::with_capacity(n);
    let mut tmpl = Vec::with_capacity(n);
    let mut grad = Vec::with_capacity(n);
    for dy in -r..=r {
        for dx in -r..=r {
            let (x, y) = (kp[0] + dx as f32, kp[1] + dy as f32);
            offs.push([dx as f32, dy as f32]);
            tmpl.push(kimg.sample(x, y));
            grad.push([kgx.sample(x, y), kgy.sample(x, y)]);
        }
    }
    let mut q = start;
    let mut err = vec![0.0f32; n];
    let mut mag = vec![0.0f32; n];
    let inside = |q: [f32; 2]| q[0] >= 0.0 && q[1] >= 0.0 && q[0] <= w - 1.0 && q[1] <= h - 1.0;
    let residuals = |q: [f32; 2], err: &mut [f32], mag: &mut [f32]| {
        for i in 0..n {
            err[i] = iimg.sample(q[0] + offs[i][0], q[1] + offs[i][1]) - tmpl[i];
            mag[i] = err[i].abs();
        }
    };
    for _ in 0..20 {
        if !inside(q) {
            return None;
        }
        residuals(q, &mut err, &mut mag);
        let mid = n / 2;
        mag.select_nth_unstable_by(mid, f32::total_cmp);
        // Tukey's biweight with c = 4.685 σ, σ from the median absolute residual.
        let c = 4.685 * (1.4826 * mag[mid]).max(0.01);
        let (mut hxx, mut hxy, mut hyy, mut bx, mut by) = (0.0f32, 0.0, 0.0, 0.0, 0.0);
        for i in 0..n {
            let u = err[i] / c;
            if u.abs() >= 1.0 {
                continue;
            }
            let wt = (1.0 - u * u).powi(2);
            let [gx, gy] = grad[i];
            hxx += wt * gx * gx;
            hxy += wt * gx * gy;
            hyy += wt * gy * gy;
            bx += wt * gx * err[i];
            by += wt * gy * err[i];
        }
        let det = hxx * hyy - hxy * hxy;
        if !(det.is_finite() && det > 1e-9) {
            return None;
        }
        let ex = (hyy * bx - hxy * by) / det;
        let ey = (hxx * by - hxy * bx) / det;
        if !(ex.is_finite() && ey.is_finite()) {
            return None;
        }
        q = [q[0] - ex, q[1] - ey];
        if ex * ex + ey * ey < 1e-4 {
            break;
        }
    }
    if !inside(q) {
        return None;
    }
    residuals(q, &mut err, &mut mag);
    let support = mag.iter().filter(|&&e| e < KEY_MATCH_RESIDUAL).count();
    Some((q, support as f32 / n as f32))
}

/// Intensity residual (0..1) under which a key-template pixel matches.
const KEY_MATCH_RESIDUAL: f32 = 0.03;

/// Joint indices with every parent before its children (iterative).
fn parent_first_order(topology: &Topology) -> Vec<usize> {
    let children = topology.children();
    let mut order: Vec<usize> = (0..topology.len())
        .filter(|&j| topology.parent(j).is_none())
        .collect();
    let mut k = 0;
    while k < order.len() {
        order.extend(children[order[k]].iter().copied());
        k += 1;
    }
    order
}

/// Draw a skeleton over a frame: limbs as lines, joints as dots coloured by
/// confidence (green = 1 … red = 0; yellow when no confidence is known).
pub fn draw_skeleton(frame: &mut Frame, topology: &Topology, skeleton: &SkeletonFrame) {
    let (w, h) = (frame.width() as i64, frame.height() as i64);
    let put = |img: &mut Frame, x: i64, y: i64, c: Rgb<u8>| {
        if x >= 0 && y >= 0 && x < w && y < h {
            img.put_pixel(x as u32, y as u32, c);
        }
    };
    for (j, jd) in topology.joints.iter().enumerate() {
        let (Some(p), Some(par)) = (skeleton.joints.get(j).copied().flatten(), jd.parent) else {
            continue;
        };
        let Some(q) = skeleton.joints.get(par).copied().flatten() else {
            continue;
        };
        let n = ((p[0] - q[0]).abs().max((p[1] - q[1]).abs()).ceil() as i64).clamp(1, 10_000);
        for s in 0..=n {
            let t = s as f32 / n as f32;
            let (x, y) = (q[0] + t * (p[0] - q[0]), q[1] + t * (p[1] - q[1]));
            put(
                frame,
                x.round() as i64,
                y.round() as i64,
                Rgb([255, 255, 255]),
            );
            put(
                frame,
                x.round() as i64 + 1,
                y.round() as i64,
                Rgb([40, 40, 40]),
            );
        }
    }
    for (j, p) in skeleton.joints.iter().enumerate() {
        let Some(p) = p else { continue };
        let c = match skeleton.confidence.as_ref().and_then(|c| c.get(j)) {
            Some(&c) => {
                let c = c.clamp(0.0, 1.0);
                Rgb([(255.0 * (1.0 - c)) as u8, (255.0 * c) as u8, 0])
            }
            None => Rgb([255, 220, 0]),
        };
        let (cx, cy) = (p[0].round() as i64, p[1].round() as i64);
        for dy in -2..=2i64 {
            for dx in -2..=2i64 {
                if dx * dx + dy * dy <= 5 {
                    put(frame, cx + dx, cy + dy, c);
                }
            }
        }
    }
}

/// Render the tracking preview: the frames of `source` from `from` on (0 for
/// all; a resume's first frame for the frames it tracked) with their
/// skeletons drawn, sent to `sink`.
pub fn render_preview(
    source: &mut dyn FrameSource,
    skeletons: &SkeletonSequence,
    from: usize,
    sink: &mut dyn FnMut(&Frame) -> Result<(), SpritesError>,
    progress: &dyn Progress,
) -> Result<(), SpritesError> {
    let n = skeletons.len().min(source.info().frame_count as usize);
    for f in from..n {
        crate::checkpoint(progress)?;
        let mut img = source.frame(f as u64)?;
        draw_skeleton(&mut img, &skeletons.topology, &skeletons.frames[f]);
        sink(&img)?;
        if f % 16 == 0 {
            progress.report("preview", (f - from) as f64 / (n - from) as f64, "");
        }
    }
    Ok(())
}

/// Mean end-point error (pixels) of tracked joints against ground truth.
pub fn mean_end_point_error(tracked: &SkeletonSequence, truth: &[Vec<[f32; 2]>]) -> f32 {
    let mut s = 0.0f64;
    let mut n = 0usize;
    for (f, t) in tracked.frames.iter().zip(truth) {
        for (p, q) in f.joints.iter().zip(t) {
            if let Some(p) = p {
                s += (((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)) as f64).sqrt();
                n += 1;
            }
        }
    }
    if n == 0 {
        f32::INFINITY
    } else {
        (s / n as f64) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::human21;
    use vsynth_core::video::MemorySource;
    use vsynth_core::NoProgress;
    use vsynth_scenes::puppet;

    fn puppet_source(motion: puppet::Motion, n: usize) -> (MemorySource, Vec<Vec<[f32; 2]>>) {
        let (frames, poses) = puppet::clip(motion, n, 192, 160, 25.0);
        (
            MemorySource::new(frames, 25.0).unwrap(),
            poses.iter().map(|p| p.to_vec()).collect(),
        )
    }

    #[test]
    fn lost_joint_frames_are_counted_with_each_joints_first_failure_and_can_fail_the_track() {
        let (frames, poses) = puppet::clip(puppet::Motion::Wave, 24, 192, 160, 25.0);
        let init = SkeletonFrame::from_points(&poses[0]);
        // A clean clip tracks (nearly) everything and passes a high bar.
        let strict = TrackParams {
            min_tracked_fraction: Some(0.9),
            ..TrackParams::default()
        };
        let mut src = MemorySource::new(frames.clone(), 25.0).unwrap();
        let r = track(&mut src, &human21(), &init, &strict, &NoProgress).unwrap();
        assert!(r.tracked_fraction >= 0.9, "{}", r.tracked_fraction);
        assert_eq!(r.first_failure.len(), 21);
        // The puppet vanishes (a flat frame) from frame 12 on: every joint fails there.
        let mut gone = frames;
        for f in gone.iter_mut().skip(12) {
            *f = image::RgbImage::from_pixel(192, 160, image::Rgb([128, 128, 128]));
        }
        let mut src = MemorySource::new(gone.clone(), 25.0).unwrap();
        let r = track(
            &mut src,
            &human21(),
            &init,
            &TrackParams::default(),
            &NoProgress,
        )
        .unwrap();
        assert!(r.tracked_fraction < 0.7, "{}", r.tracked_fraction);
        assert!(
            r.first_failure.iter().all(|f| f.is_some_and(|f| f <= 12)),
            "{:?}",
            r.first_failure
        );
        assert!((r.failures as f64 / (23.0 * 21.0) - (1.0 - r.tracked_fraction)).abs() < 1e-9);
        let mut src = MemorySource::new(gone, 25.0).unwrap();
        match track(&mut src, &human21(), &init, &strict, &NoProgress) {
            Err(e @ SpritesError::TrackingLost { .. }) => {
                let msg = e.to_string();
                assert!(
                    msg.contains("below the required 90.0 %") && msg.contains("at frame"),
                    "{msg}"
                );
            }
            other => panic!("unexpected {:?}", other.map(|r| r.tracked_fraction)),
        }
    }

    #[test]
    fn puppet_joints_are_tracked_with_small_end_point_error() {
        let (mut src, truth) = puppet_source(puppet::Motion::Wave, 40);
        let init = SkeletonFrame::from_points(&truth[0]);
        let r = track(
            &mut src,
            &human21(),
            &init,
            &TrackParams::default(),
            &NoProgress,
        )
        .unwrap();
        assert_eq!(r.sequence.len(), 40);
        let epe = mean_end_point_error(&r.sequence, &truth);
        println!(
            "puppet wave EPE over 40 frames: {epe:.3} px, failures {}",
            r.failures
        );
        assert!(epe < 2.0, "EPE {epe}");
        assert!(r
            .sequence
            .frames
            .iter()
            .all(|f| f.confidence.as_ref().is_some_and(|c| c.len() == 21)));
    }

    #[test]
    fn key_template_drift_correction_keeps_overlapped_wrists_on_track() {
        // YMCA rotates the forearms fast; each wrist marker is half covered by
        // its hand's marker, so chained frame-to-frame tracking drifts and loses it.
        let (frames, poses) = puppet::clip(puppet::Motion::Ymca, 60, 320, 240, 25.0);
        let truth: Vec<Vec<[f32; 2]>> = poses.iter().map(|p| p.to_vec()).collect();
        let mut src = MemorySource::new(frames, 25.0).unwrap();
        let init = SkeletonFrame::from_points(&truth[0]);
        let mut run = |drift_correction: bool| {
            let params = TrackParams {
                drift_correction,
                ..TrackParams::default()
            };
            let r = track(&mut src, &human21(), &init, &params, &NoProgress).unwrap();
            (mean_end_point_error(&r.sequence, &truth), r.failures)
        };
        let (off, fail_off) = run(false);
        let (on, fail_on) = run(true);
        println!("YMCA 60 frames EPE {off:.3} px ({fail_off} failures) -> {on:.3} px ({fail_on})");
        assert!(on < 0.75 * off && on < 0.7, "EPE {off} -> {on}");
        assert!(fail_on < fail_off);
    }

    #[test]
    fn occluded_frames_are_interpolated_and_corrections_restart_tracks() {
        let (mut src, truth) = puppet_source(puppet::Motion::Wave, 20);
        let init = SkeletonFrame::from_points(&truth[0]);
        let params = TrackParams {
            occlusions: vec![OcclusionMark {
                start: 5,
                end: 8,
                joints: vec![11],
            }],
            corrections: vec![
                JointCorrection {
                    frame: 12,
                    joint: 3,
                    position: truth[12][3],
                },
                // The user re-marks the wrist once it is visible again.
                JointCorrection {
                    frame: 9,
                    joint: 11,
                    position: truth[9][11],
                },
            ],
            ..TrackParams::default()
        };
        let r = track(&mut src, &human21(), &init, &params, &NoProgress).unwrap();
        for (f, t) in truth.iter().enumerate().take(9).skip(5) {
            assert_eq!(r.sources[f][11], JointSource::Interpolated, "frame {f}");
            let p = r.sequence.frames[f].joints[11].unwrap();
            assert!((p[0] - t[11][0]).abs() < 6.0 && (p[1] - t[11][1]).abs() < 6.0);
        }
        assert_eq!(r.sources[12][3], JointSource::Corrected);
        assert_eq!(r.sources[9][11], JointSource::Corrected);
        assert_eq!(r.sources[9][11], JointSource::Corrected);
        assert_eq!(r.sources[10][11], JointSource::Tracked);
        assert_eq!(r.sequence.frames[12].joints[3], Some(truth[12][3]));
    }

    #[test]
    fn missing_or_outside_first_frame_joints_are_rejected_by_name() {
        let (mut src, truth) = puppet_source(puppet::Motion::Wave, 2);
        let mut init = SkeletonFrame::from_points(&truth[0]);
        init.joints[4] = None;
        match track(
            &mut src,
            &human21(),
            &init,
            &TrackParams::default(),
            &NoProgress,
        )
        .unwrap_err()
        {
            SpritesError::MissingFirstFrameJoints { joints } => {
                assert_eq!(joints, vec!["head_top"])
            }
            e => panic!("{e}"),
        }
        init.joints[4] = Some([500.0, 3.0]);
        let e = track(
            &mut src,
            &human21(),
            &init,
            &TrackParams::default(),
            &NoProgress,
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                SpritesError::Skeleton(SkeletonError::BadJoint {
                    frame: 0,
                    joint: 4,
                    ..
                })
            ),
            "{e}"
        );
    }

    #[test]
    fn drawing_a_skeleton_marks_its_joints() {
        let mut f = Frame::new(50, 50);
        let mut s = SkeletonFrame::from_points(&[[10.0, 10.0]; 21]);
        s.joints[0] = Some([30.0, 30.0]);
        draw_skeleton(&mut f, &human21(), &s);
        assert_eq!(*f.get_pixel(30, 30), Rgb([255, 220, 0]));
        assert_eq!(*f.get_pixel(20, 20), Rgb([255, 255, 255]));
    }
}
