//! Pictures of a registration: a mosaic preview (frames warped into the
//! reference plane, nearest frame centre wins) and a drawing of frame
//! outlines and topology links on the mosaic (§4.3.2, Figs. 4.12–4.14).

use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use vsynth_core::homography::apply;
use vsynth_core::progress::{checkpoint, Progress};
use vsynth_core::video::FrameSource;
use vsynth_core::Frame;

use super::{EdgeKind, Registration};
use crate::PanoramaError;

/// Mosaic pixel → preview pixel scale so the preview is at most `max_width` wide.
fn preview_scale(reg: &Registration, max_width: u32) -> f64 {
    (max_width.max(16) as f64 / reg.bounds.width as f64).min(1.0)
}

fn preview_from_frame(reg: &Registration, i: usize, s: f64) -> Option<Matrix3<f64>> {
    let sm = Matrix3::new(s, 0.0, 0.0, 0.0, s, 0.0, 0.0, 0.0, 1.0);
    Some(sm * reg.mosaic_from_frame(i)?)
}

/// Warp (at most 60, evenly spaced) registered frames into a preview of the
/// mosaic at most `max_width` pixels wide; each pixel takes the frame whose
/// centre is nearest in the mosaic.
pub fn render_mosaic_preview(
    source: &mut dyn FrameSource,
    reg: &Registration,
    max_width: u32,
    progress: &dyn Progress,
) -> Result<Frame, PanoramaError> {
    let s = preview_scale(reg, max_width);
    let pw = ((reg.bounds.width as f64 * s).ceil() as u32).max(1);
    let ph = ((reg.bounds.height as f64 * s).ceil() as u32).max(1);
    let linked: Vec<usize> = (0..reg.homographies.len())
        .filter(|&i| reg.homographies[i].is_some())
        .collect();
    let step = linked.len().div_ceil(60).max(1);
    let chosen: Vec<usize> = linked.iter().copied().step_by(step).collect();
    let (fw, fh) = (reg.frame_size.0 as f64, reg.frame_size.1 as f64);
    let mut best = vec![f64::INFINITY; (pw * ph) as usize];
    let mut out = vec![0u8; (pw * ph * 3) as usize];
    for (k, &i) in chosen.iter().enumerate() {
        checkpoint(progress)?;
        progress.report("mosaic preview", k as f64 / chosen.len() as f64, "");
        let Some(m) = preview_from_frame(reg, i, s) else {
            continue;
        };
        let Some(inv) = m.try_inverse() else { continue };
        let frame = source.frame(i as u64)?;
        let c = apply(&m, reg.lens.undistort([(fw - 1.0) / 2.0, (fh - 1.0) / 2.0]));
        out.par_chunks_mut(pw as usize * 3)
            .zip(best.par_chunks_mut(pw as usize))
            .enumerate()
            .for_each(|(y, (row, brow))| {
                for x in 0..pw as usize {
                    let d = (x as f64 - c[0]).powi(2) + (y as f64 - c[1]).powi(2);
                    if d >= brow[x] {
                        continue;
                    }
                    let v = inv * Vector3::new(x as f64, y as f64, 1.0);
                    if v.z <= 0.0 {
                        continue;
                    }
                    // Undistorted frame pixel → delivered pixel through the lens.
                    let Some([sx, sy]) = reg.lens.distort([v.x / v.z, v.y / v.z]) else {
                        continue;
                    };
                    if sx < 0.0 || sy < 0.0 || sx > fw - 1.0 || sy > fh - 1.0 {
                        continue;
                    }
                    let p = frame.get_pixel(sx.round() as u32, sy.round() as u32);
                    row[3 * x..3 * x + 3].copy_from_slice(&p.0);
                    brow[x] = d;
                }
            });
    }
    Frame::from_raw(pw, ph, out)
        .ok_or_else(|| PanoramaError::invalid("preview", "a valid size", format!("{pw}x{ph}")))
}

/// Frame outlines (reference in red, others grey, every `n/40`-th drawn) and
/// links between footprint centres (sequential blue, re-linked green) on
/// `background` (e.g. a [`render_mosaic_preview`] of the same `max_width`)
/// or on black.
pub fn render_topology(reg: &Registration, background: Option<&Frame>, max_width: u32) -> Frame {
    let s = preview_scale(reg, max_width);
    let pw = ((reg.bounds.width as f64 * s).ceil() as u32).max(1);
    let ph = ((reg.bounds.height as f64 * s).ceil() as u32).max(1);
    let mut img = match background {
        Some(b) if b.dimensions() == (pw, ph) => {
            // Dim the background so the drawing stands out.
            let mut d = b.clone();
            d.pixels_mut().for_each(|p| p.0 = p.0.map(|v| v / 2));
            d
        }
        _ => Frame::new(pw, ph),
    };
    let (fw, fh) = (reg.frame_size.0 as f64, reg.frame_size.1 as f64);
    // Frame outlines through the lens (curved sides when there is one).
    let corners: Vec<[f64; 2]> = reg
        .lens
        .border_points(fw, fh, 8)
        .into_iter()
        .map(|p| reg.lens.undistort(p))
        .collect();
    let centre = |i: usize| {
        preview_from_frame(reg, i, s).map(|m| apply(&m, [(fw - 1.0) / 2.0, (fh - 1.0) / 2.0]))
    };
    let n = reg.homographies.len();
    let step = n.div_ceil(40).max(1);
    for i in (0..n).step_by(step).chain(std::iter::once(reg.reference)) {
        let Some(m) = preview_from_frame(reg, i, s) else {
            continue;
        };
        let q: Vec<[f64; 2]> = corners.iter().map(|&c| apply(&m, c)).collect();
        let color = if i == reg.reference {
            [255, 40, 40]
        } else {
            [150, 150, 150]
        };
        // `border_points` interleaves the four sides: point k of a side is followed by point k + 4.
        let sides = q.len() / 4;
        for side in 0..4 {
            for k in 0..sides {
                let a = q[4 * k + side];
                let b = if k + 1 < sides {
                    q[4 * (k + 1) + side]
                } else {
                    q[(side + 1) % 4]
                };
                vsynth_core::draw::line(&mut img, a, b, color);
            }
        }
    }
    for e in &reg.edges {
        if let (Some(a), Some(b)) = (centre(e.from), centre(e.to)) {
            let color = match e.kind {
                EdgeKind::Sequential => [60, 120, 255],
                EdgeKind::Relinked => [40, 230, 60],
            };
            vsynth_core::draw::line(&mut img, a, b, color);
        }
    }
    img
}

/// PNG bytes of a frame.
pub fn encode_png(frame: &Frame) -> Result<Vec<u8>, PanoramaError> {
    vsynth_core::png::encode(frame)
        .map_err(|e| PanoramaError::invalid("png", "an encodable image", e))
}
