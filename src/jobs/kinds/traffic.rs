//! `traffic.propose`, `traffic.analyze`, `traffic.synthesize`: thin adapters
//! over `vsynth-traffic` (thesis ch. 2).

use std::collections::BTreeMap;
use std::io::Write;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::ToSchema;
use vsynth_core::video;
use vsynth_traffic::cvat::{import_cvat, CvatParams};
use vsynth_traffic::truth::coco::CocoWriter;
use vsynth_traffic::truth::kitti::kitti_lines;
use vsynth_traffic::truth::masks::MaskZipWriter;
use vsynth_traffic::truth::mot::{mot_lines, write_trackeval_zip, SeqInfo};
use vsynth_traffic::{
    analyze, analyze_with_occlusion_image, preset, propose, AnalyzeParams, FrameTruth,
    PresetParams, ProposeParams, Scenario, Scene, SynthParams, TrafficError, VehicleAnnotation,
};

use super::{TypedKind, VIDEO, VIDEO_ONLY};
use crate::error::ApiError;
use crate::jobs::{InputFile, InputKind, InputSpec, JobContext, JobFailure, VideoContent};

/// Sequence name of the TrackEval layout (`<seq>/seqinfo.ini`, `<seq>/gt/gt.txt`).
pub const MOT_SEQUENCE: &str = "vsynth-traffic";

/// Media type of a stored traffic scene (background, occlusion map, vehicle models).
pub const SCENE_MEDIA_TYPE: &str = "application/x-vsynth-traffic-scene";

/// Map a traffic error to a job failure, keeping the vehicle and field.
pub fn failure(e: TrafficError) -> JobFailure {
    match e {
        TrafficError::InvalidInput {
            vehicle: Some(ref v),
            ref field,
            ..
        } => JobFailure::Invalid {
            field: Some(format!("vehicle {v}: {field}")),
            detail: e.to_string(),
        },
        other => JobFailure::classified(&other, None),
    }
}

/// The same mapping for submission-time validation (a 422 naming the field):
/// a vehicle's field under `vehicles` (the list the vehicle indexes), any
/// other field under `params` (where the validated params sit).
fn problem(e: TrafficError, vehicles: &str, params: &str) -> ApiError {
    match &e {
        TrafficError::InvalidInput { vehicle, field, .. } => {
            let f = match vehicle {
                Some(v) => format!("{vehicles}[{v}].{field}"),
                None => format!("{params}.{field}"),
            };
            ApiError::validation(f, e.to_string())
        }
        _ => ApiError::validation("params", e.to_string()),
    }
}

pub struct Propose;

impl TypedKind for Propose {
    type Params = ProposeParams;
    fn outputs(&self) -> &'static [&'static str] {
        &["proposals"]
    }
    fn memory_estimate(&self, inputs: &BTreeMap<String, InputFile>) -> Option<u64> {
        Some(crate::jobs::streaming_memory_estimate(inputs))
    }
    fn name(&self) -> &'static str {
        "traffic.propose"
    }
    fn summary(&self) -> &'static str {
        "Propose vehicle annotations (three keyframes with window and mask each) from a static traffic camera."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        VIDEO_ONLY
    }
    fn check(&self, p: &Self::Params, _: &BTreeMap<String, InputFile>) -> Result<(), ApiError> {
        p.validate().map_err(|e| problem(e, "params", "params"))?;
        Ok(())
    }
    fn execute(&self, p: Self::Params, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let mut src = ctx.open_video("video")?;
        super::warn_static_camera(ctx, src.as_mut(), Some(&p.background))?;
        let proposals = propose(src.as_mut(), &p, ctx.progress).map_err(failure)?;
        let doc =
            serde_json::to_value(&proposals).map_err(|e| JobFailure::Internal(e.to_string()))?;
        // `vehicles` can be passed as-is to `traffic.analyze`.
        let vehicles: Vec<&VehicleAnnotation> = proposals.iter().map(|p| &p.annotation).collect();
        ctx.add_json_output(
            "proposals",
            &serde_json::json!({"proposals": doc, "vehicles": vehicles}),
        )?;
        Ok(())
    }
}

/// Params of `traffic.analyze`.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AnalyzeJobParams {
    /// Per vehicle: ≥ 3 keyframes {frame, window {x0,y0,x1,y1}, mask [[x,y],...]}.
    /// Leave empty when the vehicles come from a `cvat` input.
    #[serde(default)]
    #[schema(value_type = Vec<Object>)]
    pub vehicles: Vec<VehicleAnnotation>,
    /// How a `cvat` input (CVAT for video 1.1 XML) becomes vehicles: `label`
    /// filter, `window_margin` around each polygon.
    #[serde(default)]
    pub cvat: CvatParams,
    /// Analysis settings (PCA components, occlusion threshold, ...).
    #[serde(default)]
    pub options: AnalyzeParams,
}

pub struct Analyze;

impl TypedKind for Analyze {
    type Params = AnalyzeJobParams;
    fn outputs(&self) -> &'static [&'static str] {
        &["scene", "background", "occlusion_map", "summary"]
    }
    fn memory_estimate(&self, inputs: &BTreeMap<String, InputFile>) -> Option<u64> {
        Some(crate::jobs::streaming_memory_estimate(inputs))
    }
    fn name(&self) -> &'static str {
        "traffic.analyze"
    }
    fn summary(&self) -> &'static str {
        "Analyse a traffic video into a scene: background, occlusion map, PCA vehicle models (thesis §2.3.1)."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        &[
            VIDEO,
            InputSpec {
                name: "occlusion_map",
                kind: InputKind::Video,
                required: false,
            },
            InputSpec {
                name: "cvat",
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
        p.options
            .validate()
            .map_err(|e| problem(e, "params.options", "params.options"))?;
        p.cvat
            .validate()
            .map_err(|e| problem(e, "params.cvat", "params.cvat"))?;
        if let Some(v) = inputs.get("video").and_then(|i| i.video.as_ref()) {
            let (vehicles, prefix) = analyze_vehicles(p, inputs.get("cvat"), v.width, v.height)?;
            vsynth_traffic::annotation::validate_annotations(
                &vehicles,
                v.width,
                v.height,
                v.frame_count,
            )
            .map_err(|e| problem(e, prefix, "params"))?;
            if let Some(o) = inputs.get("occlusion_map").and_then(|i| i.video.as_ref()) {
                if (o.width, o.height) != (v.width, v.height) {
                    return Err(ApiError::validation(
                        "inputs.occlusion_map",
                        format!(
                            "the occlusion map is {}x{}, the video {}x{}",
                            o.width, o.height, v.width, v.height
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
    fn execute(&self, mut p: Self::Params, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let mut src = ctx.open_video("video")?;
        let (w, h) = (src.info().width, src.info().height);
        p.vehicles = analyze_vehicles(&p, ctx.inputs.get("cvat"), w, h)
            .map_err(|e| match e {
                ApiError::Validation { detail, field } => JobFailure::Invalid { detail, field },
                other => JobFailure::invalid("inputs.cvat", other.to_string()),
            })?
            .0;
        super::warn_static_camera(ctx, src.as_mut(), Some(&p.options.background))?;
        let scene = if ctx.inputs.contains_key("occlusion_map") {
            // A user-edited occlusion map replaces the computed one (§2.3.1.2).
            let mut occ_src = ctx.open_video("occlusion_map")?;
            let occ_img = image::DynamicImage::ImageRgb8(occ_src.frame(0)?).to_luma8();
            analyze_with_occlusion_image(
                src.as_mut(),
                &p.vehicles,
                &occ_img,
                &p.options,
                ctx.progress,
            )
            .map_err(failure)?
        } else {
            analyze(src.as_mut(), &p.vehicles, &p.options, ctx.progress).map_err(failure)?
        };
        store_scene(ctx, &scene)
    }
}

/// The vehicles of an analysis: inline `params.vehicles`, or imported from the
/// `cvat` input; with the field prefix its errors are reported under.
fn analyze_vehicles(
    p: &AnalyzeJobParams,
    cvat: Option<&InputFile>,
    width: u32,
    height: u32,
) -> Result<(Vec<VehicleAnnotation>, &'static str), ApiError> {
    let Some(input) = cvat else {
        return Ok((p.vehicles.clone(), "params.vehicles"));
    };
    if !p.vehicles.is_empty() {
        return Err(ApiError::validation(
            "params.vehicles",
            "give `vehicles` inline or a `cvat` input, not both",
        ));
    }
    let xml = std::fs::read_to_string(&input.path).map_err(|e| {
        ApiError::validation(
            "inputs.cvat",
            format!("the CVAT document is not readable UTF-8 text: {e}"),
        )
    })?;
    let vehicles = import_cvat(&xml, width, height, &p.cvat).map_err(|e| match e {
        TrafficError::InvalidInput { ref field, .. } => {
            ApiError::validation(format!("inputs.cvat.{field}"), e.to_string())
        }
        other => ApiError::validation("inputs.cvat", other.to_string()),
    })?;
    Ok((vehicles, "inputs.cvat"))
}

/// Stage a scene and its viewable parts as the outputs of an analysis job.
fn store_scene(ctx: &mut JobContext, scene: &Scene) -> Result<(), JobFailure> {
    let bytes = scene.to_bytes().map_err(failure)?;
    let path = ctx.output_path("scene.bin");
    std::fs::write(&path, bytes)?;
    ctx.add_output("scene", SCENE_MEDIA_TYPE, &path, None);
    let bg = scene.background().map_err(failure)?;
    ctx.add_png_output("background", &bg)?;
    let occ_path = ctx.output_path("occlusion_map.png");
    std::fs::write(&occ_path, &scene.occlusion_png)?;
    let occ_info = video::VideoInfo {
        width: scene.width,
        height: scene.height,
        frame_count: 1,
        fps: 25.0,
        container: "png".into(),
        codec: None,
    };
    ctx.add_output("occlusion_map", "image/png", &occ_path, Some(occ_info));
    ctx.add_json_output("summary", &scene_summary(scene))?;
    Ok(())
}

/// What `/v1/traffic/scenes/{id}` shows.
pub fn scene_summary(scene: &Scene) -> Value {
    let vehicles: Vec<Value> = scene
        .vehicles
        .iter()
        .enumerate()
        .map(|(i, v)| {
            serde_json::json!({
                "index": i, "id": v.id, "lane": v.lane,
                "first_frame": v.first_frame, "last_frame": v.last_frame,
                "sprite_width": v.sprite_width, "sprite_height": v.sprite_height,
                "components": v.eigenvalues.len(),
                "observed_frames": v.observed.iter().filter(|o| **o).count(),
                "extrapolated_frames": v.observed.iter().filter(|o| !**o).count(),
                "recon_psnr_db": v.recon_psnr_db,
            })
        })
        .collect();
    serde_json::json!({
        "width": scene.width, "height": scene.height, "fps": scene.fps, "frame_count": scene.frame_count,
        "vehicles": vehicles, "stats": scene.stats,
    })
}

/// Params of `traffic.synthesize`: a preset or an explicit scenario.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SynthesizeJobParams {
    /// `normal`, `jam`, `sudden_stop` or `reverse`; builds the scenario from the scene.
    #[serde(default)]
    #[schema(value_type = Option<String>, example = "normal")]
    pub preset: Option<String>,
    /// Settings of the preset (duration, density, seed).
    #[serde(default)]
    pub preset_options: PresetParams,
    /// An explicit scenario (instead of a preset).
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub scenario: Option<Scenario>,
    /// Rendering settings (car following, noise).
    #[serde(default)]
    pub options: SynthParams,
}

pub struct Synthesize;

impl TypedKind for Synthesize {
    type Params = SynthesizeJobParams;
    fn outputs(&self) -> &'static [&'static str] {
        &[
            "video",
            "ground_truth_mot",
            "ground_truth_coco",
            "ground_truth",
            "summary",
        ]
    }
    fn name(&self) -> &'static str {
        "traffic.synthesize"
    }
    fn summary(&self) -> &'static str {
        "Render a traffic scenario (preset or explicit) from an analysed scene, with exact ground truth (thesis §2.3.2)."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        &[InputSpec {
            name: "scene",
            kind: InputKind::JobOutput {
                kind: "traffic.analyze",
                output: "scene",
            },
            required: true,
        }]
    }
    fn check(
        &self,
        p: &Self::Params,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<(), ApiError> {
        if let (Some(s), Some(input)) = (&p.scenario, inputs.get("scene")) {
            // Check vehicle names and profiles against the scene now, so the client gets a 422.
            if let Ok(bytes) = std::fs::read(&input.path) {
                let scene = Scene::from_bytes(&bytes).map_err(ApiError::internal)?;
                s.validate(&scene)
                    .map_err(|e| problem(e, "params.scenario.instances", "params.scenario"))?;
            }
        }
        match (&p.preset, &p.scenario) {
            (Some(name), None) => {
                p.preset_options
                    .validate()
                    .map_err(|e| problem(e, "params.preset_options", "params.preset_options"))?;
                if !vsynth_traffic::scenario::PRESETS.contains(&name.as_str()) {
                    return Err(ApiError::validation(
                        "params.preset",
                        format!(
                            "unknown preset `{name}`; presets: {:?}",
                            vsynth_traffic::scenario::PRESETS
                        ),
                    ));
                }
            }
            (None, Some(s)) => {
                if !(s.duration_s.is_finite() && s.duration_s > 0.0 && s.duration_s <= 3600.0) {
                    return Err(ApiError::validation(
                        "params.scenario.duration_s",
                        format!("duration_s must be in (0, 3600], got {}", s.duration_s),
                    ));
                }
            }
            _ => {
                return Err(ApiError::validation(
                    "params",
                    "give exactly one of `preset` or `scenario`",
                ))
            }
        }
        Ok(())
    }
    fn execute(&self, p: Self::Params, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let bytes = std::fs::read(&ctx.input("scene")?.path)?;
        let scene = Scene::from_bytes(&bytes).map_err(failure)?;
        let scenario = match (&p.preset, p.scenario) {
            (Some(name), _) => preset(&scene, name, &p.preset_options).map_err(failure)?,
            (None, Some(s)) => s,
            (None, None) => return Err(JobFailure::invalid("params", "no scenario")),
        };
        scenario.validate(&scene).map_err(failure)?;
        let mut out = ctx.start_video_output(
            "video",
            scene.width,
            scene.height,
            scenario.fps,
            VideoContent::Picture,
        )?;
        // Ground truth is formatted frame by frame while synthesising: the
        // per-pixel instance mask (8 MB a frame at 1080p) goes into the PNG ZIP
        // and the COCO RLE at once and is never kept.
        let masks_path = ctx.output_path("instance_masks.zip");
        let mut masks =
            MaskZipWriter::new(std::io::BufWriter::new(std::fs::File::create(&masks_path)?));
        let mut coco = CocoWriter::new();
        let (mut mot, mut kitti) = (String::new(), String::new());
        let mut truth = Vec::new();
        let summary = vsynth_traffic::synthesize(
            &scene,
            &scenario,
            &p.options,
            ctx.progress,
            |_, frame, t| {
                out.push(frame)
                    .map_err(|e| TrafficError::Sink(e.to_string()))?;
                masks.push(t)?;
                coco.push(t);
                mot.push_str(&mot_lines(t));
                kitti.push_str(&kitti_lines(t));
                truth.push(FrameTruth {
                    frame: t.frame,
                    time_s: t.time_s,
                    objects: t.objects.clone(),
                    queue_length: t.queue_length.clone(),
                    width: t.width,
                    height: t.height,
                    instance_mask: Vec::new(),
                });
                Ok(())
            },
        )
        .map_err(failure)?;
        out.finish(ctx)?;
        masks.finish().map_err(failure)?.flush()?;
        ctx.add_output("instance_masks", "application/zip", &masks_path, None);
        let mot_path = ctx.output_path("ground_truth_mot.csv");
        std::fs::write(&mot_path, &mot)?;
        ctx.add_output("ground_truth_mot", "text/csv", &mot_path, None);
        let seq = SeqInfo {
            name: MOT_SEQUENCE.into(),
            frame_rate: scenario.fps,
            length: summary.frames,
            width: scene.width,
            height: scene.height,
        };
        let te_path = ctx.output_path("ground_truth_mot_trackeval.zip");
        write_trackeval_zip(
            &seq,
            &mot,
            std::io::BufWriter::new(std::fs::File::create(&te_path)?),
        )
        .map_err(failure)?
        .flush()?;
        ctx.add_output(
            "ground_truth_mot_trackeval",
            "application/zip",
            &te_path,
            None,
        );
        let kitti_path = ctx.output_path("ground_truth_kitti.txt");
        std::fs::write(&kitti_path, &kitti)?;
        ctx.add_output("ground_truth_kitti", "text/plain", &kitti_path, None);
        let coco_path = ctx.output_path("ground_truth_coco.json");
        coco.write_to(std::io::BufWriter::new(std::fs::File::create(&coco_path)?))?;
        ctx.add_output("ground_truth_coco", "application/json", &coco_path, None);
        ctx.add_json_output(
            "ground_truth",
            &serde_json::to_value(&truth).map_err(|e| JobFailure::Internal(e.to_string()))?,
        )?;
        ctx.add_json_output(
            "summary",
            &serde_json::json!({"summary": summary, "scenario": scenario}),
        )?;
        Ok(())
    }
}
