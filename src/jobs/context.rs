//! What a job sees while it runs: its inputs as files, its params, a progress
//! handle, and a staging folder for outputs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::ToSchema;
use vsynth_core::video::{
    self, FrameIndex, FrameSink, FrameSource, MediaLimits, OutputFormat, VideoInfo,
};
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
    /// Folder for derived data (the frame index); filled in at run time.
    #[serde(skip)]
    pub cache_dir: PathBuf,
    /// Keeps the file at `path` from cache eviction while the input lives.
    #[serde(skip)]
    pub pin: Option<std::sync::Arc<crate::storage::Pin>>,
}

/// How a job's video outputs are encoded (the `output` member of a job request).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct OutputSettings {
    /// `mp4` (H.264, yuv420p; the default for pictures), `mkv` (FFV1, lossless;
    /// the default for masks), `y4m` (raw 4:2:0) or `zip` (PNG frames, lossless).
    #[schema(example = "mp4")]
    pub format: Option<OutputFormat>,
    /// H.264 quality for `mp4`: 0..=51, lower is better (default 18, visually lossless).
    #[schema(minimum = 0, maximum = 51, example = 18)]
    pub crf: Option<u8>,
}

impl OutputSettings {
    /// Check the fields; the error names the field.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if let Some(c) = self.crf {
            if c > 51 {
                return Err(("crf", format!("crf must be in 0..=51, got {c}")));
            }
            if self.format.is_some_and(|f| f != OutputFormat::Mp4) {
                return Err(("crf", "crf applies to format mp4 only".into()));
            }
        }
        Ok(())
    }
}

/// What a video output's pixels are, which decides its default encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VideoContent {
    /// Pictures to look at: H.264 MP4 (visually lossless).
    Picture,
    /// Pixels that are data (masks, labels): lossless FFV1.
    Exact,
}

/// An output file the job produced, not yet published.
#[derive(Debug, Clone)]
pub struct StagedOutput {
    pub name: String,
    pub media_type: String,
    pub path: PathBuf,
    pub video: Option<VideoInfo>,
    /// The frame index of an encoded video output (stored with the blob).
    pub index: Option<FrameIndex>,
}

pub struct JobContext<'a> {
    pub inputs: BTreeMap<String, InputFile>,
    pub params: Value,
    pub media: MediaLimits,
    pub progress: &'a dyn Progress,
    /// Encoding of video outputs.
    pub output: OutputSettings,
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
            output: OutputSettings::default(),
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
            index: None,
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
        vsynth_core::png::encode(image)
            .map_err(std::io::Error::other)
            .and_then(|png| std::fs::write(&path, png))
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

    /// Start a video output `name` of `width`×`height` frames at `fps`,
    /// encoded as the job's `output` settings say; by default H.264 MP4 for
    /// [`VideoContent::Picture`] and lossless FFV1 Matroska for
    /// [`VideoContent::Exact`].
    pub fn start_video_output(
        &self,
        name: &str,
        width: u32,
        height: u32,
        fps: f64,
        content: VideoContent,
    ) -> Result<VideoOutput, JobFailure> {
        let default = match content {
            VideoContent::Picture => OutputFormat::Mp4,
            VideoContent::Exact => OutputFormat::Mkv,
        };
        self.start_video_output_as(name, width, height, fps, default)
    }

    fn start_video_output_as(
        &self,
        name: &str,
        width: u32,
        height: u32,
        fps: f64,
        default: OutputFormat,
    ) -> Result<VideoOutput, JobFailure> {
        let format = self.output.format.unwrap_or(default);
        let crf = self.output.crf.unwrap_or(video::DEFAULT_CRF);
        let path = self.output_path(&format!("{name}.{}", format.extension()));
        let writer = video::create_writer_crf(&path, format, width, height, fps, crf, &self.media)?;
        Ok(VideoOutput {
            name: name.to_string(),
            path,
            format,
            writer,
            info: format.written_info(width, height, 0, fps),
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
    format: OutputFormat,
    writer: Box<dyn FrameSink>,
    info: VideoInfo,
}

impl VideoOutput {
    pub fn push(&mut self, frame: &vsynth_core::Frame) -> Result<(), vsynth_core::CoreError> {
        self.writer.push(frame)?;
        self.info.frame_count += 1;
        Ok(())
    }

    /// Close the file and register it as an output of `ctx`. An encoded
    /// output is indexed now (stage `index`), so its first frame read after
    /// publishing is as fast as any other.
    pub fn finish(self, ctx: &mut JobContext) -> Result<(), JobFailure> {
        self.writer.finish()?;
        let index = match self.format {
            OutputFormat::Mp4 | OutputFormat::Mkv => {
                let (info, index) = video::probe_indexed(&self.path, &ctx.media, ctx.progress)?;
                if info.frame_count != self.info.frame_count {
                    return Err(JobFailure::Internal(format!(
                        "output `{}`: {} frames written, {} decode",
                        self.name, self.info.frame_count, info.frame_count
                    )));
                }
                index
            }
            _ => None,
        };
        ctx.add_output(
            &self.name,
            self.format.media_type(),
            &self.path,
            Some(self.info),
        );
        if let Some(last) = ctx.outputs.last_mut() {
            last.index = index;
        }
        Ok(())
    }
}
