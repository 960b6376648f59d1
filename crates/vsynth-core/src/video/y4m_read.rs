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
use rayon::prelude::*;

use super::yuv::decode_row;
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
        self.frame_rows(index, 0, self.info.height)
    }

    /// Reads only the luma and chroma rows the band needs.
    fn frame_rows(&mut self, index: u64, y0: u32, rows: u32) -> Result<Frame, CoreError> {
        if index >= self.info.frame_count {
            return Err(CoreError::FrameOutOfRange {
                index,
                count: self.info.frame_count,
            });
        }
        let (w, h) = (u64::from(self.info.width), u64::from(self.info.height));
        let y1 = match y0.checked_add(rows) {
            Some(e) if rows > 0 && u64::from(e) <= h => u64::from(e),
            _ => {
                return Err(CoreError::invalid(
                    "rows",
                    format!("a non-empty range within 0..{h}"),
                    format!("{y0}+{rows}"),
                ))
            }
        };
        let y0 = u64::from(y0);
        let off = self.payload_offset(index)?;
        let (cw, ch) = chroma_dims(w, h, self.chroma);
        let (cy0, cy1) = match self.chroma {
            Chroma::C420 => (y0 / 2, y1.div_ceil(2)),
            Chroma::Mono => (0, 0),
            _ => (y0, y1),
        };
        let luma = (y1 - y0) * w;
        let chroma = (cy1 - cy0) * cw;
        self.buf
            .resize(to_usize(luma + 2 * chroma, "frame bytes")?, 0);
        let (lbuf, cbuf) = self.buf.split_at_mut(luma as usize);
        let (ubuf, vbuf) = cbuf.split_at_mut(chroma as usize);
        let reads = [
            (off + y0 * w, lbuf),
            (off + w * h + cy0 * cw, ubuf),
            (off + w * h + cw * ch + cy0 * cw, vbuf),
        ];
        for (pos, dst) in reads {
            if dst.is_empty() {
                continue;
            }
            self.file.seek(SeekFrom::Start(pos))?;
            self.file.read_exact(dst).map_err(|e| {
                if e.kind() == std::io::ErrorKind::UnexpectedEof {
                    CoreError::Corrupt(format!("truncated: frame {index} is incomplete"))
                } else {
                    CoreError::Io(e)
                }
            })?;
        }
        let (lbuf, cbuf) = self.buf.split_at(luma as usize);
        let (ubuf, vbuf) = cbuf.split_at(chroma as usize);
        let band = Band {
            luma: lbuf,
            u: ubuf,
            v: vbuf,
            width: w as usize,
            chroma_width: cw as usize,
            y0: y0 as usize,
            chroma_y0: cy0 as usize,
            rows: (y1 - y0) as usize,
        };
        Ok(convert(&band, self.chroma))
    }

    fn cheap_row_reads(&self) -> bool {
        true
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
        // Split after the first character (not byte: the header may hold UTF-8).
        let mut chars = p.chars();
        let tag = chars.next().unwrap_or(' ');
        let val = chars.as_str();
        match tag {
            'W' => width = Some(parse_dim(val, "width")?),
            'H' => height = Some(parse_dim(val, "height")?),
            'F' => fps = Some(parse_ratio(val)?),
            'C' => chroma = parse_chroma(val)?,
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

/// Rows of the three planes covering one band of a frame.
struct Band<'a> {
    luma: &'a [u8],
    u: &'a [u8],
    v: &'a [u8],
    width: usize,
    chroma_width: usize,
    /// First image row of the band, and the first chroma row read for it.
    y0: usize,
    chroma_y0: usize,
    rows: usize,
}

/// Planar Y'CbCr rows to interleaved RGB, rows in parallel.
fn convert(b: &Band<'_>, chroma: Chroma) -> Frame {
    let (w, cw) = (b.width, b.chroma_width);
    let mut out = vec![0u8; w * b.rows * 3];
    let step = match chroma {
        Chroma::C420 | Chroma::C422 => 2,
        _ => 1,
    };
    out.par_chunks_mut(w * 3).enumerate().for_each(|(r, row)| {
        let yrow = &b.luma[r * w..(r + 1) * w];
        let y = b.y0 + r;
        let crow = match chroma {
            Chroma::C420 => y / 2 - b.chroma_y0,
            _ => y - b.chroma_y0,
        };
        let (us, vs): (&[u8], &[u8]) = match chroma {
            Chroma::Mono => (&[], &[]),
            _ => (&b.u[crow * cw..][..cw], &b.v[crow * cw..][..cw]),
        };
        decode_row(yrow, us, vs, step, row);
    });
    // The buffer has exactly width * rows * 3 bytes, so this cannot fail.
    let (w32, r32) = (w as u32, b.rows as u32);
    Frame::from_raw(w32, r32, out).unwrap_or_else(|| Frame::new(w32, r32))
}
