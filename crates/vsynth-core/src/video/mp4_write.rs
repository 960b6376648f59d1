//! Encoded video writers: raw RGB frames piped into ffmpeg, as H.264 in MP4
//! (libx264, yuv420p) or lossless FFV1 in Matroska.
//!
//! H.264: odd sizes are padded to even (yuv420p needs it) with
//! `pad=ceil(iw/2)*2:ceil(ih/2)*2`; `-movflags +faststart` puts the index
//! first so the file streams (and plays in a browser while it downloads).
//! Quality is a CRF (default 18, visually lossless for our procedural and
//! camera content) and keyframes come at least every 2 s, so random frame
//! reads decode at most 2 s of video. FFV1 keeps every pixel (RGB, every
//! frame a keyframe). ffmpeg writes a temporary file that
//! [`FrameSink::finish`] renames into place once ffmpeg exits cleanly; the
//! whole encode is bounded by [`MediaLimits::ffmpeg_timeout`].

use std::path::{Path, PathBuf};
use std::process::Command;

use super::ffmpeg::{ffmpeg_message, spawn, Running};
use super::y4m_write::fps_ratio;
use super::{FrameSink, MediaLimits};

/// How an encoded output is compressed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Encoder {
    /// H.264 in MP4 at this CRF (0 = lossless luma, 18 = visually lossless, 51 = worst).
    H264 { crf: u8 },
    /// FFV1 (lossless, intra-only) in Matroska.
    Ffv1,
}
use crate::{CoreError, Frame};

pub(crate) struct EncodedWriter {
    run: Option<Running>,
    tmp: Option<tempfile::TempPath>,
    path: PathBuf,
    width: u32,
    height: u32,
}

impl EncodedWriter {
    pub(crate) fn create(
        path: &Path,
        width: u32,
        height: u32,
        fps: f64,
        encoder: Encoder,
        limits: &MediaLimits,
    ) -> Result<Self, CoreError> {
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let tmp = tempfile::Builder::new()
            .prefix(".vsynth-write-")
            .suffix(match encoder {
                Encoder::H264 { .. } => ".mp4",
                Encoder::Ffv1 => ".mkv",
            })
            .tempfile_in(dir)?
            .into_temp_path();
        let (n, d) = fps_ratio(fps);
        let mut cmd = Command::new(&limits.ffmpeg);
        cmd.args(["-nostdin", "-v", "error", "-y"])
            .args(["-f", "rawvideo", "-pix_fmt", "rgb24"])
            .args([
                "-s",
                &format!("{width}x{height}"),
                "-r",
                &format!("{n}/{d}"),
            ])
            .args(["-i", "pipe:0"]);
        match encoder {
            Encoder::H264 { crf } => {
                let gop = ((fps * 2.0).round() as u32).clamp(1, 250).to_string();
                cmd.args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"])
                    .args(["-c:v", "libx264", "-preset", "veryfast"])
                    .args(["-crf", &crf.min(51).to_string(), "-g", &gop])
                    .args(["-pix_fmt", "yuv420p"])
                    .args(["-movflags", "+faststart", "-f", "mp4"]);
            }
            Encoder::Ffv1 => {
                cmd.args(["-c:v", "ffv1", "-level", "3", "-g", "1", "-slices", "4"])
                    .args(["-pix_fmt", "bgr0", "-f", "matroska"]);
            }
        }
        cmd.arg(tmp.as_os_str());
        let run = spawn(cmd, limits.ffmpeg_timeout, true)?;
        Ok(Self {
            run: Some(run),
            tmp: Some(tmp),
            path: path.to_path_buf(),
            width,
            height,
        })
    }

    /// ffmpeg's own account of a failure (it closed the pipe, or exited non-zero).
    fn failure(&mut self, fallback: &str) -> CoreError {
        match self.run.take().map(Running::wait) {
            Some(Ok(done)) => CoreError::Io(std::io::Error::other(format!(
                "ffmpeg encode failed: {}",
                ffmpeg_message(&done.stderr, fallback)
            ))),
            Some(Err(e)) => e,
            None => CoreError::Io(std::io::Error::other(fallback.to_string())),
        }
    }
}

impl FrameSink for EncodedWriter {
    fn push(&mut self, frame: &Frame) -> Result<(), CoreError> {
        if frame.dimensions() != (self.width, self.height) {
            return Err(CoreError::invalid(
                "frame",
                format!("{}x{}", self.width, self.height),
                format!("{}x{}", frame.width(), frame.height()),
            ));
        }
        let res = match self.run.as_mut() {
            Some(run) => run.write_stdin(frame.as_raw()),
            None => {
                return Err(CoreError::Io(std::io::Error::other(
                    "the encoder already failed",
                )))
            }
        };
        res.map_err(|e| self.failure(&e.to_string()))
    }

    fn finish(mut self: Box<Self>) -> Result<(), CoreError> {
        let run = self
            .run
            .take()
            .ok_or_else(|| CoreError::Io(std::io::Error::other("the encoder already failed")))?;
        let done = run.wait()?;
        if !done.status.success() {
            return Err(CoreError::Io(std::io::Error::other(format!(
                "ffmpeg encode failed: {}",
                ffmpeg_message(&done.stderr, "no message")
            ))));
        }
        if let Some(tmp) = self.tmp.take() {
            tmp.persist(&self.path)
                .map_err(|e| CoreError::Io(e.error))?;
        }
        Ok(())
    }
}
