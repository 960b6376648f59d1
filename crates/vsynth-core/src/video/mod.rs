//! Video and image-sequence I/O behind one random-access [`FrameSource`].
//!
//! Native readers: Y4M (4:2:0/4:2:2/4:4:4/mono, 8-bit), ZIP or TAR archives of
//! numbered PNG/JPEG frames, single PNG/JPEG images. Everything else
//! (MP4/MOV/MKV/WebM/AVI) is decoded by `ffmpeg` subprocesses over raw
//! pipes, straight from the file: a small frame index (times and keyframes,
//! built by one decode pass) lets a read start at the keyframe before the
//! frame it wants, and an open decoder keeps serving forward reads, so no
//! raw copy of a video is ever written ([`ffmpeg_source`]).
//! Writers: Y4M, ZIP of PNGs, H.264 MP4 and FFV1 Matroska through ffmpeg.
//!
//! Formats are recognised by content ([`sniff`]), never by file name. Every
//! untrusted size and count is checked against [`MediaLimits`] before the
//! memory or disk it implies is committed. Files live in small modules:
//! `y4m_read`/`y4m_write`/`yuv` (Y4M and colour), `archive`/`still`/
//! `image_check`/`natural` (image frames), `ffmpeg`/`index`/`ffmpeg_source`/
//! `mp4_write` (subprocesses), `zip_write`, `transcode`/`resize`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::{CoreError, Frame, Progress};

mod archive;
pub mod checks;
mod ffmpeg;
mod ffmpeg_source;
mod image_check;
mod index;
#[cfg(feature = "libav")]
mod libav_source;
mod limits;
mod mp4_write;
mod natural;
pub(crate) mod report;
mod resize;
mod sniff;
mod still;
mod transcode;
pub use transcode::stream_command;
mod y4m_read;
mod y4m_write;
mod yuv;
mod zip_write;

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_ffmpeg;

pub use index::{FrameIndex, Gap};
pub use y4m_write::Y4mChroma;

/// What a probe learns about a video or image sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VideoInfo {
    pub width: u32,
    pub height: u32,
    pub frame_count: u64,
    /// Frames per second (25 when the container does not say).
    pub fps: f64,
    /// Container: "y4m", "zip", "tar", "png", "jpeg", or ffmpeg's format name (e.g. "mov,mp4,m4a,3gp,3g2,mj2").
    pub container: String,
    /// Codec name when decoded by ffmpeg (e.g. "h264").
    pub codec: Option<String>,
}

/// The on-disk formats we recognise by content (never by file name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MediaFormat {
    Y4m,
    Zip,
    Tar,
    Png,
    Jpeg,
    /// Anything else: handed to ffmpeg.
    Ffmpeg,
}

/// Safety limits applied to every untrusted input.
#[derive(Debug, Clone)]
pub struct MediaLimits {
    pub max_width: u32,
    pub max_height: u32,
    pub max_frames: u64,
    /// Wall-clock limit for one ffmpeg invocation.
    pub ffmpeg_timeout: Duration,
    /// The ffmpeg executable (looked up on PATH when relative).
    pub ffmpeg: PathBuf,
    /// The ffprobe executable.
    pub ffprobe: PathBuf,
}

impl Default for MediaLimits {
    fn default() -> Self {
        Self {
            max_width: 8192,
            max_height: 8192,
            max_frames: 100_000,
            ffmpeg_timeout: Duration::from_secs(600),
            ffmpeg: PathBuf::from("ffmpeg"),
            ffprobe: PathBuf::from("ffprobe"),
        }
    }
}

/// Random access to the frames of a video without holding it all in memory.
pub trait FrameSource: Send {
    fn info(&self) -> &VideoInfo;
    /// Decode frame `index` (0-based) as RGB8.
    fn frame(&mut self, index: u64) -> Result<Frame, CoreError>;

    /// Rows `y0..y0 + rows` of frame `index`, as a `width`×`rows` image.
    /// Sources that can read part of a frame cheaply override this; band
    /// algorithms such as the temporal median use it to re-read less.
    fn frame_rows(&mut self, index: u64, y0: u32, rows: u32) -> Result<Frame, CoreError> {
        let frame = self.frame(index)?;
        if y0 == 0 && rows == frame.height() {
            return Ok(frame);
        }
        crop_rows(&frame, y0, rows)
    }

    /// True when [`FrameSource::frame_rows`] costs about its share of a
    /// whole frame (no full decode per call), so callers may read many
    /// thin bands instead of holding whole frames.
    fn cheap_row_reads(&self) -> bool {
        false
    }

    /// The same frames resized to `width`×`height`, when the source can
    /// scale while decoding (ffmpeg); see [`resized`] for every source.
    fn resized_source(&self, _width: u32, _height: u32) -> Option<Box<dyn FrameSource>> {
        None
    }

    /// True when reading frames in increasing order is much cheaper than
    /// jumping around (decoders): passes that sample frames should read
    /// them in order and at most once.
    fn sequential_reads_preferred(&self) -> bool {
        false
    }
}

/// `src` with its frames resized to `width`×`height`: scaled by the decoder
/// when it can ([`FrameSource::resized_source`]), else frame by frame
/// (triangle filter, averaging over the source area when shrinking).
pub fn resized(src: &mut dyn FrameSource, width: u32, height: u32) -> Box<dyn FrameSource + '_> {
    if let Some(s) = src.resized_source(width, height) {
        return s;
    }
    let info = VideoInfo {
        width,
        height,
        ..src.info().clone()
    };
    Box::new(ResizedView { inner: src, info })
}

/// A source viewed at another frame size (see [`resized`]).
struct ResizedView<'a> {
    inner: &'a mut dyn FrameSource,
    info: VideoInfo,
}

impl FrameSource for ResizedView<'_> {
    fn info(&self) -> &VideoInfo {
        &self.info
    }
    fn frame(&mut self, index: u64) -> Result<Frame, CoreError> {
        let f = self.inner.frame(index)?;
        Ok(resize::resize_frame(&f, self.info.width, self.info.height))
    }
    fn sequential_reads_preferred(&self) -> bool {
        self.inner.sequential_reads_preferred()
    }
}

/// [`CoreError::FrameOutOfRange`] unless `index` is a frame of `info`.
pub fn check_index(index: u64, info: &VideoInfo) -> Result<(), CoreError> {
    if index >= info.frame_count {
        return Err(CoreError::FrameOutOfRange {
            index,
            count: info.frame_count,
        });
    }
    Ok(())
}

/// Copy rows `y0..y0 + rows` of `frame` into a new image.
pub(crate) fn crop_rows(frame: &Frame, y0: u32, rows: u32) -> Result<Frame, CoreError> {
    let (w, h) = frame.dimensions();
    let end = y0
        .checked_add(rows)
        .filter(|&e| e <= h && rows > 0)
        .ok_or_else(|| {
            CoreError::invalid(
                "rows",
                format!("a non-empty range within 0..{h}"),
                format!("{y0}+{rows}"),
            )
        })?;
    let row_bytes = w as usize * 3;
    let raw = frame.as_raw()[y0 as usize * row_bytes..end as usize * row_bytes].to_vec();
    Frame::from_raw(w, rows, raw).ok_or_else(|| CoreError::Corrupt("row range size".into()))
}

/// A source over frames already in memory (tests, procedural scenes, small
/// clips): owned (`MemorySource::new`, a `Vec`) or borrowed
/// (`MemorySource::borrowed`, a slice).
pub struct MemorySource<F = Vec<Frame>> {
    info: VideoInfo,
    frames: F,
}

impl MemorySource {
    /// All frames must share one size; `fps` must be positive.
    pub fn new(frames: Vec<Frame>, fps: f64) -> Result<Self, CoreError> {
        Self::over(frames, fps)
    }
}

impl<'a> MemorySource<&'a [Frame]> {
    /// A source over borrowed frames; the same checks as [`MemorySource::new`].
    pub fn borrowed(frames: &'a [Frame], fps: f64) -> Result<Self, CoreError> {
        Self::over(frames, fps)
    }
}

impl<F: AsRef<[Frame]>> MemorySource<F> {
    fn over(store: F, fps: f64) -> Result<Self, CoreError> {
        let frames = store.as_ref();
        let first = frames.first().ok_or(CoreError::NoFrames)?;
        let (w, h) = first.dimensions();
        if let Some((i, f)) = frames
            .iter()
            .enumerate()
            .find(|(_, f)| f.dimensions() != (w, h))
        {
            return Err(CoreError::invalid(
                format!("frames[{i}]"),
                format!("{w}x{h}"),
                format!("{}x{}", f.width(), f.height()),
            ));
        }
        if !(fps.is_finite() && fps > 0.0) {
            return Err(CoreError::invalid("fps", "a positive number", fps));
        }
        Ok(Self {
            info: VideoInfo {
                width: w,
                height: h,
                frame_count: frames.len() as u64,
                fps,
                container: "memory".into(),
                codec: None,
            },
            frames: store,
        })
    }
}

impl<F: AsRef<[Frame]> + Send> FrameSource for MemorySource<F> {
    fn info(&self) -> &VideoInfo {
        &self.info
    }
    fn frame(&mut self, index: u64) -> Result<Frame, CoreError> {
        self.frames
            .as_ref()
            .get(index as usize)
            .cloned()
            .ok_or(CoreError::FrameOutOfRange {
                index,
                count: self.info.frame_count,
            })
    }
    fn frame_rows(&mut self, index: u64, y0: u32, rows: u32) -> Result<Frame, CoreError> {
        let frame = self
            .frames
            .as_ref()
            .get(index as usize)
            .ok_or(CoreError::FrameOutOfRange {
                index,
                count: self.info.frame_count,
            })?;
        crop_rows(frame, y0, rows)
    }
    fn cheap_row_reads(&self) -> bool {
        true
    }
}

/// Recognise the format of a file from its first bytes.
pub fn sniff(path: &Path) -> Result<MediaFormat, CoreError> {
    sniff::sniff_path(path)
}

/// True when the configured ffmpeg and ffprobe can be executed.
pub fn ffmpeg_available(limits: &MediaLimits) -> bool {
    ffmpeg::available(limits)
}

/// Read the metadata of a media file, validating it against `limits`.
/// Corrupt or truncated files and files with zero frames are errors. For
/// ffmpeg-decoded media this decodes the video once to count the frames
/// that really decode (see [`probe_indexed`] to keep the index).
pub fn probe(path: &Path, limits: &MediaLimits) -> Result<VideoInfo, CoreError> {
    Ok(probe_indexed(path, limits, &crate::NoProgress)?.0)
}

/// [`probe`], also returning the frame index of ffmpeg-decoded media so
/// the caller can store it ([`FrameIndex::save`]) for later [`open`]s. The
/// decode pass reports stage `"index"` and stops on cancel.
pub fn probe_indexed(
    path: &Path,
    limits: &MediaLimits,
    progress: &dyn Progress,
) -> Result<(VideoInfo, Option<FrameIndex>), CoreError> {
    match sniff(path)? {
        MediaFormat::Ffmpeg => {
            let index = index_ffmpeg(path, limits, progress)?;
            Ok((index.info().clone(), Some(index)))
        }
        _ => Ok((open_native(path, limits)?.info().clone(), None)),
    }
}

/// Probe with ffprobe, then count and index the frames that decode.
fn index_ffmpeg(
    path: &Path,
    limits: &MediaLimits,
    progress: &dyn Progress,
) -> Result<FrameIndex, CoreError> {
    let probed = ffmpeg::probe(path, limits)?;
    let index = index::build(path, probed, limits, progress)?;
    let (announced, count) = (index.packets(), index.frame_count());
    // Containers such as AVI count a few packets that carry no picture (dropped or
    // duplicated frames), so a small shortfall is normal. Pictures lost inside the
    // stream (a damaged group of pictures) are gaps the pipelines skip, with a
    // warning; many lost at the end is a truncated file.
    let tolerated = (announced / 100).max(3);
    let lost_at_end = index.missing_at_end();
    if lost_at_end > tolerated {
        return Err(CoreError::Corrupt(format!(
            "only {count} of {announced} frames decoded: the last {lost_at_end} are missing \
             (a truncated file?)"
        )));
    }
    if count < announced && index.gaps().is_empty() {
        progress.warn(&format!(
            "the container announced {announced} frames but {count} decode; using {count}"
        ));
    }
    Ok(index)
}

/// Open a media file for random frame access. ffmpeg-decoded media is read
/// straight from the file through its frame index, loaded from `cache_dir`
/// or built there (one decode pass) when missing or stale.
pub fn open(
    path: &Path,
    limits: &MediaLimits,
    cache_dir: &Path,
) -> Result<Box<dyn FrameSource>, CoreError> {
    open_with_progress(path, limits, cache_dir, &crate::NoProgress)
}

/// [`open`], reporting a missing index's decode pass (stage `"index"`) to
/// `progress` and stopping it with [`CoreError::Canceled`] on cancel.
pub fn open_with_progress(
    path: &Path,
    limits: &MediaLimits,
    cache_dir: &Path,
    progress: &dyn Progress,
) -> Result<Box<dyn FrameSource>, CoreError> {
    match sniff(path)? {
        MediaFormat::Ffmpeg => {
            let index = match FrameIndex::load(cache_dir, path) {
                Some(i) => i,
                None => {
                    let i = index_ffmpeg(path, limits, progress)?;
                    i.save(cache_dir)?;
                    i
                }
            };
            for w in index.warnings() {
                progress.warn(&w);
            }
            let info = index.info().clone();
            limits::check_size(info.width, info.height, limits)?;
            limits::check_frames(info.frame_count, limits)?;
            let index = std::sync::Arc::new(index);
            #[cfg(feature = "libav")]
            if let Some(s) =
                libav_source::LibavSource::open(path, info.clone(), index.clone(), limits)?
            {
                return Ok(Box::new(s));
            }
            Ok(Box::new(ffmpeg_source::FfmpegSource::new(
                path, info, index, limits,
            )?))
        }
        _ => open_native(path, limits),
    }
}

/// Open a file whose format we read ourselves (everything except [`MediaFormat::Ffmpeg`]).
fn open_native(path: &Path, limits: &MediaLimits) -> Result<Box<dyn FrameSource>, CoreError> {
    Ok(match sniff(path)? {
        MediaFormat::Y4m => Box::new(y4m_read::Y4mSource::open(path, limits)?),
        MediaFormat::Zip => Box::new(archive::ArchiveSource::open_zip(path, limits)?),
        MediaFormat::Tar => Box::new(archive::ArchiveSource::open_tar(path, limits)?),
        MediaFormat::Png | MediaFormat::Jpeg => Box::new(still::StillSource::open(path, limits)?),
        MediaFormat::Ffmpeg => {
            return Err(CoreError::Unsupported(
                "not a natively readable format".into(),
            ))
        }
    })
}

/// Output container for [`create_writer`].
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OutputFormat {
    /// H.264 in MP4 via ffmpeg (yuv420p, even dimensions enforced by padding).
    Mp4,
    /// FFV1 in Matroska via ffmpeg: lossless RGB, every frame a keyframe.
    Mkv,
    /// Native 4:2:0 Y4M... or 4:4:4 when lossless colour matters.
    Y4m,
    /// ZIP of `000000.png`, `000001.png`, ...
    Zip,
}

impl OutputFormat {
    pub fn media_type(self) -> &'static str {
        match self {
            OutputFormat::Mp4 => "video/mp4",
            OutputFormat::Mkv => "video/x-matroska",
            OutputFormat::Y4m => "video/x-yuv4mpeg",
            OutputFormat::Zip => "application/zip",
        }
    }

    /// The usual file extension.
    pub fn extension(self) -> &'static str {
        match self {
            OutputFormat::Mp4 => "mp4",
            OutputFormat::Mkv => "mkv",
            OutputFormat::Y4m => "y4m",
            OutputFormat::Zip => "zip",
        }
    }

    /// What a file of `frame_count` `width`×`height` frames at `fps`
    /// written in this format holds (the MP4 writer pads to even sizes).
    pub fn written_info(self, width: u32, height: u32, frame_count: u64, fps: f64) -> VideoInfo {
        let (width, height) = match self {
            OutputFormat::Mp4 => (width.div_ceil(2) * 2, height.div_ceil(2) * 2),
            _ => (width, height),
        };
        VideoInfo {
            width,
            height,
            frame_count,
            fps,
            container: self.extension().into(),
            codec: match self {
                OutputFormat::Mp4 => Some("h264".into()),
                OutputFormat::Mkv => Some("ffv1".into()),
                _ => None,
            },
        }
    }

    /// True when the format keeps every pixel exactly (FFV1 Matroska, PNG ZIP).
    pub fn is_lossless(self) -> bool {
        matches!(self, OutputFormat::Mkv | OutputFormat::Zip)
    }
}

/// Default H.264 quality (CRF) of encoded outputs: visually lossless.
pub const DEFAULT_CRF: u8 = 18;

/// A streaming sink for frames of one size.
pub trait FrameSink {
    fn push(&mut self, frame: &Frame) -> Result<(), CoreError>;
    /// Flush and close; the file is complete only after this returns Ok.
    fn finish(self: Box<Self>) -> Result<(), CoreError>;
}

/// Create a writer for `width`×`height` frames at `fps` into `path`.
///
/// Output goes to a temporary file next to `path` that is renamed over
/// `path` by [`FrameSink::finish`], so a failed or abandoned write never
/// leaves a half file under the final name. Y4M is written as 4:2:0
/// (`C420jpeg`); use [`create_y4m_writer`] for 4:4:4.
pub fn create_writer(
    path: &Path,
    format: OutputFormat,
    width: u32,
    height: u32,
    fps: f64,
    limits: &MediaLimits,
) -> Result<Box<dyn FrameSink>, CoreError> {
    create_writer_crf(path, format, width, height, fps, DEFAULT_CRF, limits)
}

/// [`create_writer`] with an explicit H.264 CRF (0..=51; used by MP4 only).
pub fn create_writer_crf(
    path: &Path,
    format: OutputFormat,
    width: u32,
    height: u32,
    fps: f64,
    crf: u8,
    limits: &MediaLimits,
) -> Result<Box<dyn FrameSink>, CoreError> {
    check_writer_args(width, height, fps, limits)?;
    if crf > 51 {
        return Err(CoreError::invalid("crf", "0..=51", crf));
    }
    Ok(match format {
        OutputFormat::Y4m => Box::new(y4m_write::Y4mWriter::create(
            path,
            width,
            height,
            fps,
            Y4mChroma::C420jpeg,
        )?),
        OutputFormat::Zip => Box::new(zip_write::ZipPngWriter::create(path, width, height)?),
        OutputFormat::Mp4 => Box::new(mp4_write::EncodedWriter::create(
            path,
            width,
            height,
            fps,
            mp4_write::Encoder::H264 { crf },
            limits,
        )?),
        OutputFormat::Mkv => Box::new(mp4_write::EncodedWriter::create(
            path,
            width,
            height,
            fps,
            mp4_write::Encoder::Ffv1,
            limits,
        )?),
    })
}

/// Create a Y4M writer with an explicit chroma layout.
pub fn create_y4m_writer(
    path: &Path,
    width: u32,
    height: u32,
    fps: f64,
    chroma: Y4mChroma,
    limits: &MediaLimits,
) -> Result<Box<dyn FrameSink>, CoreError> {
    check_writer_args(width, height, fps, limits)?;
    Ok(Box::new(y4m_write::Y4mWriter::create(
        path, width, height, fps, chroma,
    )?))
}

fn check_writer_args(
    width: u32,
    height: u32,
    fps: f64,
    limits: &MediaLimits,
) -> Result<(), CoreError> {
    if width == 0 || height == 0 {
        return Err(CoreError::invalid(
            "size",
            "positive width and height",
            format!("{width}x{height}"),
        ));
    }
    limits::check_size(width, height, limits)?;
    if !(fps.is_finite() && fps > 0.0 && fps <= 1000.0) {
        return Err(CoreError::invalid("fps", "a number in (0, 1000]", fps));
    }
    Ok(())
}

/// Options for [`transcode`].
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct TranscodeParams {
    /// Output frame rate; frames are dropped or repeated to match. None keeps the input rate.
    pub fps: Option<f64>,
    /// Output width; height follows the aspect ratio when `height` is None.
    pub width: Option<u32>,
    pub height: Option<u32>,
}

/// Re-encode `src` into `dst` with the given format, rate and size.
pub fn transcode(
    src: &mut dyn FrameSource,
    dst: &Path,
    format: OutputFormat,
    params: &TranscodeParams,
    limits: &MediaLimits,
    progress: &dyn Progress,
) -> Result<VideoInfo, CoreError> {
    transcode::run(src, dst, format, params, limits, progress)
}
