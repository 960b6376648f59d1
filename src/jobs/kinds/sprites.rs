//! `skeleton.import`, `sprites.track`, `sprites.animate`: thin adapters over
//! `vsynth-sprites` (thesis §3.3).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::ToSchema;
use vsynth_core::{Classify, ErrorKind};
use vsynth_pose::fallback::{
    select_fallback_frames, synthesize_fallback, FallbackInput, FallbackParams,
};
use vsynth_pose::PoseError;
use vsynth_sprites::import::{import, ImportInput, ImportParams, SkeletonFormat};
use vsynth_sprites::matching::plot::{plot_matching, PlotParams};
use vsynth_sprites::matching::{match_skeletons, MatchParams};
use vsynth_sprites::render::{render_animation, Cutout, RenderParams};
use vsynth_sprites::skeleton::{human21, SkeletonFrame, SkeletonSequence, Topology};
use vsynth_sprites::track::{
    frames_to_track, render_preview, resume, track, PreviousTrack, TrackParams,
};
use vsynth_sprites::SpritesError;

use super::{TypedKind, VIDEO};
use crate::error::ApiError;
use crate::jobs::{InputFile, InputKind, InputSpec, JobContext, JobFailure, VideoContent};

/// The field a sprites error is about, for problem documents.
fn error_field(e: &SpritesError, prefix: &str) -> String {
    match e.kind() {
        ErrorKind::Invalid { field: Some(f) } => crate::jobs::join_field(prefix, &f),
        _ => prefix.to_string(),
    }
}

fn failure(e: impl Into<SpritesError>, prefix: &str) -> JobFailure {
    let e: SpritesError = e.into();
    match e {
        SpritesError::Core(c) => c.into(),
        // Not a bad field: the video defeated the tracker.
        e @ SpritesError::TrackingLost { .. } => JobFailure::Invalid {
            field: None,
            detail: e.to_string(),
        },
        other if matches!(other.kind(), ErrorKind::Invalid { .. }) => JobFailure::Invalid {
            field: Some(error_field(&other, prefix)),
            detail: other.to_string(),
        },
        other => JobFailure::classified(&other, None),
    }
}

fn problem(e: impl Into<SpritesError>, prefix: &str) -> ApiError {
    let e: SpritesError = e.into();
    ApiError::validation(error_field(&e, prefix), e.to_string())
}

/// A skeleton sequence given inline in params or as an uploaded JSON document.
fn sequence(
    ctx: &JobContext,
    inline: &Option<Value>,
    input: &str,
) -> Result<SkeletonSequence, JobFailure> {
    let text = match inline {
        Some(v) => v.to_string(),
        None => std::fs::read_to_string(&ctx.input(input)?.path)?,
    };
    SkeletonSequence::from_json(&text).map_err(|e| failure(e, &format!("params.{input}")))
}

fn check_sequence_at_submission(
    inline: &Option<Value>,
    inputs: &BTreeMap<String, InputFile>,
    name: &str,
) -> Result<Option<SkeletonSequence>, ApiError> {
    let text = match (inline, inputs.get(name)) {
        (Some(_), Some(_)) => {
            return Err(ApiError::validation(
                format!("params.{name}"),
                format!("give `{name}` inline or as an input, not both"),
            ))
        }
        (Some(v), None) => v.to_string(),
        (None, Some(i)) => std::fs::read_to_string(&i.path).map_err(ApiError::internal)?,
        (None, None) => {
            return Err(ApiError::validation(
                format!("params.{name}"),
                format!("`{name}` is required (inline in params or as an input asset)"),
            ))
        }
    };
    let seq =
        SkeletonSequence::from_json(&text).map_err(|e| problem(e, &format!("params.{name}")))?;
    Ok(Some(seq))
}

/// Params of `skeleton.import`.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ImportJobParams {
    /// json, bvh, amc (with an `asf` input), coco17, openpose25.
    pub format: SkeletonFormat,
    /// Camera, fps and keypoint confidence settings of the importer.
    #[serde(default)]
    pub options: ImportParams,
}

pub struct Import;

impl TypedKind for Import {
    type Params = ImportJobParams;
    fn outputs(&self) -> &'static [&'static str] {
        &["skeletons"]
    }
    fn name(&self) -> &'static str {
        "skeleton.import"
    }
    fn summary(&self) -> &'static str {
        "Import BVH, CMU ASF/AMC, COCO-17 or OpenPose BODY_25 into a 21-joint 2D skeleton sequence."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        &[
            InputSpec {
                name: "file",
                kind: InputKind::Document,
                required: true,
            },
            InputSpec {
                name: "asf",
                kind: InputKind::Document,
                required: false,
            },
        ]
    }
    fn check(
        &self,
        p: &Self::Params,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<(), ApiError> {
        if p.format == SkeletonFormat::Amc && !inputs.contains_key("asf") {
            return Err(ApiError::validation(
                "inputs.asf",
                "an AMC import needs the ASF skeleton as input `asf`",
            ));
        }
        Ok(())
    }
    fn execute(&self, p: Self::Params, ctx: &mut JobContext) -> Result<(), JobFailure> {
        ctx.progress.report("import", 0.0, "parsing");
        let text = std::fs::read_to_string(&ctx.input("file")?.path)?;
        let asf = match ctx.inputs.get("asf") {
            Some(a) => Some(std::fs::read_to_string(&a.path)?),
            None => None,
        };
        let seq = import(
            p.format,
            &ImportInput {
                text: &text,
                asf: asf.as_deref(),
            },
            &p.options,
        )
        .map_err(|e| failure(e, "inputs.file"))?;
        let json: Value =
            serde_json::from_str(&seq.to_json().map_err(|e| failure(e, "skeletons"))?)
                .map_err(|e| JobFailure::Internal(e.to_string()))?;
        ctx.add_json_output("skeletons", &json)?;
        Ok(())
    }
}

/// Params of `sprites.track`.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TrackJobParams {
    /// Joint positions in the first frame, `[[x, y], ...]` in topology order.
    pub initial: Vec<[f32; 2]>,
    /// A custom topology; default the 21-joint human.
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub topology: Option<Topology>,
    /// Tracker settings, corrections and occlusion marks; `resume_from`
    /// (with the input `previous`) re-tracks from a corrected frame only.
    #[serde(default)]
    pub options: TrackParams,
}

/// The `previous` input: the `skeletons` of an earlier `sprites.track` job.
const PREVIOUS: InputSpec = InputSpec {
    name: "previous",
    kind: InputKind::JobOutput {
        kind: "sprites.track",
        output: "skeletons",
    },
    required: false,
};

static TRACK_INPUTS: [InputSpec; 2] = [VIDEO, PREVIOUS];

/// A resume error as a problem field: the previous document's fields are
/// under `inputs.previous`, the others under `params.options`.
fn resume_field(e: &SpritesError) -> String {
    match e.kind() {
        ErrorKind::Invalid { field: Some(f) } => match f.strip_prefix("previous") {
            Some(rest) => format!("inputs.previous{rest}"),
            None => crate::jobs::join_field("params.options", &f),
        },
        _ => "inputs.previous".to_string(),
    }
}

/// Read and check the `previous` input against the job (at submission and
/// again in the run): the same video, and a result `resume_from` continues.
fn previous_track(
    path: &std::path::Path,
    video_sha256: &str,
    p: &TrackJobParams,
    topology: &Topology,
    video_frames: u64,
) -> Result<PreviousTrack, (String, String)> {
    let text =
        std::fs::read_to_string(path).map_err(|e| ("inputs.previous".into(), e.to_string()))?;
    let doc: Value =
        serde_json::from_str(&text).map_err(|e| ("inputs.previous".into(), e.to_string()))?;
    if let Some(sha) = doc.pointer("/video/sha256").and_then(Value::as_str) {
        if sha != video_sha256 {
            return Err((
                "inputs.previous".into(),
                "the previous track is of another video than `inputs.video`".into(),
            ));
        }
    }
    let prev = PreviousTrack::from_json(&text)
        .map_err(|e| (error_field(&e, "inputs.previous"), e.to_string()))?;
    prev.validate(
        &p.options,
        topology,
        &SkeletonFrame::from_points(&p.initial),
        frames_to_track(&p.options, video_frames),
    )
    .map_err(|e| (resume_field(&e), e.to_string()))?;
    Ok(prev)
}

pub struct Track;

impl TypedKind for Track {
    type Params = TrackJobParams;
    fn outputs(&self) -> &'static [&'static str] {
        &["skeletons", "preview", "summary"]
    }
    fn name(&self) -> &'static str {
        "sprites.track"
    }
    fn summary(&self) -> &'static str {
        "Track a 2D skeleton through a video with pyramidal Lucas–Kanade, corrections and occlusion marks (thesis §3.3.1); with `previous` and `options.resume_from`, re-track from a corrected frame only."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        &TRACK_INPUTS
    }
    fn check(
        &self,
        p: &Self::Params,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<(), ApiError> {
        p.options
            .validate()
            .map_err(|e| problem(e, "params.options"))?;
        let topology = p.topology.clone().unwrap_or_else(human21);
        topology
            .validate()
            .map_err(|e| problem(e, "params.topology"))?;
        let first = SkeletonSequence::new(
            topology.clone(),
            25.0,
            vec![SkeletonFrame::from_points(&p.initial)],
        );
        let video = inputs.get("video");
        let info = video.and_then(|i| i.video.as_ref());
        first
            .validate(info.map(|v| (v.width, v.height)))
            .map_err(|e| problem(e, "params.initial"))?;
        match (p.options.resume_from, inputs.get("previous")) {
            (Some(_), None) => Err(ApiError::validation(
                "inputs.previous",
                "`options.resume_from` continues an earlier result: give that sprites.track job's id as input `previous`",
            )),
            (None, Some(_)) => Err(ApiError::validation(
                "params.options.resume_from",
                "input `previous` is only used to resume: give the corrected frame to re-track from",
            )),
            (Some(_), Some(prev)) => {
                let (Some(video), Some(info)) = (video, info) else {
                    return Ok(());
                };
                previous_track(&prev.path, &video.sha256, p, &topology, info.frame_count)
                    .map(|_| ())
                    .map_err(|(field, detail)| ApiError::validation(field, detail))
            }
            (None, None) => Ok(()),
        }
    }
    fn execute(&self, p: Self::Params, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let topology = p.topology.clone().unwrap_or_else(human21);
        let mut src = ctx.open_video("video")?;
        let info = src.info().clone();
        let initial = SkeletonFrame::from_points(&p.initial);
        let video_sha256 = ctx.input("video")?.sha256.clone();
        let result = match ctx.inputs.get("previous") {
            Some(prev) if p.options.resume_from.is_some() => {
                let previous =
                    previous_track(&prev.path, &video_sha256, &p, &topology, info.frame_count)
                        .map_err(|(field, detail)| JobFailure::Invalid {
                            field: Some(field),
                            detail,
                        })?;
                resume(
                    src.as_mut(),
                    &topology,
                    &initial,
                    &p.options,
                    &previous,
                    ctx.progress,
                )
            }
            _ => track(src.as_mut(), &topology, &initial, &p.options, ctx.progress),
        }
        .map_err(|e| failure(e, "params"))?;
        if result.failures > 0 {
            ctx.progress.warn(&format!(
                "{} joint-frames ({:.1} %) lost track and were interpolated or held; add corrections where confidence is low (first failures in `tracking.first_failure`)",
                result.failures,
                100.0 * (1.0 - result.tracked_fraction)
            ));
        }
        let mut doc = result.to_document().map_err(|e| failure(e, "skeletons"))?;
        doc["video"] = serde_json::json!({ "sha256": video_sha256 });
        ctx.add_json_output("skeletons", &doc)?;
        let from = result.resumed_from.unwrap_or(0);
        let mut summary = doc["tracking"].clone();
        summary["frames"] = serde_json::json!(result.sequence.len());
        summary["preview_from"] = serde_json::json!(from);
        ctx.add_json_output("summary", &summary)?;
        let mut preview = ctx.start_video_output(
            "preview",
            info.width,
            info.height,
            info.fps,
            VideoContent::Picture,
        )?;
        render_preview(
            src.as_mut(),
            &result.sequence,
            from,
            &mut |f| preview.push(f).map_err(SpritesError::from),
            ctx.progress,
        )
        .map_err(|e| failure(e, "preview"))?;
        preview.finish(ctx)
    }
}

/// Params of `sprites.animate`.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AnimateJobParams {
    /// Skeletons of the source video's frames (a skeleton-sequence document), unless given as input `source_skeletons`.
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub source_skeletons: Option<Value>,
    /// The motion to perform, unless given as input `target_skeletons`.
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub target_skeletons: Option<Value>,
    /// Matching weights (α, β, penalties), refinement and locks.
    #[serde(default)]
    pub options: MatchParams,
    /// Cut the sprite out against the source's median background and composite it onto the `background` input.
    #[serde(default)]
    pub cutout_threshold: Option<u8>,
    /// Fallback of thesis §3.4: target frames whose best source pose cost
    /// exceeds this are synthesised by `pose.synthesize` from the best-matching
    /// source frames instead of copied (None = never).
    #[serde(default)]
    #[schema(minimum = 0)]
    pub synthesize_above: Option<f32>,
    /// At most this many frames are synthesised (the worst first).
    #[serde(default = "default_synthesize_max")]
    #[schema(default = 50)]
    pub synthesize_max_frames: usize,
}

fn default_synthesize_max() -> usize {
    50
}

impl AnimateJobParams {
    /// The §3.4 fallback's parameters (the rest at their defaults).
    fn fallback_params(&self) -> FallbackParams {
        FallbackParams {
            synthesize_above: self.synthesize_above,
            max_frames: self.synthesize_max_frames,
            ..FallbackParams::default()
        }
    }
}

/// A fallback error as a job failure (its fields are under `params`).
fn fallback_failure(e: PoseError) -> JobFailure {
    match e {
        PoseError::Core(c) => c.into(),
        other => JobFailure::classified(&other, Some("params")),
    }
}

pub struct Animate;

impl TypedKind for Animate {
    type Params = AnimateJobParams;
    fn outputs(&self) -> &'static [&'static str] {
        &["frame_order", "plot", "video", "synthesized"]
    }
    fn name(&self) -> &'static str {
        "sprites.animate"
    }
    fn summary(&self) -> &'static str {
        "Reorder source frames so the filmed figure performs the target skeleton motion (thesis §3.3.2)."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        &[
            VIDEO,
            InputSpec {
                name: "source_skeletons",
                kind: InputKind::Document,
                required: false,
            },
            InputSpec {
                name: "target_skeletons",
                kind: InputKind::Document,
                required: false,
            },
            InputSpec {
                name: "background",
                kind: InputKind::Video,
                required: false,
            },
        ]
    }
    fn check(
        &self,
        p: &Self::Params,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<(), ApiError> {
        p.options
            .validate()
            .map_err(|e| problem(e, "params.options"))?;
        let source = check_sequence_at_submission(&p.source_skeletons, inputs, "source_skeletons")?;
        let target = check_sequence_at_submission(&p.target_skeletons, inputs, "target_skeletons")?;
        if let (Some(s), Some(t)) = (&source, &target) {
            if t.is_empty() {
                return Err(problem(
                    SpritesError::EmptyTarget,
                    "params.target_skeletons",
                ));
            }
            vsynth_sprites::skeleton::check_compatible(&s.topology, &t.topology)
                .map_err(|e| problem(e, "params.target_skeletons"))?;
            let size = inputs
                .get("video")
                .and_then(|i| i.video.as_ref())
                .map(|v| (v.width, v.height));
            s.validate(size)
                .map_err(|e| problem(e, "params.source_skeletons"))?;
            t.validate(None)
                .map_err(|e| problem(e, "params.target_skeletons"))?;
            if let Some(v) = inputs.get("video").and_then(|i| i.video.as_ref()) {
                if s.len() as u64 > v.frame_count {
                    return Err(ApiError::validation(
                        "params.source_skeletons",
                        format!(
                            "{} source skeletons but the video has {} frames",
                            s.len(),
                            v.frame_count
                        ),
                    ));
                }
            }
        }
        p.fallback_params().validate().map_err(|e| {
            let field = match e.kind() {
                ErrorKind::Invalid { field: Some(f) } => crate::jobs::join_field("params", &f),
                _ => "params".to_string(),
            };
            ApiError::validation(field, e.to_string())
        })?;
        if p.cutout_threshold.is_some() && !inputs.contains_key("background") {
            return Err(ApiError::validation(
                "inputs.background",
                "a cut-out needs a `background` image input",
            ));
        }
        Ok(())
    }
    fn execute(&self, p: Self::Params, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let source = sequence(ctx, &p.source_skeletons, "source_skeletons")?;
        let target = sequence(ctx, &p.target_skeletons, "target_skeletons")?;
        let result = match_skeletons(&source, &target, &p.options, ctx.progress)
            .map_err(|e| failure(e, "params"))?;
        let order: Vec<Value> = result
            .chosen
            .iter()
            .zip(&result.cost)
            .zip(&result.best_cost)
            .enumerate()
            .map(|(i, ((s, c), b))| serde_json::json!({"target": i, "source": s, "cost": c, "best_cost": b}))
            .collect();
        ctx.add_json_output(
            "frame_order",
            &serde_json::json!({
                "frames": order, "total_cost": result.total_cost,
                "max_freeze_frames": result.max_freeze_frames, "fluctuations": result.fluctuations,
                "target_blocks": result.target_blocks, "source_blocks": result.source_blocks,
                "block_assignment": result.block_assignment,
            }),
        )?;
        let plot = plot_matching(&result, source.len(), &PlotParams::default())
            .map_err(|e| failure(e, "plot"))?;
        ctx.add_png_output("plot", &plot)?;

        let mut src = ctx.open_video("video")?;
        let info = src.info().clone();
        // Frames to synthesise (thesis §3.4 fallback): the worst matches above the threshold.
        let fallback = p.fallback_params();
        let worst = select_fallback_frames(&result.cost, &fallback);
        let plate = if p.cutout_threshold.is_some() || !worst.is_empty() {
            Some(vsynth_core::background::temporal_median(
                src.as_mut(),
                &Default::default(),
                ctx.progress,
            )?)
        } else {
            None
        };
        let mut synthesized: BTreeMap<usize, image::RgbImage> = BTreeMap::new();
        if let (Some(plate), false) = (&plate, worst.is_empty()) {
            let out = synthesize_fallback(
                FallbackInput {
                    source: &source,
                    target: &target,
                    cost: &p.options.cost,
                    video: src.as_mut(),
                    plate,
                },
                &worst,
                &fallback,
                ctx.progress,
            )
            .map_err(fallback_failure)?;
            // A frame that cannot be synthesised keeps its matched source frame.
            for (i, e) in &out.failed {
                tracing::warn!(frame = i, error = %e, "pose synthesis fallback failed");
            }
            synthesized = out.frames;
        }
        let cutout = match (p.cutout_threshold, ctx.inputs.contains_key("background")) {
            (Some(threshold), true) => {
                let plate = plate.clone().unwrap_or_default();
                let mut bg_src = ctx.open_video("background")?;
                let background = image::imageops::resize(
                    &bg_src.frame(0)?,
                    info.width,
                    info.height,
                    image::imageops::FilterType::Triangle,
                );
                Some(Cutout {
                    plate,
                    background,
                    threshold,
                    offset: [0, 0],
                })
            }
            _ => None,
        };
        let fps = target.fps.max(1.0);
        let mut out =
            ctx.start_video_output("video", info.width, info.height, fps, VideoContent::Picture)?;
        let mut i = 0usize;
        render_animation(
            src.as_mut(),
            &result.chosen,
            &RenderParams { cutout },
            &mut |f| {
                let frame = synthesized.get(&i).unwrap_or(f);
                i += 1;
                out.push(frame).map_err(SpritesError::from)
            },
            ctx.progress,
        )
        .map_err(|e| failure(e, "render"))?;
        out.finish(ctx)?;
        ctx.add_json_output(
            "synthesized",
            &serde_json::json!({
                "threshold": p.synthesize_above,
                "frames": synthesized.keys().collect::<Vec<_>>(),
                "failed": worst.iter().filter(|i| !synthesized.contains_key(i)).collect::<Vec<_>>(),
            }),
        )
    }
}
