//! Frames of an ffmpeg-decoded video, straight from the decoder: no raw
//! copy of the video is ever written.
//!
//! A [`FrameIndex`] (built once, kept in the cache folder) gives every
//! decodable frame's time and the keyframes. Reading frame `i` starts an
//! ffmpeg decoder at the keyframe before `i` (`-ss` on the keyframe's time)
//! and selects frames from `i`'s time on (`-copyts`, `select=gte(t,…)`), so
//! only the group of pictures that holds `i` is decoded. The decoder then
//! stays open: the next read at or after the current position, in the same
//! group or within a short gap, continues the same stream. Sequential passes
//! (medians, occlusion maps, proposals, registration) therefore decode the
//! video exactly once, and random reads cost at most one group of pictures.
//!
//! [`FfmpegSource::resized`] gives a sibling source that scales inside
//! ffmpeg (area averaging), for passes that work at reduced resolution.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::Duration;

use super::ffmpeg::{ffmpeg_message, file_url, input_guard_args, spawn, Running};
use super::index::FrameIndex;
use super::limits::{rgb_frame_bytes, to_usize};
use super::{FrameSource, MediaLimits, VideoInfo};
use crate::{CoreError, Frame};

/// Wall-clock limit of one decoder stream: sequential passes over long
/// videos read one stream for a long time. A stream that hits it is
/// restarted where it stopped (see [`FfmpegSource::frame`]).
const STREAM_TIMEOUT_FLOOR: Duration = Duration::from_secs(3600);

pub(crate) struct FfmpegSource {
    path: PathBuf,
    info: VideoInfo,
    index: Arc<FrameIndex>,
    limits: MediaLimits,
    /// `Some((w, h))` when frames are scaled from the decoded size.
    scale_flags: Option<&'static str>,
    frame_bytes: usize,
    stream: Option<Stream>,
    scratch: Vec<u8>,
}

struct Stream {
    run: Running,
    /// Index of the next frame the stream will deliver.
    next: u64,
}

impl FfmpegSource {
    pub(crate) fn new(
        path: &Path,
        info: VideoInfo,
        index: Arc<FrameIndex>,
        limits: &MediaLimits,
    ) -> Result<Self, CoreError> {
        let frame_bytes = to_usize(rgb_frame_bytes(info.width, info.height)?, "frame bytes")?;
        Ok(Self {
            path: path.to_path_buf(),
            info,
            index,
            limits: limits.clone(),
            scale_flags: None,
            frame_bytes,
            stream: None,
            scratch: Vec::new(),
        })
    }

    /// A source over the same video whose frames ffmpeg scales to `width`×`height`.
    pub(crate) fn resized(&self, width: u32, height: u32) -> Result<Self, CoreError> {
        let mut s = Self::new(
            &self.path,
            VideoInfo {
                width,
                height,
                ..self.info.clone()
            },
            self.index.clone(),
            &self.limits,
        )?;
        s.scale_flags = Some("area");
        Ok(s)
    }

    /// Start a decoder that delivers frames `i, i+1, …`.
    fn start(&mut self, i: u64) -> Result<(), CoreError> {
        self.stream = None;
        let key = self.index.key_before(i);
        let lo = self.index.time(i) - self.index.half_gap(i);
        let mut cmd = Command::new(&self.limits.ffmpeg);
        cmd.args(["-nostdin", "-v", "error"])
            .args(input_guard_args())
            .arg("-copyts");
        if key > 0 {
            let ss = (self.index.time(key) - self.index.start_time()).max(0.0);
            cmd.args(["-noaccurate_seek", "-ss", &format!("{ss:.6}")]);
        }
        let scale = match self.scale_flags {
            Some(flags) => format!(
                "scale={}:{}:flags={flags}",
                self.info.width, self.info.height
            ),
            None => format!("scale={}:{}", self.info.width, self.info.height),
        };
        cmd.arg("-i")
            .arg(file_url(&self.path)?)
            .args(["-map", "0:v:0", "-an", "-sn", "-dn"])
            // One output frame per decoded frame: no duplication or dropping.
            .args(["-vsync", "passthrough"])
            // Frames from `i`'s time on; the forced (upright, probed) size
            // gives every frame exactly the bytes we expect.
            .args(["-vf", &format!("select='gte(t\\,{lo:.6})',{scale}")])
            .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"]);
        let timeout = self.limits.ffmpeg_timeout.max(STREAM_TIMEOUT_FLOOR);
        let timeout = if self.limits.ffmpeg_timeout < Duration::from_secs(1) {
            // Tests use tiny limits to check that timeouts apply at all.
            self.limits.ffmpeg_timeout
        } else {
            timeout
        };
        let run = spawn(cmd, timeout, false)?;
        self.stream = Some(Stream { run, next: i });
        Ok(())
    }

    /// Read the stream's next frame into `buf`; `false` at end of stream.
    fn read_next(stream: &mut Stream, buf: &mut [u8]) -> Result<bool, CoreError> {
        let Some(out) = stream.run.stdout.as_mut() else {
            return Ok(false);
        };
        let n = read_full(out, buf)?;
        if n == buf.len() {
            stream.next += 1;
            Ok(true)
        } else {
            Ok(false)
        }
    }

    /// Why a stream ended early: ffmpeg's message, a timeout, or truncation.
    fn ended(&mut self, i: u64) -> CoreError {
        let Some(stream) = self.stream.take() else {
            return CoreError::Corrupt(format!("frame {i} did not decode"));
        };
        match stream.run.wait() {
            Err(e) => e,
            Ok(done) => CoreError::Corrupt(format!(
                "frame {i} of {} did not decode: {}",
                self.info.frame_count,
                ffmpeg_message(&done.stderr, "the decoder stopped early")
            )),
        }
    }

    fn read_frame(&mut self, i: u64) -> Result<Vec<u8>, CoreError> {
        let reuse = self
            .stream
            .as_ref()
            .is_some_and(|s| self.index.continue_to(s.next, i));
        if !reuse {
            self.start(i)?;
        }
        let mut buf = vec![0u8; self.frame_bytes];
        if self.scratch.len() != self.frame_bytes {
            self.scratch = vec![0u8; self.frame_bytes];
        }
        loop {
            let Some(stream) = self.stream.as_mut() else {
                return Err(self.ended(i));
            };
            if stream.next == i {
                if Self::read_next(stream, &mut buf)? {
                    return Ok(buf);
                }
                return Err(self.ended(i));
            }
            let mut scratch = std::mem::take(&mut self.scratch);
            let ok = Self::read_next(stream, &mut scratch)?;
            self.scratch = scratch;
            if !ok {
                return Err(self.ended(i));
            }
        }
    }
}

impl FrameSource for FfmpegSource {
    fn info(&self) -> &VideoInfo {
        &self.info
    }

    fn frame(&mut self, index: u64) -> Result<Frame, CoreError> {
        super::check_index(index, &self.info)?;
        let buf = match self.read_frame(index) {
            // A stream that ran into its wall-clock limit while delivering
            // is restarted once where it stopped.
            Err(CoreError::Timeout(_)) if self.limits.ffmpeg_timeout >= Duration::from_secs(1) => {
                self.stream = None;
                self.read_frame(index)?
            }
            other => other?,
        };
        Frame::from_raw(self.info.width, self.info.height, buf)
            .ok_or_else(|| CoreError::Corrupt("decoded frame size".into()))
    }

    fn resized_source(&self, width: u32, height: u32) -> Option<Box<dyn FrameSource>> {
        self.resized(width, height)
            .ok()
            .map(|s| Box::new(s) as Box<dyn FrameSource>)
    }

    fn sequential_reads_preferred(&self) -> bool {
        true
    }
}

/// Fill `buf` unless the stream ends first; returns the bytes read.
fn read_full(r: &mut impl std::io::Read, buf: &mut [u8]) -> Result<usize, CoreError> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e.into()),
        }
    }
    Ok(n)
}
