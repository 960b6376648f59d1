//! `media.probe` and `media.transcode`.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use vsynth_core::video::{self, OutputFormat, TranscodeParams};

use super::{parse_params, VIDEO_ONLY};
use crate::error::ApiError;
use crate::jobs::{InputFile, InputSpec, JobContext, JobFailure, JobKind};

pub struct Probe;

impl JobKind for Probe {
    fn memory_estimate(&self, _params: &Value, inputs: &BTreeMap<String, InputFile>) -> u64 {
        crate::jobs::streaming_memory_estimate(inputs)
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
    fn validate(&self, params: &Value, _: &BTreeMap<String, InputFile>) -> Result<Value, ApiError> {
        #[derive(Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        struct P {}
        let p: P = parse_params(params)?;
        Ok(serde_json::to_value(p).unwrap_or_default())
    }
    fn run(&self, ctx: &mut JobContext) -> Result<(), JobFailure> {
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
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TranscodeJobParams {
    /// mp4 (H.264), y4m or zip (PNG frames).
    pub format: OutputFormat,
    pub fps: Option<f64>,
    pub width: Option<u32>,
    pub height: Option<u32>,
}

pub struct Transcode;

impl JobKind for Transcode {
    fn memory_estimate(&self, _params: &Value, inputs: &BTreeMap<String, InputFile>) -> u64 {
        crate::jobs::streaming_memory_estimate(inputs)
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
    fn validate(
        &self,
        params: &Value,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<Value, ApiError> {
        let p: TranscodeJobParams = parse_params(params)?;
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
        Ok(serde_json::to_value(p).unwrap_or_default())
    }
    fn run(&self, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let p: TranscodeJobParams = ctx.params()?;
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
