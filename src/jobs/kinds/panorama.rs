//! `panorama.register`, `panorama.background`, `panorama.segment`,
//! `panorama.augment`: thin adapters over `vsynth-panorama` (thesis ch. 4).
//!
//! The stages chain through job outputs: every later stage takes the
//! `registration` of a `panorama.register` job (input `registration`, the job
//! id). `panorama.segment` with `params.camera = "static"` takes the video
//! alone: a static camera needs no registration
//! (`vsynth_panorama::segment::static_camera`).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::ToSchema;
use vsynth_core::progress::SubProgress;
use vsynth_core::video::VideoInfo;
use vsynth_core::Frame;
use vsynth_panorama::augment::camera::Keyframe;
use vsynth_panorama::augment::pipeline::{run_pipeline, PipelineParams};
use vsynth_panorama::augment::AugmentParams;
use vsynth_panorama::background::projection::{
    project, project_background, ProjectedPanorama, Projection, ProjectionParams,
};
use vsynth_panorama::background::{
    build_mosaic_from_source, estimate_background, BackgroundParams, BackgroundResult, Mosaic,
};
use vsynth_panorama::register::{
    register, render_mosaic_preview, render_topology, RegisterParams, RegistrationDoc,
};
use vsynth_panorama::segment::labels::{lattice_labels, mask_frame, pixel_labels};
use vsynth_panorama::segment::static_camera::{segment_static, StaticSegmentParams};
use vsynth_panorama::segment::{segment, SegmentParams};
use vsynth_panorama::PanoramaError;

use super::{TypedKind, VIDEO};
use crate::error::ApiError;
use crate::jobs::{InputFile, InputKind, InputSpec, JobContext, JobFailure, VideoContent};

/// The field a panorama error is about, and the failure it maps to.
pub(crate) fn failure(e: PanoramaError) -> JobFailure {
    match e {
        PanoramaError::Core(c) => c.into(),
        other => JobFailure::classified(&other, Some("params")),
    }
}

/// A params error found at submission, as a 422 naming the field.
fn problem(e: PanoramaError, prefix: &str) -> ApiError {
    match &e {
        PanoramaError::InvalidInput { field, .. } => {
            ApiError::validation(format!("{prefix}.{field}"), e.to_string())
        }
        _ => ApiError::validation(prefix, e.to_string()),
    }
}

/// Read the `registration` input of a later stage.
fn load_registration(ctx: &JobContext) -> Result<RegistrationDoc, JobFailure> {
    let text = std::fs::read_to_string(&ctx.input("registration")?.path)?;
    RegistrationDoc::from_json(&text)
        .map_err(|e| JobFailure::invalid("inputs.registration", e.to_string()))
}

/// Params of `panorama.register` (all optional).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct RegisterJobParams {
    /// Reference frame (identity homography).
    pub reference: usize,
    /// Run the §4.3.2.3 re-linking (loops become direct links).
    pub relink: bool,
    /// Run the bundle adjustment (§4.3.2.4).
    pub bundle_adjust: bool,
    /// Shi–Tomasi corners per frame at most.
    pub max_corners: Option<usize>,
    /// Half-width of the sliding window of §4.3.2.2, frames.
    pub window: Option<usize>,
    /// Radial lens distortion coefficients to estimate (§4.2.1.4): 0 = none
    /// (default), 1 = `k1`, 2 = `k1` and `k2`; output in `registration.lens`.
    pub radial_distortion: usize,
    /// Width of the mosaic preview and topology drawing (default 1600).
    #[schema(minimum = 64, maximum = 8192)]
    pub preview_width: u32,
}

impl Default for RegisterJobParams {
    fn default() -> Self {
        let d = RegisterParams::default();
        Self {
            reference: d.reference,
            relink: d.relink,
            bundle_adjust: d.bundle_adjust,
            max_corners: None,
            window: None,
            radial_distortion: d.radial_distortion,
            preview_width: 1600,
        }
    }
}

impl RegisterJobParams {
    /// The algorithm parameters, defaults filled in.
    fn register_params(&self) -> RegisterParams {
        let d = RegisterParams::default();
        RegisterParams {
            reference: self.reference,
            relink: self.relink,
            bundle_adjust: self.bundle_adjust,
            max_corners: self.max_corners.unwrap_or(d.max_corners),
            window: self.window.unwrap_or(d.window),
            radial_distortion: self.radial_distortion,
            ..d
        }
    }
}

pub struct Register;

impl TypedKind for Register {
    type Params = RegisterJobParams;
    fn outputs(&self) -> &'static [&'static str] {
        &["mosaic", "topology", "registration"]
    }
    fn name(&self) -> &'static str {
        "panorama.register"
    }
    fn summary(&self) -> &'static str {
        "Homographies of a panning/zooming video to a reference frame: LK-tracked corners, RANSAC, re-linking of loops, bundle adjustment (thesis §4.3.2)."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        &[VIDEO]
    }
    fn check(
        &self,
        p: &Self::Params,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<(), ApiError> {
        let video = inputs.get("video").and_then(|i| i.video.as_ref());
        if let Some(v) = video {
            if v.frame_count < 2 {
                return Err(ApiError::validation(
                    "inputs.video",
                    format!(
                        "registration needs at least two frames, the video has {}",
                        v.frame_count
                    ),
                ));
            }
        }
        if !(64..=8192).contains(&p.preview_width) {
            return Err(ApiError::validation(
                "params.preview_width",
                format!("must be in 64..=8192, got {}", p.preview_width),
            ));
        }
        // Ranges of every field, the reference frame and the lens options.
        let frames = video.map_or(usize::MAX, |v| v.frame_count as usize);
        p.register_params()
            .validate(frames)
            .map_err(|e| problem(e, "params"))?;
        Ok(())
    }
    fn execute(&self, p: Self::Params, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let params = p.register_params();
        let mut src = ctx.open_video("video")?;
        super::warn_no_camera_motion(ctx, src.as_mut())?;
        let reg = register(src.as_mut(), &params, ctx.progress).map_err(failure)?;
        let preview = render_mosaic_preview(src.as_mut(), &reg, p.preview_width, ctx.progress)
            .map_err(failure)?;
        let topology = render_topology(&reg, Some(&preview), p.preview_width);
        ctx.add_png_output("mosaic", &preview)?;
        ctx.add_png_output("topology", &topology)?;
        let doc = RegistrationDoc::from_registration(&reg);
        ctx.add_json_output(
            "registration",
            &doc.to_json_value()
                .map_err(|e| JobFailure::Internal(e.to_string()))?,
        )
    }
}

/// The `registration` input every later stage takes.
const REGISTRATION: InputSpec = InputSpec {
    name: "registration",
    kind: InputKind::JobOutput {
        kind: "panorama.register",
        output: "registration",
    },
    required: true,
};

/// Inputs of the stages after registration.
static STAGE_INPUTS: [InputSpec; 2] = [VIDEO, REGISTRATION];

/// The registration's frame count must be the video's.
fn check_stage_inputs(inputs: &BTreeMap<String, InputFile>) -> Result<(), ApiError> {
    let (Some(v), Some(r)) = (
        inputs.get("video").and_then(|i| i.video.as_ref()),
        inputs.get("registration"),
    ) else {
        return Ok(());
    };
    let doc = std::fs::read_to_string(&r.path)
        .ok()
        .and_then(|t| RegistrationDoc::from_json(&t).ok())
        .ok_or_else(|| {
            ApiError::validation("inputs.registration", "not a panorama.register output")
        })?;
    doc.check_video(v.frame_count)
        .map_err(|e| ApiError::validation("inputs.registration", e.to_string()))
}

/// The `masks` output: one exact (lossless) frame per video frame.
fn store_masks(
    ctx: &mut JobContext,
    info: &VideoInfo,
    frames: impl Iterator<Item = Frame>,
) -> Result<(), JobFailure> {
    let mut out = ctx.start_video_output(
        "masks",
        info.width,
        info.height,
        info.fps,
        VideoContent::Exact,
    )?;
    for f in frames {
        out.push(&f)?;
    }
    out.finish(ctx)
}

/// Mosaic and static background from the video and its registration.
fn mosaic_and_background(
    ctx: &JobContext,
    src: &mut dyn vsynth_core::video::FrameSource,
    params: &BackgroundParams,
) -> Result<(Mosaic, BackgroundResult), JobFailure> {
    let doc = load_registration(ctx)?;
    let hs = doc.matrices();
    let m = build_mosaic_from_source(
        src,
        &hs,
        &doc.mosaic_params(),
        &SubProgress::new(ctx.progress, 0.0, 0.3),
    )
    .map_err(failure)?;
    let bg = estimate_background(&m, params, &SubProgress::new(ctx.progress, 0.3, 0.7))
        .map_err(failure)?;
    Ok((m, bg))
}

/// Params of `panorama.background`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct BackgroundJobParams {
    /// Patch side in mosaic pixels (nodes every `patch_size / 2`).
    #[schema(minimum = 4, maximum = 256)]
    pub patch_size: Option<usize>,
    /// Weight of the persistence prior (0 = the thesis' eq. 4.12 alone).
    #[schema(minimum = 0)]
    pub persistence_weight: Option<f32>,
    /// Also output the static background as a `cylindrical` or `spherical`
    /// panorama (PNG output `projected`; columns linear in yaw).
    /// `panorama.background` and `panorama.augment` only.
    pub projection: Option<Projection>,
    /// Pixels per radian of the projected panorama as a multiple of the
    /// reference focal length (default 1; capped so no side exceeds 8192).
    #[schema(exclusive_minimum = 0, maximum = 8)]
    pub projection_scale: Option<f64>,
}

impl BackgroundJobParams {
    /// Range checks; `prefix` is where these params sit (`params`, `params.background`).
    fn check(&self, prefix: &str) -> Result<(), ApiError> {
        if let Some(s) = self.patch_size {
            if !(4..=256).contains(&s) {
                return Err(ApiError::validation(
                    format!("{prefix}.patch_size"),
                    format!("must be in 4..=256, got {s}"),
                ));
            }
        }
        if let Some(w) = self.persistence_weight {
            if !(w.is_finite() && w >= 0.0) {
                return Err(ApiError::validation(
                    format!("{prefix}.persistence_weight"),
                    format!("must be finite and ≥ 0, got {w}"),
                ));
            }
        }
        if let Some(sc) = self.projection_scale {
            if !(sc.is_finite() && sc > 0.0 && sc <= 8.0) {
                return Err(ApiError::validation(
                    format!("{prefix}.projection_scale"),
                    format!("must be in (0, 8], got {sc}"),
                ));
            }
        }
        Ok(())
    }

    fn projection_params(&self) -> Option<ProjectionParams> {
        let d = ProjectionParams::default();
        self.projection.map(|projection| ProjectionParams {
            projection,
            scale: self.projection_scale.unwrap_or(d.scale),
            ..d
        })
    }

    fn params(&self) -> BackgroundParams {
        let d = BackgroundParams::default();
        let (w, h, sx, sy) = match self.patch_size {
            Some(s) => (s, s, (s / 2).max(1), (s / 2).max(1)),
            None => (d.patch_width, d.patch_height, d.step_x, d.step_y),
        };
        BackgroundParams {
            patch_width: w,
            patch_height: h,
            step_x: sx,
            step_y: sy,
            persistence_weight: self.persistence_weight.unwrap_or(d.persistence_weight),
            ..d
        }
    }
}

pub struct Background;

impl TypedKind for Background {
    type Params = BackgroundJobParams;
    fn outputs(&self) -> &'static [&'static str] {
        &["background", "coverage", "projected", "summary"]
    }
    fn name(&self) -> &'static str {
        "panorama.background"
    }
    fn summary(&self) -> &'static str {
        "Static background panorama by the two-step patch MRF and gradient-domain compositing (thesis §4.3.3)."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        &STAGE_INPUTS
    }
    fn check(
        &self,
        p: &Self::Params,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<(), ApiError> {
        p.check("params")?;
        check_stage_inputs(inputs)?;
        Ok(())
    }
    fn execute(&self, p: Self::Params, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let mut src = ctx.open_video("video")?;
        let (m, bg) = mosaic_and_background(ctx, src.as_mut(), &p.params())?;
        ctx.add_png_output("background", &bg.image)?;
        ctx.add_png_output(
            "coverage",
            &mask_frame(Some(&bg.coverage), m.width as u32, m.height as u32),
        )?;
        let projected = match p.projection_params() {
            Some(pp) => Some(project_background(&m, &bg, &pp).map_err(failure)?),
            None => None,
        };
        if let Some(pr) = &projected {
            ctx.add_png_output("projected", &pr.image)?;
        }
        ctx.add_json_output(
            "summary",
            &serde_json::json!({
                "mosaic": {"width": m.width, "height": m.height, "origin": [m.origin.0, m.origin.1]},
                "registered_frames": m.registered(),
                "nodes": bg.lattice.nx * bg.lattice.ny,
                "energies": [bg.energies.0, bg.energies.1],
                "projected": projected.as_ref().map(projection_summary),
            }),
        )
    }
}

/// Where the projected panorama's pixels point.
fn projection_summary(p: &ProjectedPanorama) -> Value {
    serde_json::json!({
        "projection": p.projection,
        "width": p.image.width(),
        "height": p.image.height(),
        "yaw0_deg": p.yaw0.to_degrees(),
        "v0": p.v0,
        "pixels_per_radian": p.pixels_per_radian,
        "reference_focal": p.reference_focal,
    })
}

/// The camera of a `panorama.segment` video.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum SegmentCamera {
    /// A panning/zooming camera: input `registration` (a `panorama.register`
    /// job) is required; the static background is the patch MRF over the mosaic.
    #[default]
    Moving,
    /// A static camera: no `registration` input; the per-pixel colour
    /// distributions are read from the frames directly, with the
    /// dynamic-background model (foliage, water) on dynamic labels.
    Static,
}

/// Params of `panorama.segment`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentJobParams {
    /// `moving` (default, needs `inputs.registration`) or `static` (video only).
    pub camera: SegmentCamera,
    /// Confidence of the X84 rule's χ²₃ threshold (default 0.999).
    #[schema(exclusive_minimum = 0, exclusive_maximum = 1)]
    pub confidence: Option<f64>,
    /// `static` only: divide out a per-frame illumination gain (flicker)
    /// before segmenting (default false: the MAD absorbs mild flicker).
    pub flicker_compensation: Option<bool>,
    /// Static background settings (`moving` only; no `projection` here).
    #[schema(default)]
    pub background: BackgroundJobParams,
}

impl SegmentJobParams {
    /// The algorithm parameters, defaults filled in.
    fn segment_params(&self) -> SegmentParams {
        let d = SegmentParams::default();
        SegmentParams {
            confidence: self.confidence.unwrap_or(d.confidence),
            ..d
        }
    }

    /// The static-camera parameters, defaults filled in.
    fn static_params(&self) -> StaticSegmentParams {
        let d = StaticSegmentParams::default();
        StaticSegmentParams {
            confidence: self.confidence.unwrap_or(d.confidence),
            flicker_compensation: self.flicker_compensation.unwrap_or(d.flicker_compensation),
            ..d
        }
    }
}

/// Inputs of `panorama.segment`: the registration only for a moving camera.
static SEGMENT_INPUTS: [InputSpec; 2] = [
    VIDEO,
    InputSpec {
        required: false,
        ..REGISTRATION
    },
];

pub struct Segment;

impl TypedKind for Segment {
    type Params = SegmentJobParams;
    fn outputs(&self) -> &'static [&'static str] {
        &["masks", "labels", "background", "summary"]
    }
    fn name(&self) -> &'static str {
        "panorama.segment"
    }
    fn summary(&self) -> &'static str {
        "Foreground masks by the X84 rule against the static background, static/dynamic labels (thesis §4.3.4); `camera: static` needs no registration and handles dynamic backgrounds (§4.3.5)."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        &SEGMENT_INPUTS
    }
    fn check(
        &self,
        p: &Self::Params,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<(), ApiError> {
        if p.camera == SegmentCamera::Static {
            return check_static(p, inputs);
        }
        if p.flicker_compensation.is_some() {
            return Err(ApiError::validation(
                "params.flicker_compensation",
                "flicker compensation applies to `camera: static` only",
            ));
        }
        // Params first (as for every kind), then the inputs they need.
        p.background.check("params.background")?;
        if p.background.projection.is_some() {
            return Err(ApiError::validation(
                "params.background.projection",
                "only panorama.background and panorama.augment output a projected panorama",
            ));
        }
        p.segment_params()
            .validate()
            .map_err(|e| problem(e, "params"))?;
        if !inputs.contains_key("registration") {
            return Err(ApiError::validation(
                "inputs.registration",
                "input `registration` is required for `camera: moving` (the default); a static camera takes `params.camera: \"static\"` and no registration",
            ));
        }
        check_stage_inputs(inputs)?;
        Ok(())
    }
    fn execute(&self, p: Self::Params, ctx: &mut JobContext) -> Result<(), JobFailure> {
        if p.camera == SegmentCamera::Static {
            return execute_static(&p, ctx);
        }
        let mut src = ctx.open_video("video")?;
        let info = src.info().clone();
        let (m, bg) = mosaic_and_background(ctx, src.as_mut(), &p.background.params())?;
        let sp = p.segment_params();
        let seg = segment(
            &m,
            &bg.image,
            &bg.lattice,
            &sp,
            &SubProgress::new(ctx.progress, 0.7, 0.9),
        )
        .map_err(failure)?;
        store_masks(
            ctx,
            &info,
            (0..info.frame_count as usize)
                .map(|i| mask_frame(seg.frame_mask(&m, i).as_ref(), info.width, info.height)),
        )?;
        // Static (grey) and dynamic (orange) lattice nodes over the background.
        let labels = lattice_labels(&bg.image, &bg.lattice, &seg.dynamic_nodes);
        ctx.add_png_output("labels", &labels)?;
        ctx.add_png_output("background", &bg.image)?;
        ctx.add_json_output(
            "summary",
            &serde_json::json!({
                "threshold": seg.threshold,
                "dynamic_nodes": seg.dynamic_nodes.iter().filter(|d| **d).count(),
                "nodes": seg.dynamic_nodes.len(),
            }),
        )
    }
}

/// Submission checks of `panorama.segment` with `camera: static`.
fn check_static(
    p: &SegmentJobParams,
    inputs: &BTreeMap<String, InputFile>,
) -> Result<(), ApiError> {
    if inputs.contains_key("registration") {
        return Err(ApiError::validation(
            "inputs.registration",
            "a static camera takes no registration (remove it, or use `camera: moving`)",
        ));
    }
    let b = &p.background;
    if b.patch_size.is_some()
        || b.persistence_weight.is_some()
        || b.projection.is_some()
        || b.projection_scale.is_some()
    {
        return Err(ApiError::validation(
            "params.background",
            "background settings apply to `camera: moving`; a static camera uses the per-pixel temporal median",
        ));
    }
    let sp = p.static_params();
    sp.validate(usize::MAX).map_err(|e| problem(e, "params"))?;
    if let Some(v) = inputs.get("video").and_then(|i| i.video.as_ref()) {
        if v.frame_count < 2 || v.frame_count as usize > sp.max_frames {
            return Err(ApiError::validation(
                "inputs.video",
                format!(
                    "a static-camera segmentation takes 2..={} frames, the video has {}",
                    sp.max_frames, v.frame_count
                ),
            ));
        }
    }
    Ok(())
}

/// `panorama.segment` with `camera: static`: masks, background, dynamic labels.
fn execute_static(p: &SegmentJobParams, ctx: &mut JobContext) -> Result<(), JobFailure> {
    let mut src = ctx.open_video("video")?;
    let info = src.info().clone();
    // Scene cuts and a moving camera make the static path wrong: say so.
    super::warn_static_camera(ctx, src.as_mut(), None)?;
    let seg = segment_static(
        src.as_mut(),
        &p.static_params(),
        &SubProgress::new(ctx.progress, 0.0, 0.9),
    )
    .map_err(failure)?;
    store_masks(
        ctx,
        &info,
        seg.masks
            .iter()
            .map(|m| mask_frame(Some(m), info.width, info.height)),
    )?;
    // Dynamic labels (orange) over the background.
    let labels = pixel_labels(&seg.background, &seg.dynamic);
    ctx.add_png_output("labels", &labels)?;
    ctx.add_png_output("background", &seg.background)?;
    ctx.add_json_output(
        "summary",
        &serde_json::json!({
            "camera": "static",
            "threshold": seg.threshold,
            "dynamic_fraction": seg.dynamic_fraction,
            "frames": seg.masks.len(),
        }),
    )
}

/// Params of `panorama.augment`.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct AugmentJobParams {
    /// Virtual focal length relative to the reference (< 1 widens the view; default 0.8).
    #[schema(exclusive_minimum = 0.05, maximum = 20)]
    pub zoom: f64,
    /// Camera keyframes `{frame, pan_deg, tilt_deg, roll_deg}`; empty = the
    /// stabilised original path.
    pub keyframes: Vec<Keyframe>,
    /// Gaussian smoothing of the camera path, frames (default 8).
    #[schema(minimum = 0, maximum = 1000)]
    pub smoothing: Option<f64>,
    /// Output width (0 = the input's, else 16..=8192).
    #[schema(maximum = 8192)]
    pub output_width: u32,
    /// Output height (0 = the input's, else 16..=8192).
    #[schema(maximum = 8192)]
    pub output_height: u32,
    /// Motion blur of the pixels that do not come from the original frame:
    /// shutter fraction of the frame interval along the original camera's
    /// motion (0 = off, ≤ 1).
    #[schema(minimum = 0, maximum = 1)]
    pub motion_blur: f64,
    /// Surface of the augmented video: absent = the pinhole's image plane,
    /// `cylindrical` / `spherical` = the virtual camera looks through a
    /// cylinder / sphere (wide views without stretched borders).
    pub projection: Option<Projection>,
    /// Static background settings.
    #[schema(default)]
    pub background: BackgroundJobParams,
}

impl Default for AugmentJobParams {
    fn default() -> Self {
        let d = AugmentParams::default();
        Self {
            zoom: d.zoom,
            keyframes: Vec::new(),
            smoothing: None,
            output_width: 0,
            output_height: 0,
            motion_blur: d.motion_blur,
            projection: d.projection,
            background: BackgroundJobParams::default(),
        }
    }
}

impl AugmentJobParams {
    /// The algorithm parameters, defaults filled in.
    fn augment_params(&self) -> AugmentParams {
        let d = AugmentParams::default();
        AugmentParams {
            zoom: self.zoom,
            keyframes: self.keyframes.clone(),
            smoothing: self.smoothing.unwrap_or(d.smoothing),
            output_width: self.output_width,
            output_height: self.output_height,
            motion_blur: self.motion_blur,
            projection: self.projection,
            ..d
        }
    }
}

pub struct Augment;

impl TypedKind for Augment {
    type Params = AugmentJobParams;
    fn outputs(&self) -> &'static [&'static str] {
        &["video", "panorama", "projected", "summary"]
    }
    fn name(&self) -> &'static str {
        "panorama.augment"
    }
    fn summary(&self) -> &'static str {
        "Wide-field-of-view video along a user camera path with a moving background filled in (thesis §4.3.5–4.3.7)."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        &STAGE_INPUTS
    }
    fn check(
        &self,
        p: &Self::Params,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<(), ApiError> {
        p.background.check("params.background")?;
        // The crate's bounds (zoom, keyframes inside the video, smoothing,
        // motion blur, output size) are the only check of them.
        let frames = inputs
            .get("video")
            .and_then(|i| i.video.as_ref())
            .map_or(usize::MAX, |v| v.frame_count as usize);
        p.augment_params()
            .validate(frames)
            .map_err(|e| problem(e, "params"))?;
        check_stage_inputs(inputs)?;
        Ok(())
    }
    fn execute(&self, p: Self::Params, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let doc = load_registration(ctx)?;
        let hs = doc.matrices();
        let mut src = ctx.open_video("video")?;
        let info = src.info().clone();
        let params = PipelineParams {
            background: p.background.params(),
            augment: p.augment_params(),
            mosaic: doc.mosaic_params(),
            ..PipelineParams::default()
        };
        let out = run_pipeline(src.as_mut(), &hs, &params, ctx.progress).map_err(failure)?;
        let (w, h) = out
            .augmented
            .frames
            .first()
            .map(|f| f.dimensions())
            .unwrap_or((info.width, info.height));
        let mut video = ctx.start_video_output("video", w, h, info.fps, VideoContent::Picture)?;
        for f in &out.augmented.frames {
            video.push(f)?;
        }
        video.finish(ctx)?;
        ctx.add_png_output("panorama", &out.background)?;
        let projected = match p.background.projection_params() {
            Some(pp) => Some(
                project(
                    &out.background,
                    &out.coverage,
                    out.origin,
                    out.augmented.calibration.reference_focal,
                    out.augmented.calibration.center,
                    &pp,
                )
                .map_err(failure)?,
            ),
            None => None,
        };
        if let Some(pr) = &projected {
            ctx.add_png_output("projected", &pr.image)?;
        }
        let a = &out.augmented;
        ctx.add_json_output(
            "summary",
            &serde_json::json!({
                "frames": a.frames.len(),
                "frames_with_gaps": a.frames_with_gaps,
                "actors_in_view_fraction": a.actors_in_view.iter().filter(|v| **v).count() as f64 / a.actors_in_view.len().max(1) as f64,
                "focal": a.focal,
                "dynamic_fraction": out.dynamic_fraction,
                "projected": projected.as_ref().map(projection_summary),
                "calibration": {
                    "reference_focal": a.calibration.reference_focal,
                    "center": a.calibration.center,
                    "aspect": a.calibration.aspect,
                    "warning": a.calibration.warning,
                    "frames": a.calibration.per_frame(),
                },
            }),
        )
    }
}
