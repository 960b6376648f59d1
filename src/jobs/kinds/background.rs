//! `background.median`: per-pixel temporal median background of a static camera.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use vsynth_core::background::{temporal_median, MedianParams};

use super::{TypedKind, VIDEO_ONLY};
use crate::error::ApiError;
use crate::jobs::{InputFile, InputSpec, JobContext, JobFailure};

/// Params of `background.median`.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MedianJobParams {
    /// Use every `step`-th frame (default 1).
    #[serde(default = "one")]
    #[schema(default = 1, minimum = 1, maximum = 100000)]
    pub step: u64,
    /// Use at most this many frames after subsampling.
    #[serde(default)]
    #[schema(minimum = 1)]
    pub max_frames: Option<u64>,
}

fn one() -> u64 {
    1
}

impl MedianJobParams {
    /// The algorithm parameters (the default memory budget).
    fn median_params(&self) -> MedianParams {
        MedianParams {
            step: self.step,
            max_frames: self.max_frames,
            ..MedianParams::default()
        }
    }
}

pub struct Median;

impl TypedKind for Median {
    type Params = MedianJobParams;
    fn outputs(&self) -> &'static [&'static str] {
        &["background"]
    }
    fn memory_estimate(&self, inputs: &BTreeMap<String, InputFile>) -> Option<u64> {
        Some(crate::jobs::streaming_memory_estimate(inputs))
    }
    fn name(&self) -> &'static str {
        "background.median"
    }
    fn summary(&self) -> &'static str {
        "Static background of a fixed-camera video as the exact per-pixel temporal median (thesis §2.3.1.1)."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        VIDEO_ONLY
    }
    fn check(
        &self,
        p: &Self::Params,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<(), ApiError> {
        p.median_params().validate().map_err(|e| {
            let field = match vsynth_core::Classify::kind(&e) {
                vsynth_core::ErrorKind::Invalid { field: Some(f) } => format!("params.{f}"),
                _ => "params".to_string(),
            };
            ApiError::validation(field, e.to_string())
        })?;
        if let Some(v) = inputs.get("video").and_then(|i| i.video.as_ref()) {
            if p.step >= v.frame_count.max(1) && v.frame_count > 1 {
                return Err(ApiError::validation(
                    "params.step",
                    format!(
                        "step {} leaves only one of the video's {} frames",
                        p.step, v.frame_count
                    ),
                ));
            }
        }
        Ok(())
    }
    fn execute(&self, p: Self::Params, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let mut src = ctx.open_video("video")?;
        let params = p.median_params();
        super::warn_static_camera(ctx, src.as_mut(), Some(&params))?;
        let bg = temporal_median(src.as_mut(), &params, ctx.progress)?;
        ctx.add_png_output("background", &bg)?;
        Ok(())
    }
}
