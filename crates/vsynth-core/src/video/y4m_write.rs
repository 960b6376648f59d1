//! Native YUV4MPEG2 writer.
//!
//! Colour is BT.601 limited range (what ffmpeg assumes for Y4M). 4:2:0 is
//! written as `C420jpeg` (chroma centred in each 2×2 block, computed from
//! the block's mean RGB and rounded to nearest); odd sizes average the
//! pixels that exist. 4:4:4 keeps full chroma, and re-encoding frames that
//! were decoded from Y4M reproduces them exactly. The header always carries
//! `F` (frame rate as a rational), `Ip` and `A1:1`.

use std::io::{BufWriter, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};

use rayon::prelude::*;

use super::yuv::{rgb_sum_to_uv, rgb_to_y};
use super::FrameSink;
use crate::{CoreError, Frame};

/// Chroma layout written by the Y4M writer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Y4mChroma {
    /// 4:2:0, chroma centred (`C420jpeg`): a quarter of the chroma data.
    #[default]
    C420jpeg,
    /// Full-resolution chroma (`C444`).
    C444,
}

/// Streams frames into a temporary file renamed into place on finish.
pub(crate) struct Y4mWriter {
    out: BufWriter<tempfile::NamedTempFile>,
    path: std::path::PathBuf,
    width: u32,
    height: u32,
    chroma: Y4mChroma,
    planes: Vec<u8>,
}

impl Y4mWriter {
    pub(crate) fn create(
        path: &Path,
        width: u32,
        height: u32,
        fps: f64,
        chroma: Y4mChroma,
    ) -> Result<Self, CoreError> {
        let tmp = temp_beside(path)?;
        let mut out = BufWriter::with_capacity(1 << 20, tmp);
        let (n, d) = fps_ratio(fps);
        let c = match chroma {
            Y4mChroma::C420jpeg => "C420jpeg",
            Y4mChroma::C444 => "C444",
        };
        writeln!(out, "YUV4MPEG2 W{width} H{height} F{n}:{d} Ip A1:1 {c}")?;
        Ok(Self {
            out,
            path: path.to_path_buf(),
            width,
            height,
            chroma,
            planes: Vec::new(),
        })
    }
}

impl FrameSink for Y4mWriter {
    fn push(&mut self, frame: &Frame) -> Result<(), CoreError> {
        if frame.dimensions() != (self.width, self.height) {
            return Err(CoreError::invalid(
                "frame",
                format!("{}x{}", self.width, self.height),
                format!("{}x{}", frame.width(), frame.height()),
            ));
        }
        encode_planes(frame, self.chroma, &mut self.planes);
        self.out.write_all(b"FRAME\n")?;
        self.out.write_all(&self.planes)?;
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<(), CoreError> {
        let tmp = self
            .out
            .into_inner()
            .map_err(|e| CoreError::Io(e.into_error()))?;
        tmp.as_file().sync_data()?;
        tmp.persist(&self.path)
            .map_err(|e| CoreError::Io(e.error))?;
        Ok(())
    }
}

/// A temporary file in the destination's directory (so the final rename is atomic).
pub(crate) fn temp_beside(path: &Path) -> Result<tempfile::NamedTempFile, CoreError> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    Ok(tempfile::Builder::new()
        .prefix(".vsynth-write-")
        .tempfile_in(dir)?)
}

/// A rational `n:d` for `fps`: NTSC rates as `/1001`, else millihertz reduced.
pub(crate) fn fps_ratio(fps: f64) -> (u64, u64) {
    let ntsc = fps * 1.001;
    if (fps - fps.round()).abs() < 1e-6 {
        ((fps.round() as u64).max(1), 1)
    } else if (ntsc - ntsc.round()).abs() < 1e-3 {
        (ntsc.round() as u64 * 1000, 1001)
    } else {
        let n = ((fps * 1000.0).round() as u64).max(1);
        let g = gcd(n, 1000);
        (n / g, 1000 / g)
    }
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// RGB frame to planar Y'CbCr in `out` (resized to fit), rows in parallel.
fn encode_planes(frame: &Frame, chroma: Y4mChroma, out: &mut Vec<u8>) {
    let (w, h) = (frame.width() as usize, frame.height() as usize);
    let px = frame.as_raw();
    let (cw, ch) = match chroma {
        Y4mChroma::C444 => (w, h),
        Y4mChroma::C420jpeg => (w.div_ceil(2), h.div_ceil(2)),
    };
    out.resize(w * h + 2 * cw * ch, 0);
    let (yp, cp) = out.split_at_mut(w * h);
    let (up, vp) = cp.split_at_mut(cw * ch);
    yp.par_chunks_mut(w)
        .zip(px.par_chunks(w * 3))
        .for_each(|(yrow, src)| {
            for (y, p) in yrow.iter_mut().zip(src.chunks_exact(3)) {
                *y = rgb_to_y(p[0], p[1], p[2]);
            }
        });
    let step = if chroma == Y4mChroma::C444 { 1 } else { 2 };
    up.par_chunks_mut(cw)
        .zip(vp.par_chunks_mut(cw))
        .enumerate()
        .for_each(|(cy, (urow, vrow))| {
            let rows = (cy * step)..(cy * step + step).min(h);
            for (cx, (u, v)) in urow.iter_mut().zip(vrow.iter_mut()).enumerate() {
                let cols = (cx * step)..(cx * step + step).min(w);
                let mut sum = [0u32; 3];
                let mut n = 0u32;
                for y in rows.clone() {
                    for x in cols.clone() {
                        let i = (y * w + x) * 3;
                        sum[0] += u32::from(px[i]);
                        sum[1] += u32::from(px[i + 1]);
                        sum[2] += u32::from(px[i + 2]);
                        n += 1;
                    }
                }
                (*u, *v) = rgb_sum_to_uv(sum[0], sum[1], sum[2], n);
            }
        });
}
