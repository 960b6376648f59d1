//! Foreground segmentation by the X84 rule and static/dynamic background
//! labels (thesis §4.3.4, eqs. 4.19–4.20, 4.23).
//!
//! `MAD_c(x, y) = med_i |I_i,c(x, y) − bg_c(x, y)|` over the frames that see
//! the pixel (eq. 4.19, per channel). With the robust deviation
//! `σ_c = 1.4826·MAD_c` (clamped to `[min_sigma, max_sigma]`, see
//! [`SegmentParams`]), a warped pixel is foreground when
//! `Σ_c ((I_c − bg_c)/σ_c)² > χ²₃⁻¹(confidence)` — eq. 4.20 read as the
//! squared normalised difference of an RGB triple, which has three degrees of
//! freedom. Masks are cleaned by an opening then a closing. A background
//! label (node window) is dynamic when `κ = (mean MAD over its window)²`
//! exceeds `dynamic_kappa` (eq. 4.23); κ does not depend on the label's frame.

pub mod chi2;
pub mod labels;
pub mod modes;
mod multimodal;
mod series;
pub mod smooth;
pub mod static_camera;
mod visits;

use crate::background::{Lattice, Mosaic};
use crate::error::PanoramaError;
use modes::ModeParams;
use rayon::prelude::*;
use vsynth_core::geometry::{close, open, BinaryMask};
use vsynth_core::progress::{checkpoint, Progress};
use vsynth_core::Frame;

/// Parameters of [`segment`].
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentParams {
    /// Confidence `α` of the χ²₃ threshold (e.g. 0.99 → 11.34).
    pub confidence: f64,
    /// Lower bound of σ in 0..255 units: sensor noise where the MAD is ~0.
    pub min_sigma: f32,
    /// Upper bound of σ in 0..255 units, so an actor present in most frames
    /// (which inflates the MAD) is still detected.
    pub max_sigma: f32,
    /// Weight `λ` of the colour-edge-aware Potts term of the MRF clean-up
    /// ([`smooth`]); 0 = morphological opening and closing instead.
    pub smoothness: f32,
    /// BP iterations of the MRF clean-up.
    pub smooth_iterations: usize,
    /// Radius of the morphological opening (removes specks) when `smoothness` is 0.
    pub open_radius: usize,
    /// Radius of the closing that follows (fills holes) when `smoothness` is 0.
    pub close_radius: usize,
    /// κ threshold of eq. 4.23 in (0..255 units)²: labels above it are dynamic.
    pub dynamic_kappa: f32,
    /// Dynamic background model ([`modes`]): a colour seen at a pixel in at
    /// least this many separate runs is background (0 = the thesis' X84 rule
    /// against the static background alone).
    pub mode_runs: usize,
    /// Observations without a match that end a run of a colour mode.
    pub mode_gap: usize,
    /// Colour modes kept per pixel at most.
    pub mode_codewords: usize,
}

impl Default for SegmentParams {
    fn default() -> Self {
        Self {
            confidence: 0.999,
            min_sigma: 4.0,
            max_sigma: 12.0,
            smoothness: 1.5,
            smooth_iterations: 15,
            open_radius: 1,
            close_radius: 2,
            dynamic_kappa: 36.0,
            mode_runs: 3,
            mode_gap: 3,
            mode_codewords: 8,
        }
    }
}

/// Foreground masks and the static/dynamic classification.
#[derive(Debug, Clone)]
pub struct SegmentResult {
    /// Per frame, the foreground mask over the frame's warped box in the mosaic
    /// (same box as [`crate::background::WarpedFrame`]); `None` for unregistered frames.
    pub masks: Vec<Option<BinaryMask>>,
    /// Per mosaic pixel, the MAD averaged over channels (0..255 units).
    pub mad: Vec<f32>,
    /// Per lattice node, true when its labels are dynamic (eq. 4.23).
    pub dynamic_nodes: Vec<bool>,
    /// The χ²₃ threshold used.
    pub threshold: f64,
}

impl SegmentResult {
    /// Foreground mask of frame `i` in the original frame's pixel coordinates.
    pub fn frame_mask(&self, mosaic: &Mosaic, i: usize) -> Option<BinaryMask> {
        let wf = mosaic.frames.get(i)?.as_ref()?;
        let m = self.masks.get(i)?.as_ref()?;
        let from_frame = wf.to_frame.try_inverse()?;
        let (w, h) = (wf.frame_size.0 as usize, wf.frame_size.1 as usize);
        Some(BinaryMask::from_fn(w, h, |u, v| {
            // Delivered pixel → undistorted (the homographies' domain) → mosaic.
            let [u, v] = wf.lens.undistort([u as f64, v as f64]);
            crate::background::mosaic::apply(&from_frame, u, v).is_some_and(|(x, y)| {
                let (x, y) = (x.round() - wf.x0 as f64, y.round() - wf.y0 as f64);
                x >= 0.0
                    && y >= 0.0
                    && (x as usize) < m.width
                    && (y as usize) < m.height
                    && m.get(x as usize, y as usize)
            })
        }))
    }
}

fn validate(
    mosaic: &Mosaic,
    bg: &Frame,
    lat: &Lattice,
    p: &SegmentParams,
) -> Result<(), PanoramaError> {
    let reg = mosaic.registered();
    if reg < 2 {
        return Err(PanoramaError::TooFewFrames {
            expected: 2,
            got: reg,
        });
    }
    if (bg.width() as usize, bg.height() as usize) != (mosaic.width, mosaic.height) {
        return Err(PanoramaError::invalid(
            "background",
            format!("{}×{} (the mosaic size)", mosaic.width, mosaic.height),
            format!("{}×{}", bg.width(), bg.height()),
        ));
    }
    if (lat.width, lat.height) != (mosaic.width, mosaic.height) {
        return Err(PanoramaError::invalid(
            "lattice",
            "a lattice over this mosaic",
            format!("{}×{}", lat.width, lat.height),
        ));
    }
    p.validate()
}

impl SegmentParams {
    /// The bounds of the settings, checked by [`segment`] and by callers at
    /// submission: the only check of them.
    pub fn validate(&self) -> Result<(), PanoramaError> {
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return Err(PanoramaError::invalid(
                "confidence",
                "a value in (0, 1)",
                self.confidence,
            ));
        }
        if !(self.min_sigma > 0.0 && self.max_sigma >= self.min_sigma) {
            return Err(PanoramaError::invalid(
                "min_sigma/max_sigma",
                "0 < min_sigma ≤ max_sigma",
                format!("{}/{}", self.min_sigma, self.max_sigma),
            ));
        }
        Ok(())
    }
}

/// Recurring colour modes of every mosaic pixel, compressed row storage:
/// the modes of pixel `i` are `modes[offsets[i]..offsets[i + 1]]`.
struct PixelModes {
    offsets: Vec<u32>,
    modes: Vec<[u8; 3]>,
}

impl PixelModes {
    fn at(&self, i: usize) -> &[[u8; 3]] {
        &self.modes[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }
}

/// Per-pixel, per-channel MAD against the background (eq. 4.19), row by row.
fn mad_map(mosaic: &Mosaic, bg: &Frame) -> Vec<[f32; 3]> {
    let w = mosaic.width;
    let bgr = bg.as_raw();
    let rows: Vec<Vec<[f32; 3]>> = (0..mosaic.height)
        .into_par_iter()
        .map(|y| {
            let mut diffs: Vec<[Vec<u8>; 3]> = (0..w)
                .map(|_| [Vec::new(), Vec::new(), Vec::new()])
                .collect();
            mosaic.for_each_on_row(y, |x, p| {
                for c in 0..3 {
                    diffs[x][c]
                        .push((p[c] as i16 - bgr[3 * (y * w + x) + c] as i16).unsigned_abs() as u8);
                }
            });
            diffs
                .into_iter()
                .map(|mut d| {
                    let mut out = [0f32; 3];
                    for c in 0..3 {
                        let v = &mut d[c];
                        if !v.is_empty() {
                            let k = v.len() / 2;
                            out[c] = *v.select_nth_unstable(k).1 as f32;
                        }
                    }
                    out
                })
                .collect()
        })
        .collect();
    rows.into_iter().flatten().collect()
}

/// Recurring colour modes ([`modes`]) of the mosaic pixels for which
/// `eligible(x, y)`; other pixels get none.
fn modes_map(
    mosaic: &Mosaic,
    bg: &Frame,
    mp: &ModeParams,
    eligible: &(dyn Fn(usize, usize) -> bool + Sync),
) -> PixelModes {
    let w = mosaic.width;
    let bgr = bg.as_raw();
    let rows: Vec<(Vec<u32>, Vec<[u8; 3]>)> = (0..mosaic.height)
        .into_par_iter()
        .map(|y| {
            let want: Vec<bool> = (0..w).map(|x| mp.min_runs > 0 && eligible(x, y)).collect();
            if !want.iter().any(|&v| v) {
                return (vec![0; w], Vec::new());
            }
            let mut samples: Vec<Vec<[u8; 3]>> = vec![Vec::new(); w];
            mosaic.for_each_on_row(y, |x, p| {
                if want[x] {
                    samples[x].push(p);
                }
            });
            let mut counts = Vec::with_capacity(w);
            let mut modes = Vec::new();
            for (x, v) in samples.iter().enumerate() {
                let i = 3 * (y * w + x);
                let m = modes::recurring_modes(v, [bgr[i], bgr[i + 1], bgr[i + 2]], mp);
                counts.push(m.len() as u32);
                modes.extend(m);
            }
            (counts, modes)
        })
        .collect();
    let mut offsets = Vec::with_capacity(w * mosaic.height + 1);
    offsets.push(0u32);
    let mut all = Vec::new();
    for (c, v) in rows {
        for n in c {
            let last = offsets.last().copied().unwrap_or(0);
            offsets.push(last + n);
        }
        all.extend(v);
    }
    PixelModes {
        offsets,
        modes: all,
    }
}

/// Segment every warped frame against the static background (thesis §4.3.4).
pub fn segment(
    mosaic: &Mosaic,
    background: &Frame,
    lattice: &Lattice,
    params: &SegmentParams,
    progress: &dyn Progress,
) -> Result<SegmentResult, PanoramaError> {
    validate(mosaic, background, lattice, params)?;
    let threshold = chi2::chi2_3_inv(params.confidence);
    progress.report("segment", 0.0, "median absolute deviations");
    let mode_params = ModeParams {
        min_runs: params.mode_runs,
        gap: params.mode_gap,
        codewords: params.mode_codewords,
        radius_sq: (threshold as f32) * params.min_sigma * params.min_sigma,
    };
    let mad = mad_map(mosaic, background);
    checkpoint(progress)?;
    let w = mosaic.width;
    let bgr = background.as_raw();
    let mad_mean: Vec<f32> = mad.iter().map(|m| (m[0] + m[1] + m[2]) / 3.0).collect();
    // Labels whose κ (eq. 4.23) marks them dynamic; only there the recurring
    // colour modes count as background.
    let dynamic_nodes: Vec<bool> = (0..lattice.len())
        .map(|n| {
            let win = lattice.window(n);
            let mut s = 0f64;
            for y in win.y0..win.y1 {
                for x in win.x0..win.x1 {
                    s += mad_mean[y * w + x] as f64;
                }
            }
            let kappa = (s / win.area() as f64).powi(2);
            kappa > params.dynamic_kappa as f64
        })
        .collect();

    let pixel_modes = modes_map(mosaic, background, &mode_params, &|x, y| {
        dynamic_nodes[lattice.owner(x, y)]
    });
    let sigma = |i: usize, c: usize| (1.4826 * mad[i][c]).clamp(params.min_sigma, params.max_sigma);
    let mut masks = Vec::with_capacity(mosaic.frames.len());
    for (k, f) in mosaic.frames.iter().enumerate() {
        if k % 16 == 0 {
            checkpoint(progress)?;
            progress.report(
                "segment",
                0.2 + 0.8 * k as f64 / mosaic.frames.len() as f64,
                "foreground masks",
            );
        }
        let Some(wf) = f else {
            masks.push(None);
            continue;
        };
        let stat: Vec<Option<f32>> = (0..wf.width * wf.height)
            .into_par_iter()
            .map(|j| {
                let (x, y) = (wf.x0 + j % wf.width, wf.y0 + j / wf.width);
                let p = wf.get(x, y)?;
                let i = y * w + x;
                let dist = |q: [f32; 3]| -> f32 {
                    (0..3)
                        .map(|c| {
                            let d = (p[c] as f32 - q[c]) / sigma(i, c);
                            d * d
                        })
                        .sum()
                };
                let bgp = [
                    bgr[3 * i] as f32,
                    bgr[3 * i + 1] as f32,
                    bgr[3 * i + 2] as f32,
                ];
                let mut s = dist(bgp);
                if dynamic_nodes[lattice.owner(x, y)] {
                    for m in pixel_modes.at(i) {
                        s = s.min(dist(m.map(|v| v as f32)));
                    }
                }
                Some(s)
            })
            .collect();
        let mut m = if params.smoothness > 0.0 {
            smooth::smooth_mask(
                wf.width,
                wf.height,
                &stat,
                &wf.rgb,
                threshold as f32,
                params.smoothness,
                params.smooth_iterations,
            )?
        } else {
            let raw = BinaryMask {
                width: wf.width,
                height: wf.height,
                data: stat
                    .iter()
                    .map(|s| s.is_some_and(|s| s as f64 > threshold))
                    .collect(),
            };
            close(&open(&raw, params.open_radius), params.close_radius)
        };
        // The closing may grow into invalid pixels; keep the mask inside B_i.
        for (v, &ok) in m.data.iter_mut().zip(&wf.valid) {
            *v &= ok;
        }
        masks.push(Some(m));
    }
    progress.report("segment", 1.0, "done");
    Ok(SegmentResult {
        masks,
        mad: mad_mean,
        dynamic_nodes,
        threshold,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::background::tests::{lingering_scene, lingers, small_params};
    use crate::background::{build_mosaic, estimate_background, MosaicParams};
    use vsynth_core::NoProgress;

    #[test]
    fn lingering_actor_is_segmented_in_the_frames_that_show_it() {
        let (frames, hs, world, actor) = lingering_scene(24);
        let m = build_mosaic(&frames, &hs, &MosaicParams::default(), &NoProgress).unwrap();
        let bg = estimate_background(&m, &small_params(), &NoProgress).unwrap();
        let seg = segment(
            &m,
            &bg.image,
            &bg.lattice,
            &SegmentParams::default(),
            &NoProgress,
        )
        .unwrap();
        let (mut tp, mut fp, mut fneg) = (0, 0, 0);
        for t in 0..24 {
            let lingering = lingers(t, 24);
            let fm = seg.frame_mask(&m, t).unwrap();
            for y in 0..40usize {
                for x in 0..48usize {
                    let wx = x + 4 * t;
                    let truth = lingering
                        && wx >= actor.0
                        && wx < actor.0 + 10
                        && y >= actor.1
                        && y < actor.1 + 10;
                    match (fm.get(x, y), truth) {
                        (true, true) => tp += 1,
                        (true, false) => fp += 1,
                        (false, true) => fneg += 1,
                        _ => {}
                    }
                }
            }
        }
        let f1 = 2.0 * tp as f64 / (2 * tp + fp + fneg) as f64;
        // Thin slivers where the square enters the frame are lost to the opening.
        assert!(f1 > 0.85, "F1 {f1} (tp {tp} fp {fp} fn {fneg})");
        assert_eq!(fp, 0, "no false positives on the static world");
        // The world is static: no node away from the actor is dynamic (where the
        // actor stands in most views the MAD is high, as eq. 4.23 implies).
        let square = crate::background::Window {
            x0: actor.0,
            y0: actor.1,
            x1: actor.0 + 10,
            y1: actor.1 + 10,
        };
        for (n, &d) in seg.dynamic_nodes.iter().enumerate() {
            assert!(
                !d || bg.lattice.window(n).intersect(&square).is_some(),
                "node {n}"
            );
        }
        assert_eq!(
            seg.mad.len(),
            world.width() as usize * world.height() as usize
        );
    }

    #[test]
    fn a_background_of_the_wrong_size_is_rejected() {
        let (frames, hs, _, _) = lingering_scene(6);
        let m = build_mosaic(&frames, &hs, &MosaicParams::default(), &NoProgress).unwrap();
        let lat = Lattice::new(m.width, m.height, 12, 12, 8, 8).unwrap();
        let e = segment(
            &m,
            &Frame::new(3, 3),
            &lat,
            &SegmentParams::default(),
            &NoProgress,
        )
        .unwrap_err();
        assert!(e.to_string().contains("background"), "{e}");
    }
}
