//! `panorama.register`, `panorama.background`, `panorama.segment`,
//! `panorama.augment`: thin adapters over `vsynth-panorama` (thesis ch. 4).
//!
//! The stages chain through job outputs: every later stage takes the
//! `registration` of a `panorama.register` job (input `registration`, the job
//! id), `panorama.segment` and `panorama.augment` also the `background` of a
//! `panorama.background` job.

use std::collections::BTreeMap;

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use vsynth_panorama::register::{register, render_mosaic_preview, render_topology, RegisterParams};
use vsynth_panorama::PanoramaError;

use super::{parse_params, VIDEO};
use crate::error::ApiError;
use crate::jobs::{InputFile, InputSpec, JobContext, JobFailure, JobKind};

/// The field a panorama error is about, and the failure it maps to.
pub(crate) fn failure(e: PanoramaError) -> JobFailure {
    match e {
        PanoramaError::Core(c) => c.into(),
        PanoramaError::InvalidInput { ref field, .. } => JobFailure::Invalid {
            field: Some(format!("params.{field}")),
            detail: e.to_string(),
        },
        other => JobFailure::Invalid {
            field: None,
            detail: other.to_string(),
        },
    }
}

/// The registration document: per-frame homographies (row-major, frame pixel
/// → reference pixel; `null` for unlinked frames) and the topology graph.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RegistrationDoc {
    pub reference: usize,
    pub frame_size: (u32, u32),
    pub homographies: Vec<Option<[[f64; 3]; 3]>>,
    /// The tree solution before bundle adjustment.
    pub tree_homographies: Vec<Option<[[f64; 3]; 3]>>,
    pub bounds: vsynth_panorama::register::MosaicBounds,
    pub edges: Vec<vsynth_panorama::register::Edge>,
    pub parents: Vec<Option<usize>>,
    pub unlinked: Vec<usize>,
    pub warnings: Vec<String>,
    pub bundle: Option<vsynth_panorama::register::BundleReport>,
}

fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

impl RegistrationDoc {
    fn from_registration(r: &vsynth_panorama::register::Registration) -> Self {
        let conv = |v: &[Option<Matrix3<f64>>]| v.iter().map(|h| h.as_ref().map(rows)).collect();
        Self {
            reference: r.reference,
            frame_size: r.frame_size,
            homographies: conv(&r.homographies),
            tree_homographies: conv(&r.tree_homographies),
            bounds: r.bounds,
            edges: r.edges.clone(),
            parents: r.parents.clone(),
            unlinked: r.unlinked.clone(),
            warnings: r.warnings.clone(),
            bundle: r.bundle,
        }
    }

    /// The homographies as matrices.
    pub fn matrices(&self) -> Vec<Option<Matrix3<f64>>> {
        self.homographies
            .iter()
            .map(|h| {
                h.map(|r| {
                    Matrix3::new(
                        r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1],
                        r[2][2],
                    )
                })
            })
            .collect()
    }

    /// Read the `registration` input of a later stage.
    pub fn load(ctx: &JobContext) -> Result<Self, JobFailure> {
        let text = std::fs::read_to_string(&ctx.input("registration")?.path)?;
        serde_json::from_str(&text).map_err(|e| {
            JobFailure::invalid(
                "inputs.registration",
                format!("not a panorama.register output: {e}"),
            )
        })
    }
}

/// Params of `panorama.register` (all optional).
#[derive(Debug, Clone, Serialize, Deserialize)]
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
    /// Width of the mosaic preview and topology drawing.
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
            preview_width: 1600,
        }
    }
}

pub struct Register;

impl JobKind for Register {
    fn name(&self) -> &'static str {
        "panorama.register"
    }
    fn summary(&self) -> &'static str {
        "Homographies of a panning/zooming video to a reference frame: LK-tracked corners, RANSAC, re-linking of loops, bundle adjustment (thesis §4.3.2)."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        &[VIDEO]
    }
    fn validate(
        &self,
        params: &Value,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<Value, ApiError> {
        let p: RegisterJobParams = parse_params(params)?;
        if let Some(v) = inputs.get("video").and_then(|i| i.video.as_ref()) {
            if v.frame_count < 2 {
                return Err(ApiError::validation(
                    "inputs.video",
                    format!(
                        "registration needs at least two frames, the video has {}",
                        v.frame_count
                    ),
                ));
            }
            if p.reference as u64 >= v.frame_count {
                return Err(ApiError::validation(
                    "params.reference",
                    format!(
                        "reference frame {} is past the video's {} frames",
                        p.reference, v.frame_count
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
        Ok(serde_json::to_value(p).unwrap_or_default())
    }
    fn run(&self, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let p: RegisterJobParams = ctx.params()?;
        let d = RegisterParams::default();
        let params = RegisterParams {
            reference: p.reference,
            relink: p.relink,
            bundle_adjust: p.bundle_adjust,
            max_corners: p.max_corners.unwrap_or(d.max_corners),
            window: p.window.unwrap_or(d.window),
            ..d
        };
        let mut src = ctx.open_video("video")?;
        let reg = register(src.as_mut(), &params, ctx.progress).map_err(failure)?;
        let preview = render_mosaic_preview(src.as_mut(), &reg, p.preview_width, ctx.progress)
            .map_err(failure)?;
        let topology = render_topology(&reg, Some(&preview), p.preview_width);
        ctx.add_png_output("mosaic", &preview)?;
        ctx.add_png_output("topology", &topology)?;
        let doc = RegistrationDoc::from_registration(&reg);
        ctx.add_json_output(
            "registration",
            &serde_json::to_value(&doc).map_err(|e| JobFailure::Internal(e.to_string()))?,
        )
    }
}
