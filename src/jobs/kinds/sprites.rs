//! `skeleton.import`, `sprites.track`, `sprites.animate`: thin adapters over
//! `vsynth-sprites` (thesis §3.3).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use vsynth_sprites::import::{import, ImportInput, ImportParams, SkeletonFormat};
use vsynth_sprites::matching::plot::{plot_matching, PlotParams};
use vsynth_sprites::matching::{match_skeletons, MatchParams};
use vsynth_sprites::render::{render_animation, Cutout, RenderParams};
use vsynth_sprites::skeleton::{human21, SkeletonFrame, SkeletonSequence, Topology};
use vsynth_sprites::track::{render_preview, track, TrackParams};
use vsynth_sprites::SpritesError;

use super::{parse_params, VIDEO, VIDEO_ONLY};
use crate::error::ApiError;
use crate::jobs::{InputFile, InputKind, InputSpec, JobContext, JobFailure, JobKind};

/// The field a sprites error is about, for problem documents.
fn error_field(e: &SpritesError, prefix: &str) -> String {
    match e {
        SpritesError::InvalidInput { field, .. } => format!("{prefix}.{field}"),
        SpritesError::BadJoint { frame, joint, .. } => {
            format!("{prefix}.frames[{frame}].joints[{joint}]")
        }
        SpritesError::JointCount { frame, .. } => format!("{prefix}.frames[{frame}].joints"),
        SpritesError::TopologyMismatch { joints, .. } => {
            format!("{prefix}.topology ({})", joints.join(", "))
        }
        _ => prefix.to_string(),
    }
}

fn failure(e: SpritesError, prefix: &str) -> JobFailure {
    match e {
        SpritesError::Core(c) => c.into(),
        other => JobFailure::Invalid {
            field: Some(error_field(&other, prefix)),
            detail: other.to_string(),
        },
    }
}

fn problem(e: SpritesError, prefix: &str) -> ApiError {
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
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportJobParams {
    /// json, bvh, amc (with an `asf` input), coco17, openpose25.
    pub format: SkeletonFormat,
    #[serde(default)]
    pub options: ImportParams,
}

pub struct Import;

impl JobKind for Import {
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
    fn validate(
        &self,
        params: &Value,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<Value, ApiError> {
        let p: ImportJobParams = parse_params(params)?;
        if p.format == SkeletonFormat::Amc && !inputs.contains_key("asf") {
            return Err(ApiError::validation(
                "inputs.asf",
                "an AMC import needs the ASF skeleton as input `asf`",
            ));
        }
        Ok(serde_json::to_value(p).unwrap_or_default())
    }
    fn run(&self, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let p: ImportJobParams = ctx.params()?;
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
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackJobParams {
    /// Joint positions in the first frame, `[[x, y], ...]` in topology order.
    pub initial: Vec<[f32; 2]>,
    /// A custom topology; default the 21-joint human.
    #[serde(default)]
    pub topology: Option<Topology>,
    #[serde(default)]
    pub options: TrackParams,
}

pub struct Track;

impl JobKind for Track {
    fn name(&self) -> &'static str {
        "sprites.track"
    }
    fn summary(&self) -> &'static str {
        "Track a 2D skeleton through a video with pyramidal Lucas–Kanade, corrections and occlusion marks (thesis §3.3.1)."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        VIDEO_ONLY
    }
    fn validate(
        &self,
        params: &Value,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<Value, ApiError> {
        let p: TrackJobParams = parse_params(params)?;
        let topology = p.topology.clone().unwrap_or_else(human21);
        topology
            .validate()
            .map_err(|e| problem(e, "params.topology"))?;
        let first =
            SkeletonSequence::new(topology, 25.0, vec![SkeletonFrame::from_points(&p.initial)]);
        let size = inputs
            .get("video")
            .and_then(|i| i.video.as_ref())
            .map(|v| (v.width, v.height));
        first
            .validate(size)
            .map_err(|e| problem(e, "params.initial"))?;
        Ok(serde_json::to_value(p).unwrap_or_default())
    }
    fn run(&self, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let p: TrackJobParams = ctx.params()?;
        let topology = p.topology.unwrap_or_else(human21);
        let mut src = ctx.open_video("video")?;
        let info = src.info().clone();
        let initial = SkeletonFrame::from_points(&p.initial);
        let result = track(src.as_mut(), &topology, &initial, &p.options, ctx.progress)
            .map_err(|e| failure(e, "params"))?;
        if result.failures > 0 {
            ctx.progress.warn(&format!(
                "{} joint-frames lost track and were interpolated or held; add corrections where confidence is low",
                result.failures
            ));
        }
        let mut doc: Value = serde_json::from_str(
            &result
                .sequence
                .to_json()
                .map_err(|e| failure(e, "skeletons"))?,
        )
        .map_err(|e| JobFailure::Internal(e.to_string()))?;
        doc["sources"] = serde_json::to_value(&result.sources).unwrap_or(Value::Null);
        ctx.add_json_output("skeletons", &doc)?;
        let mut preview = ctx.start_video_output("preview", info.width, info.height, info.fps)?;
        render_preview(
            src.as_mut(),
            &result.sequence,
            &mut |f| preview.push(f).map_err(SpritesError::from),
            ctx.progress,
        )
        .map_err(|e| failure(e, "preview"))?;
        preview.finish(ctx)
    }
}

/// Params of `sprites.animate`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnimateJobParams {
    /// Skeletons of the source video's frames (a skeleton-sequence document), unless given as input `source_skeletons`.
    #[serde(default)]
    pub source_skeletons: Option<Value>,
    /// The motion to perform, unless given as input `target_skeletons`.
    #[serde(default)]
    pub target_skeletons: Option<Value>,
    /// Matching weights (α, β, penalties), refinement and locks.
    #[serde(default)]
    pub options: MatchParams,
    /// Cut the sprite out against the source's median background and composite it onto the `background` input.
    #[serde(default)]
    pub cutout_threshold: Option<u8>,
}

pub struct Animate;

impl JobKind for Animate {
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
    fn validate(
        &self,
        params: &Value,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<Value, ApiError> {
        let p: AnimateJobParams = parse_params(params)?;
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
        if p.cutout_threshold.is_some() && !inputs.contains_key("background") {
            return Err(ApiError::validation(
                "inputs.background",
                "a cut-out needs a `background` image input",
            ));
        }
        Ok(serde_json::to_value(p).unwrap_or_default())
    }
    fn run(&self, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let p: AnimateJobParams = ctx.params()?;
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
        let cutout = match (p.cutout_threshold, ctx.inputs.contains_key("background")) {
            (Some(threshold), true) => {
                let plate = vsynth_core::background::temporal_median(
                    src.as_mut(),
                    &Default::default(),
                    ctx.progress,
                )?;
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
        let mut out = ctx.start_video_output("video", info.width, info.height, fps)?;
        render_animation(
            src.as_mut(),
            &result.chosen,
            &RenderParams { cutout },
            &mut |f| out.push(f).map_err(SpritesError::from),
            ctx.progress,
        )
        .map_err(|e| failure(e, "render"))?;
        out.finish(ctx)
    }
}
