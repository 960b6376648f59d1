//! What a job sees while it runs: its inputs as files, its params, a progress
//! handle, and a staging folder for outputs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;
use vsynth_core::video::{self, FrameSink, FrameSource, MediaLimits, OutputFormat, VideoInfo};
use vsynth_core::Progress;

use super::JobFailure;

/// A resolved input: which asset, and where its bytes are.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct InputFile {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub asset_id: Option<String>,
    pub sha256: String,
    pub media_type: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub video: Option<VideoInfo>,
    /// Filled in at run time.
    #[serde(skip)]
    pub path: PathBuf,
    /// Folder for derived data (decoded frame cache); filled in at run time.
    #[serde(skip)]
    pub cache_dir: PathBuf,
}

/// An output file the job produced, not yet published.
#[derive(Debug, Clone)]
pub struct StagedOutput {
    pub name: String,
    pub media_type: String,
    pub path: PathBuf,
    pub video: Option<VideoInfo>,
}

pub struct JobContext<'a> {
    pub inputs: BTreeMap<String, InputFile>,
    pub params: Value,
    pub media: MediaLimits,
    pub progress: &'a dyn Progress,
    staging: PathBuf,
    outputs: Vec<StagedOutput>,
}

impl<'a> JobContext<'a> {
    pub fn new(
        inputs: BTreeMap<String, InputFile>,
        params: Value,
        media: MediaLimits,
        progress: &'a dyn Progress,
        staging: PathBuf,
    ) -> std::io::Result<Self> {
        std::fs::create_dir_all(&staging)?;
        Ok(Self {
            inputs,
            params,
            media,
            progress,
            staging,
            outputs: Vec::new(),
        })
    }

    pub fn input(&self, name: &str) -> Result<&InputFile, JobFailure> {
        self.inputs.get(name).ok_or_else(|| {
            JobFailure::invalid(
                format!("inputs.{name}"),
                format!("input `{name}` is missing"),
            )
        })
    }

    /// Open a video input for random frame access.
    pub fn open_video(&self, name: &str) -> Result<Box<dyn FrameSource>, JobFailure> {
        let input = self.input(name)?;
        Ok(video::open_with_progress(
            &input.path,
            &self.media,
            &input.cache_dir,
            self.progress,
        )?)
    }

    /// Parse the (already validated) params.
    pub fn params<T: serde::de::DeserializeOwned>(&self) -> Result<T, JobFailure> {
        serde_json::from_value(self.params.clone())
            .map_err(|e| JobFailure::invalid("params", e.to_string()))
    }

    /// A path in the staging folder for an output file.
    pub fn output_path(&self, file_name: &str) -> PathBuf {
        self.staging.join(file_name)
    }

    /// Register a staged file as the output `name`.
    pub fn add_output(
        &mut self,
        name: &str,
        media_type: &str,
        path: &Path,
        video: Option<VideoInfo>,
    ) {
        self.outputs.push(StagedOutput {
            name: name.to_string(),
            media_type: media_type.to_string(),
            path: path.to_path_buf(),
            video,
        });
    }

    /// Write a JSON document as the output `name`.
    pub fn add_json_output(&mut self, name: &str, value: &Value) -> Result<(), JobFailure> {
        let path = self.output_path(&format!("{name}.json"));
        let bytes =
            serde_json::to_vec_pretty(value).map_err(|e| JobFailure::Internal(e.to_string()))?;
        std::fs::write(&path, bytes)?;
        self.add_output(name, "application/json", &path, None);
        Ok(())
    }

    /// Write an image as a PNG output `name`.
    pub fn add_png_output(
        &mut self,
        name: &str,
        image: &vsynth_core::Frame,
    ) -> Result<(), JobFailure> {
        let path = self.output_path(&format!("{name}.png"));
        image
            .save_with_format(&path, image::ImageFormat::Png)
            .map_err(|e| JobFailure::Internal(format!("writing {name}.png: {e}")))?;
        let info = VideoInfo {
            width: image.width(),
            height: image.height(),
            frame_count: 1,
            fps: 25.0,
            container: "png".into(),
            codec: None,
        };
        self.add_output(name, "image/png", &path, Some(info));
        Ok(())
    }

    /// Start a Y4M video output `name` of `width`×`height` frames at `fps`.
    pub fn start_video_output(
        &self,
        name: &str,
        width: u32,
        height: u32,
        fps: f64,
    ) -> Result<VideoOutput, JobFailure> {
        let path = self.output_path(&format!("{name}.y4m"));
        let writer =
            video::create_writer(&path, OutputFormat::Y4m, width, height, fps, &self.media)?;
        Ok(VideoOutput {
            name: name.to_string(),
            path,
            writer,
            info: VideoInfo {
                width,
                height,
                frame_count: 0,
                fps,
                container: "y4m".into(),
                codec: None,
            },
        })
    }

    pub fn into_outputs(self) -> Vec<StagedOutput> {
        self.outputs
    }

    pub fn staging_dir(&self) -> &Path {
        &self.staging
    }
}

/// A video output being written frame by frame (see [`JobContext::start_video_output`]).
pub struct VideoOutput {
    name: String,
    path: PathBuf,
    writer: Box<dyn FrameSink>,
    info: VideoInfo,
}

impl VideoOutput {
    pub fn push(&mut self, frame: &vsynth_core::Frame) -> Result<(), vsynth_core::CoreError> {
        self.writer.push(frame)?;
        self.info.frame_count += 1;
        Ok(())
    }

    /// Close the file and register it as an output of `ctx`.
    pub fn finish(self, ctx: &mut JobContext) -> Result<(), JobFailure> {
        self.writer.finish()?;
        ctx.add_output(
            &self.name,
            OutputFormat::Y4m.media_type(),
            &self.path,
            Some(self.info),
        );
        Ok(())
    }
}
