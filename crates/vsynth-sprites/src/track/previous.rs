//! Resuming a track from a corrected frame (thesis §3.3.1: "the user
//! corrects the joint and tracking restarts from there").
//!
//! A correction at frame `k` changes nothing before `k`: the tracker is
//! causal (frame `f` depends on frames `<= f` only), so a re-track needs only
//! the frames from `k` on and the tracker's state when it reaches `k`. That
//! state is in the earlier result ([`PreviousTrack`], the `skeletons`
//! document of a `sprites.track` job): per joint, its last good frame before
//! `k` (a frame whose source is initial, tracked or corrected) and position
//! there (the anchor the next frame is tracked from), the velocity between
//! its last two good frames, and its key template (frame 0, or its latest
//! correction before `k`). Only the images of those few frames are read
//! again.
//!
//! What holds, exactly: when `previous` is the result of a run on the same
//! video with the same settings, initial joints, corrections before `k` and
//! occlusion marks before `k`, the frames `>= k` of [`super::resume()`] are
//! bit-identical to a full [`super::track()`] with the new params. The frames
//! `< k` are `previous`'s verbatim; they can differ from the full track's in
//! one way only: a joint lost (or marked occluded) just before `k` whose next
//! good frame is at or after `k` is filled by interpolation towards that
//! frame, and the new run may have moved it (the full track would re-fill
//! those frames; the resume keeps them as they were). Checked here, with a
//! 422-style error naming the field: the topology, the frame count, frame 0
//! against `initial`, every correction before `k` against the corrected
//! joints of `previous` (both ways), and occlusion marks before `k` against
//! joints `previous` tracked there, and the tracker settings the document
//! records (`settings`: a resume with other settings would not continue the
//! same track).

use serde_json::Value;

use super::{first_frame, JointSource, TrackParams, TrackResult, TrackerSettings};
use crate::skeleton::{SkeletonFrame, SkeletonSequence, Topology};
use crate::SpritesError;

/// An earlier tracking result to resume: its skeletons with the source of
/// each joint position (the tracker's state is rebuilt from the good ones).
#[derive(Debug, Clone, PartialEq)]
pub struct PreviousTrack {
    pub sequence: SkeletonSequence,
    /// `sources[frame][joint]`.
    pub sources: Vec<Vec<JointSource>>,
    /// Per joint, the first frame its tracking failed (kept for frames before the resume).
    pub first_failure: Vec<Option<usize>>,
    /// The tracker settings of the earlier run
    /// ([`TrackParams::tracker_settings`]); None for a document without them
    /// (then they cannot be checked).
    pub settings: Option<TrackerSettings>,
}

/// Whether a position was observed (not filled in): what the tracker keeps as an anchor.
fn good(s: JointSource) -> bool {
    matches!(
        s,
        JointSource::Initial | JointSource::Tracked | JointSource::Corrected
    )
}

impl PreviousTrack {
    /// The result of [`super::track()`] or [`super::resume()`], to resume again.
    pub fn from_result(r: &TrackResult) -> Self {
        Self {
            sequence: r.sequence.clone(),
            sources: r.sources.clone(),
            first_failure: r.first_failure.clone(),
            settings: Some(r.settings.clone()),
        }
    }

    /// Parse a `sprites.track` `skeletons` document: a skeleton sequence with
    /// `sources` (required) and `tracking.first_failure` (by joint name,
    /// optional). Error fields are relative to the document.
    pub fn from_json(text: &str) -> Result<Self, SpritesError> {
        let doc: Value = serde_json::from_str(text)?;
        let sequence: SkeletonSequence = serde_json::from_value(doc.clone())?;
        sequence.validate(None)?;
        let sources: Vec<Vec<JointSource>> = match doc.get("sources") {
            Some(s) => serde_json::from_value(s.clone()).map_err(|e| {
                SpritesError::invalid(
                    "sources",
                    "per frame, per joint one of initial, tracked, corrected, interpolated, held",
                    e,
                )
            })?,
            None => {
                return Err(SpritesError::invalid(
                    "sources",
                    "the `sources` of a sprites.track result",
                    "none",
                ))
            }
        };
        let settings = match doc.get("settings") {
            Some(v) => Some(serde_json::from_value(v.clone()).map_err(|e| {
                SpritesError::invalid(
                    "settings",
                    "the tracker settings of a sprites.track result",
                    e,
                )
            })?),
            None => None,
        };
        let names = doc
            .get("tracking")
            .and_then(|t| t.get("first_failure"))
            .and_then(Value::as_object);
        let first_failure = sequence
            .topology
            .joints
            .iter()
            .map(|j| {
                names
                    .and_then(|m| m.get(&j.name))
                    .and_then(Value::as_u64)
                    .map(|f| f as usize)
            })
            .collect();
        Ok(Self {
            sequence,
            sources,
            first_failure,
            settings,
        })
    }

    /// Check that this result can be resumed with `params` (whose
    /// `resume_from` is `k`) on a run of `frames` frames with `topology` and
    /// `initial`. Fields about this document start with `previous`; the others
    /// are fields of `params`.
    pub fn validate(
        &self,
        params: &TrackParams,
        topology: &Topology,
        initial: &SkeletonFrame,
        frames: usize,
    ) -> Result<(), SpritesError> {
        let Some(k) = params.resume_from else {
            return Err(SpritesError::invalid(
                "resume_from",
                "the frame to resume from",
                "none",
            ));
        };
        if k >= frames {
            return Err(SpritesError::invalid(
                "resume_from",
                format!("a frame before the last of the {frames} tracked"),
                k,
            ));
        }
        if let Some(before) = &self.settings {
            if let Some((name, was, now)) = before.first_difference(&params.tracker_settings()) {
                return Err(SpritesError::invalid(
                    name,
                    format!("{was}, the setting of the track being resumed"),
                    now,
                ));
            }
        }
        crate::skeleton::check_compatible(topology, &self.sequence.topology).map_err(|e| {
            SpritesError::invalid("previous.topology", "the topology of this track", e)
        })?;
        let nj = topology.len();
        if self.sequence.len() != frames {
            return Err(SpritesError::invalid(
                "previous.frames",
                format!("{frames} frames (the frames this job tracks: the video's, capped by max_frames)"),
                self.sequence.len(),
            ));
        }
        if self.sources.len() != frames {
            return Err(SpritesError::invalid(
                "previous.sources",
                format!("{frames} rows"),
                self.sources.len(),
            ));
        }
        for (f, row) in self.sources.iter().enumerate() {
            if row.len() != nj {
                return Err(SpritesError::invalid(
                    format!("previous.sources[{f}]"),
                    format!("{nj} joints"),
                    row.len(),
                ));
            }
            if f < k {
                for (j, &s) in row.iter().enumerate() {
                    if good(s) && self.sequence.frames[f].joints[j].is_none() {
                        return Err(SpritesError::invalid(
                            format!("previous.frames[{f}].joints[{j}]"),
                            format!("a position (its source is {s:?})"),
                            "null",
                        ));
                    }
                }
            }
        }
        let first = first_frame(initial, params, nj);
        if self.sequence.frames[0].joints != first || !self.sources[0].iter().all(|&s| good(s)) {
            return Err(SpritesError::invalid(
                "previous.frames[0]",
                "the joints of `initial` (with the frame-0 corrections): the previous result must start where this track does",
                "other joints",
            ));
        }
        for (i, c) in params.corrections.iter().enumerate() {
            if c.frame == 0 || c.frame >= k {
                continue;
            }
            let had = self.sources[c.frame].get(c.joint) == Some(&JointSource::Corrected)
                && self.sequence.frames[c.frame].joints.get(c.joint) == Some(&Some(c.position));
            if !had {
                return Err(SpritesError::invalid(
                    format!("corrections[{i}]"),
                    format!("a correction the previous result has (it is before resume_from {k}; resume from frame {} instead)", c.frame),
                    format!("joint {} at frame {} → {:?}", c.joint, c.frame, c.position),
                ));
            }
        }
        for (f, row) in self.sources.iter().enumerate().take(k).skip(1) {
            for (j, &s) in row.iter().enumerate() {
                if s == JointSource::Corrected
                    && !params
                        .corrections
                        .iter()
                        .any(|c| c.frame == f && c.joint == j)
                {
                    return Err(SpritesError::invalid(
                        "corrections",
                        format!("the previous result's correction of `{}` at frame {f} (it is before resume_from {k}; resume from frame {f} to drop it)", topology.name(j)),
                        "no such correction",
                    ));
                }
            }
        }
        for (i, o) in params.occlusions.iter().enumerate() {
            for f in o.start..=o.end.min(k.saturating_sub(1)) {
                let joints: Vec<usize> = if o.joints.is_empty() {
                    (0..nj).collect()
                } else {
                    o.joints.clone()
                };
                if let Some(&j) = joints
                    .iter()
                    .find(|&&j| self.sources[f].get(j).is_some_and(|&s| good(s)) && f > 0)
                {
                    return Err(SpritesError::invalid(
                        format!("occlusions[{i}]"),
                        format!("a mark the previous result had (it covers frame {f}, before resume_from {k}, where `{}` was tracked; resume from frame {} instead)", topology.name(j), o.start),
                        format!("{}..={}", o.start, o.end),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The tracker's state at frame `k` of a resume, rebuilt from `previous`.
pub(super) struct Restored {
    /// Positions of frames `< k` as the tracker had them before filling
    /// gaps: the good ones, None elsewhere (`n_frames` rows; later rows empty).
    pub pos: Vec<Vec<Option<[f32; 2]>>>,
    /// Per joint: (last good frame `< k`, position there).
    pub anchor: Vec<(usize, [f32; 2])>,
    /// Per joint: (frame of its key template, position there).
    pub key: Vec<(usize, [f32; 2])>,
    /// Per joint: the velocity between its last two good frames.
    pub velocity: Vec<[f32; 2]>,
}

/// The state at `k` (validated `previous`; `corrections[f]` as the tracker
/// lists them; `first`: frame 0's joints).
pub(super) fn restore(
    previous: &PreviousTrack,
    k: usize,
    first: &[Option<[f32; 2]>],
    corrections: &[Vec<(usize, [f32; 2])>],
) -> Restored {
    let nj = first.len();
    let n = corrections.len();
    let mut pos = vec![vec![None; nj]; n];
    for ((row, sources), frame) in pos
        .iter_mut()
        .zip(&previous.sources)
        .zip(&previous.sequence.frames)
        .take(k)
    {
        for ((p, &s), q) in row.iter_mut().zip(sources).zip(&frame.joints) {
            if good(s) {
                *p = *q;
            }
        }
    }
    pos[0] = first.to_vec();
    let mut anchor = Vec::with_capacity(nj);
    let mut velocity = Vec::with_capacity(nj);
    let mut key = Vec::with_capacity(nj);
    for j in 0..nj {
        let mut goods = (0..k).rev().filter_map(|f| pos[f][j].map(|p| (f, p)));
        let last = goods.next().unwrap_or((0, first[j].unwrap_or_default()));
        // As the tracker updates it: (p - anchor) / gap at the last good frame after 0.
        let v = match goods.next() {
            Some((af, ap)) if last.0 > 0 => {
                let gap = (last.0 - af) as f32;
                [(last.1[0] - ap[0]) / gap, (last.1[1] - ap[1]) / gap]
            }
            _ => [0.0, 0.0],
        };
        anchor.push(last);
        velocity.push(v);
        // The latest correction before k (the last listed of its frame wins).
        let corrected = (1..k.min(n)).rev().find_map(|f| {
            corrections[f]
                .iter()
                .rev()
                .find(|c| c.0 == j)
                .map(|c| (f, c.1))
        });
        key.push(corrected.unwrap_or((0, first[j].unwrap_or_default())));
    }
    Restored {
        pos,
        anchor,
        key,
        velocity,
    }
}

#[cfg(test)]
mod tests {
    use super::super::{resume, track, JointCorrection, OcclusionMark};
    use super::*;
    use crate::skeleton::human21;
    use vsynth_core::video::{FrameSource, MemorySource, VideoInfo};
    use vsynth_core::{Classify, CoreError, ErrorKind, Frame, NoProgress};
    use vsynth_scenes::puppet;

    /// A frame source that records which frames were read.
    struct Counting {
        inner: MemorySource,
        reads: Vec<u64>,
    }

    impl FrameSource for Counting {
        fn info(&self) -> &VideoInfo {
            self.inner.info()
        }
        fn frame(&mut self, index: u64) -> Result<Frame, CoreError> {
            self.reads.push(index);
            self.inner.frame(index)
        }
    }

    fn field(e: SpritesError) -> String {
        match e.kind() {
            ErrorKind::Invalid { field: Some(f) } => f,
            _ => panic!("no field: {e}"),
        }
    }

    /// The YMCA puppet (fast forearms: some joint-frames are lost) with an
    /// occlusion mark and a correction before the resume, so the rebuilt
    /// state has interpolated joints, a corrected key template and velocities.
    fn scene() -> (Vec<Frame>, Vec<[[f32; 2]; 21]>, TrackParams) {
        let (frames, poses) = puppet::clip(puppet::Motion::Ymca, 36, 240, 200, 25.0);
        let params = TrackParams {
            occlusions: vec![OcclusionMark {
                start: 6,
                end: 9,
                joints: vec![14],
            }],
            corrections: vec![JointCorrection {
                frame: 4,
                joint: 7,
                position: poses[4][7],
            }],
            ..TrackParams::default()
        };
        (frames, poses, params)
    }

    #[test]
    fn resuming_at_a_correction_keeps_the_earlier_frames_and_equals_a_full_track_from_there_on() {
        let (frames, poses, first_params) = scene();
        let n = frames.len();
        let init = SkeletonFrame::from_points(&poses[0]);
        let mut src = MemorySource::new(frames.clone(), 25.0).unwrap();
        let first = track(&mut src, &human21(), &init, &first_params, &NoProgress).unwrap();
        assert!(
            first.failures > 0,
            "the scene should lose some joint-frames"
        );
        // Through the job's JSON document, as the service passes it on.
        let doc = first.to_document().unwrap().to_string();
        let previous = PreviousTrack::from_json(&doc).unwrap();
        assert_eq!(previous, PreviousTrack::from_result(&first));

        // The user drags the right wrist at frame k, 3 px off where it was tracked.
        let k = 20;
        let was = first.sequence.frames[k].joints[11].unwrap();
        let mut params = first_params.clone();
        params.corrections.push(JointCorrection {
            frame: k,
            joint: 11,
            position: [was[0] + 3.0, was[1] - 2.0],
        });
        let full = track(&mut src, &human21(), &init, &params, &NoProgress).unwrap();
        params.resume_from = Some(k);
        let mut counting = Counting {
            inner: MemorySource::new(frames, 25.0).unwrap(),
            reads: Vec::new(),
        };
        let r = resume(
            &mut counting,
            &human21(),
            &init,
            &params,
            &previous,
            &NoProgress,
        )
        .unwrap();

        assert_eq!(r.sequence.len(), n);
        for f in 0..k {
            assert_eq!(r.sequence.frames[f], first.sequence.frames[f], "frame {f}");
            assert_eq!(r.sources[f], first.sources[f], "frame {f}");
        }
        for f in k..n {
            assert_eq!(r.sequence.frames[f], full.sequence.frames[f], "frame {f}");
            assert_eq!(r.sources[f], full.sources[f], "frame {f}");
        }
        assert_eq!(r.sources[k][11], JointSource::Corrected);
        assert_ne!(r.sequence.frames[k + 1], first.sequence.frames[k + 1]);
        // Failures before k are the same in both runs (tracking is causal).
        assert_eq!(r.first_failure, full.first_failure);
        assert_eq!((r.resumed_from, r.tracked_frames), (Some(k), n - k));

        // Read: frames k.. once each, and before k only the state's frames
        // (frame 0's key templates, the corrected wrist's frame 4, anchors).
        let before: Vec<u64> = counting
            .reads
            .iter()
            .copied()
            .filter(|&f| f < k as u64)
            .collect();
        let after: Vec<u64> = counting
            .reads
            .iter()
            .copied()
            .filter(|&f| f >= k as u64)
            .collect();
        assert_eq!(after, (k as u64..n as u64).collect::<Vec<_>>());
        assert_eq!(
            before,
            r.decoded_before_resume
                .iter()
                .map(|&f| f as u64)
                .collect::<Vec<_>>()
        );
        assert!(before.contains(&0) && before.contains(&4) && before.contains(&(k as u64 - 1)));
        assert!(before.len() <= 6, "{before:?}");
        assert_eq!(r.decoded_frames, counting.reads.len());
        println!(
            "resume at {k} of {n}: read {} frames ({before:?} before k)",
            counting.reads.len()
        );
    }

    #[test]
    fn the_rebuilt_state_is_each_joints_last_good_frame_velocity_and_latest_key() {
        // Two joints, five frames: joint 0 tracked at 1 and 3 (lost at 2 and
        // filled in), joint 1 corrected at 2, lost at 3; resume at 4.
        let topology = Topology {
            joints: vec![
                crate::skeleton::JointDef {
                    name: "a".into(),
                    parent: None,
                },
                crate::skeleton::JointDef {
                    name: "b".into(),
                    parent: Some(0),
                },
            ],
        };
        use JointSource::*;
        let at = |x: f32| Some([x, 2.0 * x]);
        let previous = PreviousTrack {
            sequence: SkeletonSequence::new(
                topology,
                25.0,
                [
                    [1.0, 10.0],
                    [2.0, 11.0],
                    [3.0, 13.0],
                    [5.0, 13.5],
                    [6.0, 14.0],
                ]
                .iter()
                .map(|r| SkeletonFrame {
                    joints: vec![at(r[0]), at(r[1])],
                    confidence: None,
                })
                .collect(),
            ),
            sources: vec![
                vec![Initial, Initial],
                vec![Tracked, Tracked],
                vec![Interpolated, Corrected],
                vec![Tracked, Held],
                vec![Tracked, Held],
            ],
            first_failure: vec![Some(2), Some(3)],
            settings: None,
        };
        let mut corrections = vec![Vec::new(); 5];
        corrections[2].push((1, [13.0, 26.0]));
        let first = vec![at(1.0), at(10.0)];
        let s = restore(&previous, 4, &first, &corrections);
        assert_eq!(s.pos[2], vec![None, at(13.0)]);
        assert_eq!(s.pos[3], vec![at(5.0), None]);
        assert_eq!(s.pos[4], vec![None, None]);
        assert_eq!(s.anchor, vec![(3, [5.0, 10.0]), (2, [13.0, 26.0])]);
        // (5 - 2) / 2 over the gap 1 → 3; (13 - 11) / 1.
        assert_eq!(s.velocity, vec![[1.5, 3.0], [2.0, 4.0]]);
        assert_eq!(s.key, vec![(0, [1.0, 2.0]), (2, [13.0, 26.0])]);
        // Resuming at 2: only frames 0 and 1 count, joint 1's key is frame 0's.
        let s = restore(&previous, 2, &first, &corrections);
        assert_eq!(s.anchor, vec![(1, [2.0, 4.0]), (1, [11.0, 22.0])]);
        assert_eq!(s.velocity, vec![[1.0, 2.0], [1.0, 2.0]]);
        assert_eq!(s.key, vec![(0, [1.0, 2.0]), (0, [10.0, 20.0])]);
    }

    #[test]
    fn a_resume_of_a_result_it_cannot_continue_is_refused_naming_the_field() {
        let (frames, poses, first_params) = scene();
        let n = frames.len();
        let init = SkeletonFrame::from_points(&poses[0]);
        let mut src = MemorySource::new(frames, 25.0).unwrap();
        let first = track(&mut src, &human21(), &init, &first_params, &NoProgress).unwrap();
        let previous = PreviousTrack::from_result(&first);
        let at = |k: usize| {
            let mut p = first_params.clone();
            p.corrections.push(JointCorrection {
                frame: k,
                joint: 3,
                position: poses[k.min(n - 1)][3],
            });
            p.resume_from = Some(k);
            p
        };
        let check = |p: &TrackParams, prev: &PreviousTrack| {
            p.validate()
                .and_then(|_| prev.validate(p, &human21(), &init, n))
                .map_err(field)
        };
        assert_eq!(check(&at(12), &previous), Ok(()));
        // No correction at the resume frame.
        let mut p = at(12);
        p.resume_from = Some(13);
        assert_eq!(check(&p, &previous), Err("resume_from".into()));
        assert_eq!(check(&at(n), &previous), Err("resume_from".into()));
        // Another length (another video, or other max_frames).
        let mut short = previous.clone();
        short.sequence.frames.pop();
        short.sources.pop();
        assert_eq!(check(&at(12), &short), Err("previous.frames".into()));
        // Another topology.
        let mut other = previous.clone();
        other.sequence.topology.joints[5].name = "shoulder".into();
        assert_eq!(check(&at(12), &other), Err("previous.topology".into()));
        // Another start.
        let mut moved = previous.clone();
        moved.sequence.frames[0].joints[2] = Some([1.0, 1.0]);
        assert_eq!(check(&at(12), &moved), Err("previous.frames[0]".into()));
        // A correction before k that the previous run did not have, and one it had that is gone.
        let mut p = at(12);
        p.corrections[0].position[0] += 1.0;
        assert_eq!(check(&p, &previous), Err("corrections[0]".into()));
        let mut p = at(12);
        p.corrections.remove(0);
        assert_eq!(check(&p, &previous), Err("corrections".into()));
        // An occlusion mark before k over a joint the previous run tracked there.
        let mut p = at(12);
        p.occlusions.push(OcclusionMark {
            start: 2,
            end: 3,
            joints: vec![0],
        });
        assert_eq!(check(&p, &previous), Err("occlusions[1]".into()));
        // Other tracker settings than the run being resumed, also after a
        // round trip through the stored document; a document without
        // settings (older results) cannot be checked and is accepted.
        let reread = PreviousTrack::from_json(&first.to_document().unwrap().to_string()).unwrap();
        assert_eq!(reread.settings, Some(first_params.tracker_settings()));
        assert_eq!(check(&at(12), &reread), Ok(()));
        let mut p = at(12);
        p.lk.window_radius += 1;
        assert_eq!(check(&p, &reread), Err("lk".into()));
        let mut p = at(12);
        p.max_limb_stretch += 0.25;
        assert_eq!(check(&p, &reread), Err("max_limb_stretch".into()));
        let mut p = at(12);
        p.drift_correction = !p.drift_correction;
        assert_eq!(check(&p, &previous), Err("drift_correction".into()));
        let unchecked = PreviousTrack {
            settings: None,
            ..previous.clone()
        };
        assert_eq!(check(&p, &unchecked), Ok(()));
        // A document without sources is not a tracking result.
        let mut doc = first.to_document().unwrap();
        doc.as_object_mut().unwrap().remove("sources");
        assert_eq!(
            PreviousTrack::from_json(&doc.to_string()).map_err(field),
            Err("sources".into())
        );
        // track() refuses a resume_from it cannot honour, resume() needs one.
        let mut src = MemorySource::new(vec![Frame::new(240, 200); 3], 25.0).unwrap();
        assert_eq!(
            track(&mut src, &human21(), &init, &at(1), &NoProgress)
                .map_err(field)
                .err(),
            Some("resume_from".into())
        );
    }
}
