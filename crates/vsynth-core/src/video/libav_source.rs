//! Frames of a video decoded in-process by FFmpeg's libraries (libavformat,
//! libavcodec, libswscale through the `ffmpeg-next` crate; feature `libav`).
//!
//! The same access pattern as [`super::ffmpeg_source`]: the [`FrameIndex`]
//! names every decodable frame's time and the keyframes; a read of frame `i`
//! seeks the demuxer to the keyframe before it and decodes forward, matching
//! frames by their timestamps, and an open decoder keeps serving forward
//! reads. In-process decoding saves the start of an `ffmpeg` process per
//! seek (about 120 ms with Debian's ffmpeg, which links 215 libraries), so a
//! random frame costs the decoding of its group of pictures and nothing else.
//!
//! Inputs are opened as `file:` URLs with the same protocol and demuxer
//! whitelists as the subprocesses. Streams with a display rotation are left
//! to the subprocess source, which applies it.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Once};
use std::time::Instant;

use ffmpeg_next as ff;

use super::ffmpeg::{file_url, FORMAT_WHITELIST};
use super::index::FrameIndex;
use super::limits::{rgb_frame_bytes, to_usize};
use super::{FrameSource, MediaLimits, VideoInfo};
use crate::{CoreError, Frame};

fn av_error(what: &str, e: ff::Error) -> CoreError {
    CoreError::Corrupt(format!("{what}: {e}"))
}

fn init() -> Result<(), CoreError> {
    static INIT: Once = Once::new();
    let mut r = Ok(());
    INIT.call_once(|| {
        r = ff::init().map_err(|e| av_error("initialising libav", e));
        ff::util::log::set_level(ff::util::log::Level::Fatal);
    });
    r
}

pub(crate) struct LibavSource {
    path: PathBuf,
    info: VideoInfo,
    index: Arc<FrameIndex>,
    limits: MediaLimits,
    input: ff::format::context::Input,
    stream: usize,
    /// Seconds per timestamp tick of the video stream.
    tick: f64,
    decoder: ff::decoder::Video,
    scaler: Option<Scaler>,
    area: bool,
    /// Time and index of the last frame delivered since the last seek.
    last: Option<(f64, u64)>,
    /// Time of the last frame decoded (delivered or skipped).
    decoded_time: Option<f64>,
    eof_sent: bool,
    /// What the decoder currently discards.
    discard: ff::Discard,
    /// Whether non-reference frames before a target may be skipped: codecs
    /// with one picture per packet (H.264, HEVC), and not on a retry.
    skip_nonref: bool,
    codec_skips: bool,
    frame_bytes: usize,
}

impl LibavSource {
    /// Open `path` for decoding; `Ok(None)` when this stream is better left
    /// to the subprocess source (a display rotation).
    pub(crate) fn open(
        path: &Path,
        info: VideoInfo,
        index: Arc<FrameIndex>,
        limits: &MediaLimits,
    ) -> Result<Option<Self>, CoreError> {
        init()?;
        let url = file_url(path)?;
        let mut opts = ff::Dictionary::new();
        opts.set("protocol_whitelist", "file");
        opts.set("format_whitelist", FORMAT_WHITELIST);
        let input = ff::format::input_with_dictionary(&PathBuf::from(url), opts)
            .map_err(|e| av_error("opening the video", e))?;
        let st = input
            .streams()
            .best(ff::media::Type::Video)
            .ok_or_else(|| CoreError::Unsupported("the file has no video stream".into()))?;
        if rotated(&st) {
            return Ok(None);
        }
        let stream = st.index();
        let tb = st.time_base();
        let tick = f64::from(tb.numerator()) / f64::from(tb.denominator().max(1));
        let mut ctx = ff::codec::context::Context::from_parameters(st.parameters())
            .map_err(|e| av_error("reading the codec parameters", e))?;
        ctx.set_threading(ff::threading::Config {
            kind: ff::threading::Type::Frame,
            count: 0,
            ..Default::default()
        });
        let decoder = ctx
            .decoder()
            .video()
            .map_err(|e| av_error("opening the decoder", e))?;
        let codec_skips = matches!(decoder.id(), ff::codec::Id::H264 | ff::codec::Id::HEVC);
        let frame_bytes = to_usize(rgb_frame_bytes(info.width, info.height)?, "frame bytes")?;
        Ok(Some(Self {
            path: path.to_path_buf(),
            info,
            index,
            limits: limits.clone(),
            input,
            stream,
            tick,
            decoder,
            scaler: None,
            area: false,
            last: None,
            decoded_time: None,
            eof_sent: false,
            discard: ff::Discard::Default,
            skip_nonref: codec_skips,
            codec_skips,
            frame_bytes,
        }))
    }

    /// The same video with frames scaled to `width`×`height` (area averaging).
    pub(crate) fn resized(&self, width: u32, height: u32) -> Result<Option<Self>, CoreError> {
        let info = VideoInfo {
            width,
            height,
            ..self.info.clone()
        };
        let mut s = Self::open(&self.path, info, self.index.clone(), &self.limits)?;
        if let Some(s) = s.as_mut() {
            s.area = true;
        }
        Ok(s)
    }

    fn seek_before(&mut self, i: u64) -> Result<(), CoreError> {
        let key = self.index.key_before(i);
        // The keyframe's own time (plus a microsecond against rounding):
        // the demuxer lands on the last keyframe at or before it.
        let ts = (self.index.time(key) * 1e6).round() as i64 + 1;
        self.input
            .seek(ts, ..ts)
            .map_err(|e| av_error("seeking", e))?;
        self.decoder.flush();
        self.last = None;
        self.decoded_time = None;
        self.eof_sent = false;
        Ok(())
    }

    /// The next decoded picture, or None at the end of the stream. Packets
    /// that are shown before `skip_before` (seconds) are decoded with
    /// non-reference frames discarded: nothing else refers to those, and
    /// they are not wanted, so a frame deep in a long group of pictures
    /// costs only its reference chain.
    fn decode_next(
        &mut self,
        out: &mut ff::frame::Video,
        skip_before: f64,
    ) -> Result<bool, CoreError> {
        loop {
            match self.decoder.receive_frame(out) {
                Ok(()) => return Ok(true),
                Err(ff::Error::Eof) => return Ok(false),
                Err(ff::Error::Other { errno }) if errno == ff::util::error::EAGAIN => {}
                Err(e) => return Err(av_error("decoding", e)),
            }
            if self.eof_sent {
                return Ok(false);
            }
            let mut packet = ff::Packet::empty();
            match packet.read(&mut self.input) {
                Ok(()) => {
                    if packet.stream() != self.stream {
                        continue;
                    }
                    let early = self.skip_nonref
                        && packet
                            .pts()
                            .is_some_and(|p| (p as f64) * self.tick < skip_before);
                    let discard = if early {
                        ff::Discard::NonReference
                    } else {
                        ff::Discard::Default
                    };
                    if discard != self.discard {
                        self.decoder.skip_frame(discard);
                        self.discard = discard;
                    }
                    // A damaged packet is skipped; the frames it held are
                    // reported missing by the timestamp match below.
                    let _ = self.decoder.send_packet(&packet);
                }
                Err(ff::Error::Eof) => {
                    self.eof_sent = true;
                    // Frames still held by the decoder are decoded now.
                    self.decoder.skip_frame(ff::Discard::Default);
                    self.discard = ff::Discard::Default;
                    let _ = self.decoder.send_eof();
                }
                Err(e) => return Err(av_error("reading the container", e)),
            }
        }
    }

    fn convert_rgb(&mut self, frame: &ff::frame::Video) -> Result<Vec<u8>, CoreError> {
        let (w, h) = (self.info.width, self.info.height);
        let flags = if self.area {
            ff::software::scaling::Flags::AREA
        } else {
            ff::software::scaling::Flags::BICUBIC
        };
        let stale = self.scaler.as_ref().is_none_or(|Scaler(s)| {
            s.input().width != frame.width()
                || s.input().height != frame.height()
                || s.input().format != frame.format()
        });
        if stale {
            self.scaler = Some(Scaler(
                ff::software::scaling::Context::get(
                    frame.format(),
                    frame.width(),
                    frame.height(),
                    ff::format::Pixel::RGB24,
                    w,
                    h,
                    flags,
                )
                .map_err(|e| av_error("converting to RGB", e))?,
            ));
        }
        let mut rgb = ff::frame::Video::empty();
        if let Some(Scaler(s)) = self.scaler.as_mut() {
            s.run(frame, &mut rgb)
                .map_err(|e| av_error("converting to RGB", e))?;
        }
        let row = w as usize * 3;
        let stride = rgb.stride(0);
        let data = rgb.data(0);
        let mut out = Vec::with_capacity(self.frame_bytes);
        for y in 0..h as usize {
            let start = y * stride;
            out.extend_from_slice(data.get(start..start + row).ok_or_else(|| {
                CoreError::Corrupt("converted frame is smaller than expected".into())
            })?);
        }
        Ok(out)
    }

    fn read_frame(&mut self, i: u64, may_reuse: bool) -> Result<Vec<u8>, CoreError> {
        let reuse = may_reuse
            && self
                .last
                .is_some_and(|(_, l)| self.index.continue_to(l + 1, i));
        if !reuse {
            self.seek_before(i)?;
        }
        let want = self.index.time(i);
        let tol = self.index.half_gap(i);
        let deadline = Instant::now() + self.limits.ffmpeg_timeout;
        let mut frame = ff::frame::Video::empty();
        loop {
            if Instant::now() > deadline {
                return Err(CoreError::Timeout(self.limits.ffmpeg_timeout));
            }
            if !self.decode_next(&mut frame, want - tol)? {
                return Err(CoreError::Corrupt(format!(
                    "frame {i} of {} did not decode (the stream ended first)",
                    self.info.frame_count
                )));
            }
            let t = match frame.timestamp() {
                Some(ts) => ts as f64 * self.tick,
                // No timestamp (a B-frame flushed at the end of an AVI): one
                // frame interval after its predecessor, as in the index.
                None => self.decoded_time.map_or(0.0, |p| p + 1.0 / self.info.fps),
            };
            self.decoded_time = Some(t);
            if t < want - tol {
                continue;
            }
            if t > want + tol {
                return Err(CoreError::Corrupt(format!(
                    "frame {i} (at {want:.3} s) did not decode; the next picture is at {t:.3} s"
                )));
            }
            let rgb = self.convert_rgb(&frame)?;
            self.last = Some((t, i));
            return Ok(rgb);
        }
    }
}

/// A libswscale context owned by one source.
struct Scaler(ff::software::scaling::Context);

// SAFETY: an SwsContext has no thread affinity; it must only not be used from
// two threads at once, and the owning source is used by one thread at a time
// (`&mut self`), so moving it to another thread is sound.
#[allow(unsafe_code)]
unsafe impl Send for Scaler {}

/// True when the stream carries a display matrix that turns or flips the
/// picture (ffmpeg's command line applies it; we leave such streams to it).
fn rotated(st: &ff::format::stream::Stream) -> bool {
    st.side_data().any(|sd| {
        if sd.kind() != ff::codec::packet::side_data::Type::DisplayMatrix {
            return false;
        }
        let d = sd.data();
        let at = |k: usize| {
            d.get(4 * k..4 * k + 4)
                .and_then(|b| b.try_into().ok())
                .map_or(0, i32::from_le_bytes)
        };
        // Identity: a = d = 1.0 (16.16 fixed point), b = c = 0.
        !(at(0) > 0 && at(1) == 0 && at(3) == 0 && at(4) > 0)
    })
}

impl FrameSource for LibavSource {
    fn info(&self) -> &VideoInfo {
        &self.info
    }

    fn frame(&mut self, index: u64) -> Result<Frame, CoreError> {
        super::check_index(index, &self.info)?;
        let buf = match self.read_frame(index, true) {
            Ok(b) => b,
            // One retry from a fresh seek, decoding every frame (a decoder
            // left in a bad state by damaged data, an unexpected position).
            Err(CoreError::Corrupt(_)) => {
                self.skip_nonref = false;
                let r = self.read_frame(index, false);
                self.skip_nonref = self.codec_skips;
                r?
            }
            Err(e) => return Err(e),
        };
        Frame::from_raw(self.info.width, self.info.height, buf)
            .ok_or_else(|| CoreError::Corrupt("decoded frame size".into()))
    }

    fn resized_source(&self, width: u32, height: u32) -> Option<Box<dyn FrameSource>> {
        self.resized(width, height)
            .ok()
            .flatten()
            .map(|s| Box::new(s) as Box<dyn FrameSource>)
    }

    fn sequential_reads_preferred(&self) -> bool {
        true
    }
}
