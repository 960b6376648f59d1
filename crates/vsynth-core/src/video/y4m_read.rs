//! Native YUV4MPEG2 reader with random access.
//!
//! Frames are located by arithmetic: every frame header is assumed to have
//! the length of the first one (true for every writer we know, which emits
//! a bare `FRAME\n`), so frame `i` starts at `first + i * stride`. When the
//! data length is not a whole number of strides, or a computed offset does
//! not hold a `FRAME` marker, the reader falls back to scanning the frame
//! headers once (seeking over the payloads) to build an exact index.
//!
//! A truncated last frame makes the whole file [`CoreError::Corrupt`]: a
//! partial upload should be reported, not silently shortened.
//!
//! Supported: 8-bit `C420jpeg`, `C420`, `C420paldv`, `C420mpeg2` (chroma
//! siting is ignored: chroma is replicated over its 2×2 block), `C422`,
//! `C444` and `Cmono`. Interlacing flags are ignored (frames are decoded as
//! progressive pictures).

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use super::limits::{check_frames, check_size, to_usize};
use super::yuv::yuv_to_rgb;
use super::{FrameSource, MediaLimits, VideoInfo};
use crate::{CoreError, Frame};

/// Longest stream header we accept (real ones are ~60 bytes).
const MAX_HEADER: u64 = 4096;
/// Longest frame header we accept.
const MAX_FRAME_HEADER: u64 = 1024;

/// Chroma layouts of 8-bit Y4M.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Chroma {
    C420,
    C422,
    C444,
    Mono,
}

/// Parsed stream header.
#[derive(Debug, Clone)]
struct Header {
    width: u32,
    height: u32,
    fps: f64,
    chroma: Chroma,
    /// Length of the header line including its newline.
    len: u64,
}

/// Random access reader over one Y4M file.
pub(crate) struct Y4mSource {
    file: File,
    info: VideoInfo,
    chroma: Chroma,
    payload: u64,
    /// Offset of frame 0's `FRAME` marker.
    first: u64,
    /// Constant distance between frames, when the file layout allows it.
    stride: Option<u64>,
    /// Exact payload offsets, built by a header scan when `stride` is unusable.
    index: Option<Vec<u64>>,
    file_len: u64,
    buf: Vec<u8>,
}

impl Y4mSource {
    pub(crate) fn open(path: &Path, limits: &MediaLimits) -> Result<Self, CoreError> {
        let mut file = File::open(path)?;
        let file_len = file.metadata()?.len();
        let header = parse_header(&read_line(&mut file, 0, MAX_HEADER, "stream header")?)?;
        check_size(header.width, header.height, limits)?;
        let payload = payload_bytes(header.width, header.height, header.chroma)?;
        let first = header.len;
        if first >= file_len {
            return Err(CoreError::NoFrames);
        }
        let frame_header_len = frame_header_len(&mut file, first)?;
        let stride = frame_header_len
            .checked_add(payload)
            .ok_or_else(|| CoreError::Corrupt("frame size overflows".into()))?;
        let data = file_len - first;
        let mut src = Self {
            file,
            info: VideoInfo {
                width: header.width,
                height: header.height,
                frame_count: 0,
                fps: header.fps,
                container: "y4m".into(),
                codec: None,
            },
            chroma: header.chroma,
            payload,
            first,
            stride: None,
            index: None,
            file_len,
            buf: Vec::new(),
        };
        if data % stride == 0 {
            let count = data / stride;
            check_frames(count, limits)?;
            src.stride = Some(stride);
            src.info.frame_count = count;
            // Cheap check that the constant-stride assumption holds at the end too.
            if frame_header_len_at(&mut src.file, first + (count - 1) * stride).is_err() {
                src.scan(limits)?;
            }
        } else {
            src.scan(limits)?;
        }
        Ok(src)
    }

    /// Walk every frame header (seeking over payloads) to index the file.
    fn scan(&mut self, limits: &MediaLimits) -> Result<(), CoreError> {
        let mut offsets = Vec::new();
        let mut pos = self.first;
        while pos < self.file_len {
            let n = offsets.len() as u64;
            check_frames(n + 1, limits)?;
            let hlen = frame_header_len_at(&mut self.file, pos)
                .map_err(|e| CoreError::Corrupt(format!("frame {n}: {e}")))?;
            let start = pos + hlen;
            let end = start
                .checked_add(self.payload)
                .ok_or_else(|| CoreError::Corrupt("frame offset overflows".into()))?;
            if end > self.file_len {
                return Err(CoreError::Corrupt(format!(
                    "truncated: frame {n} has {} of {} bytes",
                    self.file_len.saturating_sub(start),
                    self.payload
                )));
            }
            offsets.push(start);
            pos = end;
        }
        if offsets.is_empty() {
            return Err(CoreError::NoFrames);
        }
        self.info.frame_count = offsets.len() as u64;
        self.stride = None;
        self.index = Some(offsets);
        Ok(())
    }

    fn payload_offset(&mut self, index: u64) -> Result<u64, CoreError> {
        if let Some(idx) = &self.index {
            return usize::try_from(index)
                .ok()
                .and_then(|i| idx.get(i).copied())
                .ok_or(CoreError::FrameOutOfRange {
                    index,
                    count: self.info.frame_count,
                });
        }
        let stride = self.stride.unwrap_or(0);
        let pos = self.first + index * stride;
        match frame_header_len_at(&mut self.file, pos) {
            Ok(h) => Ok(pos + h),
            Err(_) => {
                // Variable-length frame headers: index exactly and retry.
                let limits = MediaLimits {
                    max_frames: u64::MAX,
                    ..MediaLimits::default()
                };
                self.scan(&limits)?;
                self.payload_offset(index)
            }
        }
    }
}

impl FrameSource for Y4mSource {
    fn info(&self) -> &VideoInfo {
        &self.info
    }

    fn frame(&mut self, index: u64) -> Result<Frame, CoreError> {
        if index >= self.info.frame_count {
            return Err(CoreError::FrameOutOfRange {
                index,
                count: self.info.frame_count,
            });
        }
        let off = self.payload_offset(index)?;
        self.buf.resize(to_usize(self.payload, "frame bytes")?, 0);
        self.file.seek(SeekFrom::Start(off))?;
        self.file.read_exact(&mut self.buf).map_err(|e| {
            if e.kind() == std::io::ErrorKind::UnexpectedEof {
                CoreError::Corrupt(format!("truncated: frame {index} is incomplete"))
            } else {
                CoreError::Io(e)
            }
        })?;
        Ok(convert(
            &self.buf,
            self.info.width,
            self.info.height,
            self.chroma,
        ))
    }
}

/// Read a `\n`-terminated line starting at `pos`, at most `max` bytes long.
fn read_line(file: &mut File, pos: u64, max: u64, what: &str) -> Result<Vec<u8>, CoreError> {
    file.seek(SeekFrom::Start(pos))?;
    let mut buf = Vec::new();
    file.by_ref().take(max).read_to_end(&mut buf)?;
    match buf.iter().position(|&b| b == b'\n') {
        Some(n) => {
            buf.truncate(n + 1);
            Ok(buf)
        }
        None => Err(CoreError::Corrupt(format!("{what} has no end of line"))),
    }
}

fn frame_header_len(file: &mut File, pos: u64) -> Result<u64, CoreError> {
    frame_header_len_at(file, pos).map_err(|e| CoreError::Corrupt(format!("frame 0: {e}")))
}

/// Length of the `FRAME...\n` header at `pos`, or why there is none.
fn frame_header_len_at(file: &mut File, pos: u64) -> Result<u64, String> {
    let line = read_line(file, pos, MAX_FRAME_HEADER, "frame header").map_err(|e| e.to_string())?;
    if line.starts_with(b"FRAME") && matches!(line.get(5), Some(b' ') | Some(b'\n')) {
        Ok(line.len() as u64)
    } else {
        Err("missing FRAME marker".into())
    }
}

fn parse_header(line: &[u8]) -> Result<Header, CoreError> {
    let text = std::str::from_utf8(line)
        .map_err(|_| CoreError::Corrupt("Y4M header is not ASCII".into()))?;
    let mut parts = text.trim_end_matches('\n').split(' ');
    if parts.next() != Some("YUV4MPEG2") {
        return Err(CoreError::Corrupt("missing YUV4MPEG2 signature".into()));
    }
    let (mut width, mut height, mut fps, mut chroma) = (None, None, None, Chroma::C420);
    for p in parts.filter(|p| !p.is_empty()) {
        let (tag, val) = p.split_at(1);
        match tag {
            "W" => width = Some(parse_dim(val, "width")?),
            "H" => height = Some(parse_dim(val, "height")?),
            "F" => fps = Some(parse_ratio(val)?),
            "C" => chroma = parse_chroma(val)?,
            // Interlacing, aspect and extensions do not change the decoded pixels.
            _ => {}
        }
    }
    let width = width.ok_or_else(|| CoreError::Corrupt("Y4M header has no W".into()))?;
    let height = height.ok_or_else(|| CoreError::Corrupt("Y4M header has no H".into()))?;
    Ok(Header {
        width,
        height,
        fps: fps.unwrap_or(25.0),
        chroma,
        len: line.len() as u64,
    })
}

fn parse_dim(val: &str, what: &str) -> Result<u32, CoreError> {
    val.parse::<u32>()
        .map_err(|_| CoreError::Corrupt(format!("Y4M {what} `{val}` is not a number")))
}

fn parse_ratio(val: &str) -> Result<f64, CoreError> {
    let bad = || CoreError::Corrupt(format!("Y4M frame rate `{val}` is not n:d"));
    let (n, d) = val.split_once(':').ok_or_else(bad)?;
    let n: u64 = n.parse().map_err(|_| bad())?;
    let d: u64 = d.parse().map_err(|_| bad())?;
    if n == 0 || d == 0 {
        return Err(bad());
    }
    Ok(n as f64 / d as f64)
}

fn parse_chroma(val: &str) -> Result<Chroma, CoreError> {
    Ok(match val {
        "420jpeg" | "420" | "420paldv" | "420mpeg2" => Chroma::C420,
        "422" => Chroma::C422,
        "444" => Chroma::C444,
        "mono" => Chroma::Mono,
        other => {
            return Err(CoreError::Unsupported(format!(
                "Y4M colour space C{other} (only 8-bit 420/422/444/mono are read natively)"
            )))
        }
    })
}

/// Payload bytes of one frame, with checked arithmetic on declared sizes.
fn payload_bytes(width: u32, height: u32, chroma: Chroma) -> Result<u64, CoreError> {
    let (w, h) = (u64::from(width), u64::from(height));
    let (cw, ch) = chroma_dims(w, h, chroma);
    let overflow = || CoreError::Corrupt(format!("frame size {width}x{height} overflows"));
    let luma = w.checked_mul(h).ok_or_else(overflow)?;
    let chroma = cw
        .checked_mul(ch)
        .and_then(|c| c.checked_mul(2))
        .ok_or_else(overflow)?;
    luma.checked_add(chroma).ok_or_else(overflow)
}

fn chroma_dims(w: u64, h: u64, chroma: Chroma) -> (u64, u64) {
    match chroma {
        Chroma::C420 => (w.div_ceil(2), h.div_ceil(2)),
        Chroma::C422 => (w.div_ceil(2), h),
        Chroma::C444 => (w, h),
        Chroma::Mono => (0, 0),
    }
}

/// Planar Y'CbCr payload to interleaved RGB.
fn convert(buf: &[u8], width: u32, height: u32, chroma: Chroma) -> Frame {
    let (w, h) = (width as usize, height as usize);
    let (cw, ch) = chroma_dims(w as u64, h as u64, chroma);
    let (cw, ch) = (cw as usize, ch as usize);
    let (yp, rest) = buf.split_at(w * h);
    let (up, vp) = rest.split_at(cw * ch);
    let mut out = vec![0u8; w * h * 3];
    for (y, row) in out.chunks_exact_mut(w * 3).enumerate() {
        let yrow = &yp[y * w..(y + 1) * w];
        let crow = match chroma {
            Chroma::C420 => y / 2,
            _ => y,
        };
        for (x, px) in row.chunks_exact_mut(3).enumerate() {
            let (u, v) = match chroma {
                Chroma::Mono => (128, 128),
                Chroma::C444 => (up[crow * cw + x], vp[crow * cw + x]),
                Chroma::C420 | Chroma::C422 => (up[crow * cw + x / 2], vp[crow * cw + x / 2]),
            };
            px.copy_from_slice(&yuv_to_rgb(yrow[x], u, v));
        }
    }
    // The buffer has exactly w*h*3 bytes, so this cannot fail.
    Frame::from_raw(width, height, out).unwrap_or_else(|| Frame::new(width, height))
}
