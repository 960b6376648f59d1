//! Gradient-domain compositing of chosen patches (thesis §4.3.6, Pérez et al. 2003).
//!
//! Every mosaic pixel takes its colour from one source frame (its nearest
//! node's label). The composite is re-integrated from the source gradients —
//! inside one source its own gradients, across a seam the mean of both
//! sources' gradients — with Dirichlet values on the border of the covered
//! area, so exposure differences between patches are spread smoothly instead
//! of showing as seams.

use super::mosaic::Mosaic;
use crate::error::PanoramaError;
use vsynth_core::geometry::BinaryMask;
use vsynth_core::poisson::{integrate_image, PoissonParams};
use vsynth_core::progress::{checkpoint, Progress};
use vsynth_core::Frame;

/// Resolve each pixel's source: the wanted frame if it sees the pixel, else
/// one of `fallbacks(pixel)`, else any frame that sees it.
pub(crate) fn resolve_sources(
    mosaic: &Mosaic,
    wanted: &dyn Fn(usize, usize) -> Option<usize>,
    fallbacks: &dyn Fn(usize, usize) -> Vec<usize>,
) -> Vec<Option<usize>> {
    let (w, h) = (mosaic.width, mosaic.height);
    let sees = |f: usize, x: usize, y: usize| {
        mosaic.frames[f]
            .as_ref()
            .is_some_and(|wf| wf.get(x, y).is_some())
    };
    let mut out = vec![None; w * h];
    for y in 0..h {
        for x in 0..w {
            let s = wanted(x, y)
                .filter(|&f| sees(f, x, y))
                .or_else(|| fallbacks(x, y).into_iter().find(|&f| sees(f, x, y)))
                .or_else(|| (0..mosaic.frames.len()).find(|&f| sees(f, x, y)));
            out[y * w + x] = s;
        }
    }
    out
}

/// Composite the per-pixel sources, optionally in the gradient domain.
pub(crate) fn composite_sources(
    mosaic: &Mosaic,
    sources: &[Option<usize>],
    gradient_domain: bool,
    poisson: &PoissonParams,
    progress: &dyn Progress,
) -> Result<(Frame, BinaryMask), PanoramaError> {
    let (w, h) = (mosaic.width, mosaic.height);
    let n = w * h;
    let px = |f: usize, x: usize, y: usize| mosaic.frames[f].as_ref().and_then(|wf| wf.get(x, y));
    let inside: Vec<bool> = sources.iter().map(|s| s.is_some()).collect();
    let mut planes = [vec![0f32; n], vec![0f32; n], vec![0f32; n]];
    for i in 0..n {
        if let Some(p) = sources[i].and_then(|f| px(f, i % w, i / w)) {
            for c in 0..3 {
                planes[c][i] = p[c] as f32;
            }
        }
    }
    if gradient_domain {
        checkpoint(progress)?;
        let mut fixed = vec![false; n];
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if !inside[i] {
                    continue;
                }
                let border = x == 0 || y == 0 || x + 1 == w || y + 1 == h;
                fixed[i] =
                    border || !inside[i - 1] || !inside[i + 1] || !inside[i - w] || !inside[i + w];
            }
        }
        // Guidance per channel: gx[i] = f(x+1) − f(x), gy[i] = f(y+1) − f(y).
        let guide = |c: usize, dx: usize, dy: usize| -> Vec<f32> {
            let mut g = vec![0f32; n];
            for y in 0..h - dy {
                for x in 0..w - dx {
                    let i = y * w + x;
                    let j = (y + dy) * w + (x + dx);
                    let (Some(sa), Some(sb)) = (sources[i], sources[j]) else {
                        continue;
                    };
                    let mut sum = 0f32;
                    let mut k = 0;
                    for s in [sa, sb] {
                        if let (Some(p), Some(q)) = (px(s, x, y), px(s, x + dx, y + dy)) {
                            sum += q[c] as f32 - p[c] as f32;
                            k += 1;
                        }
                        if sa == sb {
                            break;
                        }
                    }
                    g[i] = if k > 0 {
                        sum / k as f32
                    } else {
                        planes[c][j] - planes[c][i]
                    };
                }
            }
            g
        };
        let solved: Vec<Result<Vec<f32>, PanoramaError>> = {
            use rayon::prelude::*;
            (0..3)
                .into_par_iter()
                .map(|c| {
                    let gx = guide(c, 1, 0);
                    let gy = guide(c, 0, 1);
                    let sol = integrate_image(
                        w, h, &gx, &gy, &planes[c], &fixed, &inside, poisson, progress,
                    )?;
                    Ok(sol.values)
                })
                .collect()
        };
        for (c, s) in solved.into_iter().enumerate() {
            planes[c] = s?;
        }
    }
    let mut img = Frame::new(w as u32, h as u32);
    for (i, p) in img.pixels_mut().enumerate() {
        for (c, plane) in planes.iter().enumerate() {
            p.0[c] = plane[i].round().clamp(0.0, 255.0) as u8;
        }
    }
    Ok((
        img,
        BinaryMask {
            width: w,
            height: h,
            data: inside,
        },
    ))
}
