//! `pose.synthesize`: a new pose from parts of 2–8 photos (thesis §3.4), a
//! thin adapter over `vsynth-pose`.
//!
//! Inputs `photo1`…`photo8` (images; the first two required), per photo an
//! optional `mask<i>` or `plate<i>` (clean background plate), a shared
//! `plate`, and an optional `background` to composite over. Without a mask or
//! plate a photo is cut out by the `chroma` key in params.

use std::collections::BTreeMap;

use image::RgbImage;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use vsynth_pose::{
    synthesize_pose, FusionMode, PoseError, PoseInput, PoseParams, SpriteSource, MAX_INPUTS,
};
use vsynth_sprites::skeleton::{human21, SkeletonFrame, Topology};

use super::TypedKind;
use crate::error::ApiError;
use crate::jobs::{InputFile, InputKind, InputSpec, JobContext, JobFailure};
use vsynth_core::{Classify, ErrorKind};

/// Chroma-key cut-out settings.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ChromaParams {
    /// Key colour (RGB 0–255).
    pub key: [u8; 3],
    /// Euclidean RGB distance within which a pixel is background.
    #[serde(default = "default_tolerance")]
    #[schema(default = 60.0)]
    pub tolerance: f32,
}

fn default_tolerance() -> f32 {
    60.0
}

fn default_plate_threshold() -> f32 {
    30.0
}

/// Params of `pose.synthesize`.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PoseJobParams {
    /// One skeleton per photo, `[[x, y] | null, ...]` in topology order.
    pub skeletons: Vec<Vec<Option<[f32; 2]>>>,
    /// The target skeleton (all joints given).
    pub target: Vec<Option<[f32; 2]>>,
    /// A custom topology; default the 21-joint human.
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub topology: Option<Topology>,
    /// Cut-out by chroma key for photos without mask or plate.
    #[serde(default)]
    pub chroma: Option<ChromaParams>,
    /// Plate cut-out: largest channel difference (0–255) that counts as foreground.
    #[serde(default = "default_plate_threshold")]
    #[schema(default = 30.0)]
    pub plate_threshold: f32,
    /// α of eq. 3.4 (agreement with fixed content).
    #[serde(default)]
    pub alpha: Option<f32>,
    /// β of eq. 3.5 (continuity across patch overlaps).
    #[serde(default)]
    pub beta: Option<f32>,
    /// Side of the fusion patches in pixels.
    #[serde(default)]
    pub patch_size: Option<usize>,
    /// Overlap of neighbouring patches in pixels.
    #[serde(default)]
    pub overlap: Option<usize>,
    /// Parts whose skeleton cost is within this of the best are all fused.
    #[serde(default)]
    pub ambiguity: Option<f32>,
    /// As-rigid-as-possible deformation of the placed parts.
    #[serde(default)]
    pub arap: Option<bool>,
    /// `mrf` (the thesis method) or `average` (baseline).
    #[serde(default)]
    pub fusion: Option<FusionMode>,
}

impl PoseJobParams {
    /// The algorithm parameters, defaults filled in.
    pub fn pose_params(&self) -> PoseParams {
        let d = PoseParams::default();
        PoseParams {
            alpha: self.alpha.unwrap_or(d.alpha),
            beta: self.beta.unwrap_or(d.beta),
            patch_size: self.patch_size.unwrap_or(d.patch_size),
            overlap: self.overlap.unwrap_or(d.overlap),
            ambiguity: self.ambiguity.unwrap_or(d.ambiguity),
            arap: self.arap.unwrap_or(d.arap),
            fusion: self.fusion.unwrap_or(d.fusion),
            ..d
        }
    }
}

const fn image(name: &'static str, required: bool) -> InputSpec {
    InputSpec {
        name,
        kind: InputKind::Video,
        required,
    }
}

static INPUTS: [InputSpec; 26] = [
    image("photo1", true),
    image("photo2", true),
    image("photo3", false),
    image("photo4", false),
    image("photo5", false),
    image("photo6", false),
    image("photo7", false),
    image("photo8", false),
    image("mask1", false),
    image("mask2", false),
    image("mask3", false),
    image("mask4", false),
    image("mask5", false),
    image("mask6", false),
    image("mask7", false),
    image("mask8", false),
    image("plate1", false),
    image("plate2", false),
    image("plate3", false),
    image("plate4", false),
    image("plate5", false),
    image("plate6", false),
    image("plate7", false),
    image("plate8", false),
    image("plate", false),
    image("background", false),
];

/// Photos given, in order (`photo1`, `photo2`, … without gaps).
fn photo_count(inputs: &BTreeMap<String, InputFile>) -> Result<usize, String> {
    let n = (1..=MAX_INPUTS)
        .take_while(|i| inputs.contains_key(&format!("photo{i}")))
        .count();
    if let Some(i) = (n + 1..=MAX_INPUTS).find(|i| inputs.contains_key(&format!("photo{i}"))) {
        return Err(format!("photo{i} is given but photo{} is missing", n + 1));
    }
    Ok(n)
}

/// The field a pose error is about.
fn error_field(e: &PoseError) -> String {
    match e {
        PoseError::InputCount { .. } => "inputs.photo1".into(),
        PoseError::MissingSkeleton { input } => format!("params.skeletons[{input}]"),
        PoseError::InputMismatch { input, field, .. } => {
            format!("inputs.photo{} ({field})", input + 1)
        }
        PoseError::EmptySprite { input, .. } => format!("inputs.photo{}", input + 1),
        PoseError::InvalidInput { field, .. } => format!("params.{field}"),
        _ => "params".into(),
    }
}

fn failure(e: PoseError) -> JobFailure {
    match e {
        PoseError::Core(c) => c.into(),
        other if matches!(other.kind(), ErrorKind::Invalid { .. }) => JobFailure::Invalid {
            field: Some(error_field(&other)),
            detail: other.to_string(),
        },
        other => JobFailure::classified(&other, None),
    }
}

fn skeleton(
    topology: &Topology,
    joints: &[Option<[f32; 2]>],
    field: &str,
) -> Result<SkeletonFrame, ApiError> {
    if joints.len() != topology.len() {
        return Err(ApiError::validation(
            field,
            format!(
                "expected {} joints (the topology's), got {}",
                topology.len(),
                joints.len()
            ),
        ));
    }
    if let Some((j, p)) = joints.iter().enumerate().find_map(|(j, p)| {
        p.filter(|p| !vsynth_sprites::skeleton::coordinate_ok(*p))
            .map(|p| (j, p))
    }) {
        return Err(ApiError::validation(
            format!("{field}[{j}]"),
            format!(
                "joint {} ({}) must be finite and within ±{}, got [{}, {}]",
                j,
                topology.name(j),
                vsynth_sprites::skeleton::MAX_COORDINATE,
                p[0],
                p[1]
            ),
        ));
    }
    Ok(SkeletonFrame {
        joints: joints.to_vec(),
        confidence: None,
    })
}

pub struct Synthesize;

impl TypedKind for Synthesize {
    type Params = PoseJobParams;
    fn outputs(&self) -> &'static [&'static str] {
        &[
            "sprite",
            "composite",
            "parts",
            "fusion_labels",
            "mesh1",
            "result",
        ]
    }
    fn name(&self) -> &'static str {
        "pose.synthesize"
    }
    fn summary(&self) -> &'static str {
        "A new pose from body parts of 2–8 photos: part selection, mesh, ARAP, MRF patch fusion (thesis §3.4)."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        &INPUTS
    }
    fn check(
        &self,
        p: &Self::Params,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<(), ApiError> {
        let n = photo_count(inputs).map_err(|e| ApiError::validation("inputs", e))?;
        if n < 2 {
            return Err(ApiError::validation(
                "inputs.photo2",
                "pose synthesis needs at least two photos (photo1, photo2)",
            ));
        }
        if p.skeletons.len() != n {
            return Err(ApiError::validation(
                "params.skeletons",
                format!(
                    "expected one skeleton per photo ({n}), got {}",
                    p.skeletons.len()
                ),
            ));
        }
        let topology = p.topology.clone().unwrap_or_else(human21);
        topology
            .validate()
            .map_err(|e| ApiError::validation("params.topology", e.to_string()))?;
        for (i, s) in p.skeletons.iter().enumerate() {
            skeleton(&topology, s, &format!("params.skeletons[{i}]"))?;
        }
        let target = skeleton(&topology, &p.target, "params.target")?;
        if let Some(j) = target.joints.iter().position(|p| p.is_none()) {
            return Err(ApiError::validation(
                format!("params.target[{j}]"),
                format!(
                    "the target needs every joint; {} is missing",
                    topology.name(j)
                ),
            ));
        }
        for i in 1..=n {
            let cut = ["mask", "plate"]
                .iter()
                .any(|k| inputs.contains_key(&format!("{k}{i}")))
                || inputs.contains_key("plate");
            if !cut && p.chroma.is_none() {
                return Err(ApiError::validation(
                    format!("inputs.mask{i}"),
                    format!("photo{i} needs a mask{i}, a plate{i} (or shared plate) or params.chroma to cut out the sprite"),
                ));
            }
            let photo = inputs
                .get(&format!("photo{i}"))
                .and_then(|f| f.video.as_ref());
            for k in ["mask", "plate"] {
                let other = inputs
                    .get(&format!("{k}{i}"))
                    .and_then(|f| f.video.as_ref());
                if let (Some(a), Some(b)) = (photo, other) {
                    if (a.width, a.height) != (b.width, b.height) {
                        return Err(ApiError::validation(
                            format!("inputs.{k}{i}"),
                            format!(
                                "{k}{i} is {}x{} but photo{i} is {}x{}",
                                b.width, b.height, a.width, a.height
                            ),
                        ));
                    }
                }
            }
        }
        let pp = p.pose_params();
        pp.validate()
            .map_err(|e| ApiError::validation(error_field(&e), e.to_string()))?;
        Ok(())
    }
    fn execute(&self, p: Self::Params, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let topology = p.topology.clone().unwrap_or_else(human21);
        let still = |ctx: &JobContext, name: &str| -> Result<RgbImage, JobFailure> {
            Ok(ctx.open_video(name)?.frame(0)?)
        };
        let shared_plate = if ctx.inputs.contains_key("plate") {
            Some(still(ctx, "plate")?)
        } else {
            None
        };
        let mut inputs = Vec::new();
        for (i, joints) in p.skeletons.iter().enumerate() {
            let k = i + 1;
            let image = still(ctx, &format!("photo{k}"))?;
            let sprite = if ctx.inputs.contains_key(&format!("mask{k}")) {
                SpriteSource::Mask(
                    image::DynamicImage::ImageRgb8(still(ctx, &format!("mask{k}"))?).to_luma8(),
                )
            } else if ctx.inputs.contains_key(&format!("plate{k}")) {
                SpriteSource::Plate {
                    plate: still(ctx, &format!("plate{k}"))?,
                    threshold: p.plate_threshold,
                }
            } else if let Some(plate) = &shared_plate {
                SpriteSource::Plate {
                    plate: plate.clone(),
                    threshold: p.plate_threshold,
                }
            } else if let Some(c) = &p.chroma {
                SpriteSource::Chroma {
                    key: c.key,
                    tolerance: c.tolerance,
                }
            } else {
                return Err(JobFailure::invalid(
                    format!("inputs.mask{k}"),
                    "no way to cut out the sprite",
                ));
            };
            inputs.push(PoseInput {
                image,
                skeleton: Some(SkeletonFrame {
                    joints: joints.clone(),
                    confidence: None,
                }),
                sprite,
            });
        }
        let background = if ctx.inputs.contains_key("background") {
            Some(still(ctx, "background")?)
        } else {
            None
        };
        let target = SkeletonFrame {
            joints: p.target.clone(),
            confidence: None,
        };
        let out = synthesize_pose(
            &inputs,
            &topology,
            &target,
            background.as_ref(),
            &p.pose_params(),
            ctx.progress,
        )
        .map_err(failure)?;
        let path = ctx.output_path("sprite.png");
        out.sprite
            .save_with_format(&path, image::ImageFormat::Png)
            .map_err(|e| JobFailure::Internal(format!("writing sprite.png: {e}")))?;
        ctx.add_output("sprite", "image/png", &path, None);
        if let Some(c) = &out.composite {
            ctx.add_png_output("composite", c)?;
        }
        ctx.add_png_output("parts", &out.debug.part_map)?;
        ctx.add_png_output("fusion_labels", &out.debug.fusion_labels)?;
        for (i, m) in out.debug.meshes.iter().enumerate() {
            ctx.add_png_output(&format!("mesh{}", i + 1), m)?;
        }
        let s = &out.stats;
        ctx.add_json_output(
            "result",
            &serde_json::json!({
                "parts": out.parts,
                "stats": {
                    "arap_residual_px": s.arap_residual_px,
                    "mesh_vertices": s.mesh_vertices,
                    "mesh_triangles": s.mesh_triangles,
                    "fixed_pixels": s.fixed_pixels,
                    "fused_pixels": s.fused_pixels,
                    "overlap_pixels": s.overlap_pixels,
                    "fusion_nodes": s.fusion_nodes,
                    "bp_iterations": s.bp_iterations,
                    "bp_energy": s.bp_energy,
                },
            }),
        )
    }
}
