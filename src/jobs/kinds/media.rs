//! `media.probe` and `media.transcode`.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use vsynth_core::video::{self, OutputFormat, TranscodeParams};

use super::{TypedKind, VIDEO_ONLY};
use crate::error::ApiError;
use crate::jobs::{InputFile, InputSpec, JobContext, JobFailure};

/// `media.probe` takes no params.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ProbeParams {}

pub struct Probe;

impl TypedKind for Probe {
    type Params = ProbeParams;
    fn outputs(&self) -> &'static [&'static str] {
        &["probe"]
    }
    fn memory_estimate(&self, inputs: &BTreeMap<String, InputFile>) -> Option<u64> {
        Some(crate::jobs::streaming_memory_estimate(inputs))
    }
    fn name(&self) -> &'static str {
        "media.probe"
    }
    fn summary(&self) -> &'static str {
        "Probe a video: size, frame count, fps, container, codec."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        VIDEO_ONLY
    }
    fn check(&self, _: &ProbeParams, _: &BTreeMap<String, InputFile>) -> Result<(), ApiError> {
        Ok(())
    }
    fn execute(&self, _: ProbeParams, ctx: &mut JobContext) -> Result<(), JobFailure> {
        ctx.progress.report("probe", 0.0, "reading metadata");
        let input = ctx.input("video")?;
        let info = video::probe(&input.path, &ctx.media)?;
        let doc = serde_json::json!({
            "width": info.width, "height": info.height, "frame_count": info.frame_count,
            "fps": info.fps, "container": info.container, "codec": info.codec,
            "duration_s": info.frame_count as f64 / info.fps,
        });
        ctx.add_json_output("probe", &doc)?;
        ctx.progress.report("probe", 1.0, "done");
        Ok(())
    }
}

/// Params of `media.transcode`.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TranscodeJobParams {
    /// mp4 (H.264), y4m or zip (PNG frames).
    pub format: OutputFormat,
    /// Output frame rate (frames are dropped or repeated); default the input's.
    #[schema(exclusive_minimum = 0, maximum = 1000)]
    pub fps: Option<f64>,
    /// Output width in pixels; default the input's.
    #[schema(minimum = 1, maximum = 8192)]
    pub width: Option<u32>,
    /// Output height in pixels; default the input's.
    #[schema(minimum = 1, maximum = 8192)]
    pub height: Option<u32>,
}

pub struct Transcode;

impl TypedKind for Transcode {
    type Params = TranscodeJobParams;
    fn outputs(&self) -> &'static [&'static str] {
        &["video"]
    }
    fn memory_estimate(&self, inputs: &BTreeMap<String, InputFile>) -> Option<u64> {
        Some(crate::jobs::streaming_memory_estimate(inputs))
    }
    fn name(&self) -> &'static str {
        "media.transcode"
    }
    fn summary(&self) -> &'static str {
        "Convert a video or frame archive to MP4, Y4M or a ZIP of PNG frames, optionally resampling fps and size."
    }
    fn inputs(&self) -> &'static [InputSpec] {
        VIDEO_ONLY
    }
    fn check(
        &self,
        p: &Self::Params,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<(), ApiError> {
        if let Some(fps) = p.fps {
            if !(fps.is_finite() && fps > 0.0 && fps <= 1000.0) {
                return Err(ApiError::validation(
                    "params.fps",
                    format!("fps must be in (0, 1000], got {fps}"),
                ));
            }
        }
        for (name, v) in [("width", p.width), ("height", p.height)] {
            if let Some(v) = v {
                if v == 0 || v > 8192 {
                    return Err(ApiError::validation(
                        format!("params.{name}"),
                        format!("{name} must be in 1..=8192, got {v}"),
                    ));
                }
            }
        }
        if matches!(p.format, OutputFormat::Mp4 | OutputFormat::Mkv)
            && !video::ffmpeg_available(&Default::default())
        {
            return Err(ApiError::DependencyMissing(
                "MP4 output needs ffmpeg, which is not installed on the server (Debian: apt-get install ffmpeg); use format y4m or zip".into(),
            ));
        }
        let _ = inputs;
        Ok(())
    }
    fn execute(&self, p: Self::Params, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let mut src = ctx.open_video("video")?;
        let ext = p.format.extension();
        let path = ctx.output_path(&format!("video.{ext}"));
        let tp = TranscodeParams {
            fps: p.fps,
            width: p.width,
            height: p.height,
        };
        let info = video::transcode(src.as_mut(), &path, p.format, &tp, &ctx.media, ctx.progress)?;
        ctx.add_output("video", p.format.media_type(), &path, Some(info));
        Ok(())
    }
}
