//! Augmented panoramic video (thesis §4.3.5–4.3.7): dynamic background for
//! the parts of the mosaic a frame does not see, flicker-free
//! gradient-domain compositing, and re-rendering through a virtual camera.
//!
//! - [`dynamic`]: 3D MRF labels for dynamic nodes outside the view and the
//!   static nodes next to them (eqs. 4.21–4.26).
//! - [`seam_blend`]: where dynamic patches from different times meet (in
//!   space or in time), a band around the seam is re-integrated at full
//!   resolution from the sources' gradients (3D Poisson, Wang et al. 2004).
//! - Compositing (§4.3.6): outside the current view the content (static
//!   background or dynamic source) is corrected by a membrane that matches
//!   the frame's colours at the view border. The membrane is the solution of
//!   a 3D (x, y, t) Poisson problem on a coarse grid (Wang et al. 2004: zero
//!   guidance, Dirichlet values where the frame sees clean background,
//!   Neumann elsewhere, temporal edges weighted by `temporal_weight`), so
//!   the fill follows exposure changes without flicker. Chunks overlap by
//!   one frame: the previous chunk's last slice is the fixed first slice of
//!   the next, so the membrane does not jump at chunk boundaries.
//! - [`camera`]: calibration `H = K_r R K_i⁻¹`, the virtual rotation path and
//!   field of view; per frame the rotation is pulled towards the original
//!   and the focal length increased until no output pixel is empty (hard),
//!   preferring settings that keep the actors in view (soft).

pub mod calibrate;
pub mod camera;
pub(crate) mod dynamic;
pub mod output_map;
pub mod pipeline;
pub(crate) mod seam_blend;
pub mod synthetic;

use crate::background::mosaic::apply;
use crate::background::{BackgroundResult, Mosaic};
use crate::error::PanoramaError;
use crate::segment::SegmentResult;
use camera::{calibrate, rotation_path, Calibration, Keyframe};
use nalgebra::{Matrix3, UnitQuaternion};
use output_map::OutputMap;
use rayon::prelude::*;
use std::collections::HashMap;
use vsynth_core::imgproc::sample_rgb_grid;
use vsynth_core::mrf::{BpParams, Schedule};
use vsynth_core::poisson::{solve, CellKind, PoissonParams, PoissonProblem};
use vsynth_core::progress::{checkpoint, Progress, SubProgress};
use vsynth_core::Frame;

/// Parameters of [`augment`].
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentParams {
    /// Output frame size (0 = the input frame size).
    pub output_width: u32,
    /// Output frame size (0 = the input frame size).
    pub output_height: u32,
    /// Virtual focal length as a multiple of the reference focal length
    /// (< 1 widens the field of view).
    pub zoom: f64,
    /// User rotation keyframes; empty = stabilised original path.
    pub keyframes: Vec<Keyframe>,
    /// Gaussian smoothing of the rotation path, in frames.
    pub smoothing: f64,
    /// Focal increases of 5 % allowed when no rotation avoids gaps.
    pub max_zoom_steps: usize,
    /// `α` of eq. 4.21 (agreement with the frame at the view border).
    pub alpha: f32,
    /// `β` of eq. 4.22 (spatial overlap SSD).
    pub beta: f32,
    /// `γ` of eq. 4.24 (penalty for a dynamic label jump in time).
    pub gamma: f32,
    /// Weight of the mean squared difference (0..1 units, subsampled window)
    /// between the frame a dynamic label jump leaves for and the frame it
    /// enters, added to `γ` (eq. 4.24): jumps go to sources at the same
    /// phase of the motion, so they do not show.
    pub phase_weight: f32,
    /// `λ` of eq. 4.25: the static nodes next to the dynamic region join the
    /// 3D MRF with the static background as label 0 and source frames as
    /// the others, and pay `λ` × the mean squared difference of their
    /// contents from one frame to the next (temporal coherence); 0 keeps
    /// them on the static background.
    pub lambda: f32,
    /// Half width (pixels) of the band around the seams between dynamic
    /// patches from different source times (in space between neighbouring
    /// nodes, in time where a node's source jumps) that is re-integrated at
    /// full resolution from the sources' gradients (3D Poisson, Wang et al.
    /// 2004); 0 disables seam blending.
    pub seam_band_px: usize,
    /// Half length (frames) of the band around a jump of a node's source
    /// in time.
    pub seam_band_frames: usize,
    /// Labels (time offsets into the clip) per dynamic node.
    pub dynamic_labels: usize,
    /// Frames per temporal chunk of the 3D MRF and the 3D Poisson solve.
    pub chunk_frames: usize,
    /// BP settings of the 3D MRF.
    pub bp: BpParams,
    /// Cell size (pixels) of the coarse compositing membrane; 0 disables
    /// gradient-domain compositing.
    pub blend_cell: usize,
    /// Weight of the temporal edges of the 3D membrane solve.
    pub temporal_weight: f32,
    /// Surface of the augmented video's virtual camera: `None` = the
    /// pinhole's image plane, else a cylinder or sphere around it
    /// ([`output_map`]), for wide views without the plane's stretch.
    pub projection: Option<crate::background::projection::Projection>,
    /// Synthetic motion blur of the pixels that do not come from the
    /// original frame, as the shutter fraction of the frame interval (0 = off,
    /// ≤ 1): the fill is averaged along the trail the original camera's
    /// motion (frames `t − 1 → t + 1`) sweeps over the mosaic, so it blurs
    /// like the filmed pixels next to it.
    pub motion_blur: f64,
    /// Samples along the blur trail.
    pub blur_samples: usize,
}

impl Default for AugmentParams {
    fn default() -> Self {
        Self {
            output_width: 0,
            output_height: 0,
            zoom: 0.8,
            keyframes: Vec::new(),
            smoothing: 8.0,
            max_zoom_steps: 12,
            alpha: 1.0,
            beta: 1.0,
            gamma: 0.5,
            phase_weight: 4.0,
            lambda: 1.0,
            seam_band_px: 4,
            seam_band_frames: 4,
            dynamic_labels: 4,
            chunk_frames: 32,
            bp: BpParams {
                max_iterations: 20,
                schedule: Schedule::Coloured,
                ..BpParams::default()
            },
            blend_cell: 8,
            temporal_weight: 4.0,
            projection: None,
            motion_blur: 0.0,
            blur_samples: 7,
        }
    }
}

/// Largest output side of an augmented video.
pub const MAX_OUTPUT_SIDE: u32 = 8192;

impl AugmentParams {
    /// The bounds of the settings for a clip of `frames` frames (`usize::MAX`
    /// when unknown), checked by [`augment`] and by callers at submission:
    /// the only check of them.
    pub fn validate(&self, frames: usize) -> Result<(), PanoramaError> {
        if !(self.motion_blur.is_finite() && (0.0..=1.0).contains(&self.motion_blur)) {
            return Err(PanoramaError::invalid(
                "motion_blur",
                "a shutter fraction in [0, 1]",
                self.motion_blur,
            ));
        }
        if !(self.zoom.is_finite() && self.zoom > 0.05 && self.zoom <= 20.0) {
            return Err(PanoramaError::invalid(
                "zoom",
                "a value in (0.05, 20]",
                self.zoom,
            ));
        }
        for (name, v) in [
            ("output_width", self.output_width),
            ("output_height", self.output_height),
        ] {
            if v != 0 && !(16..=MAX_OUTPUT_SIDE).contains(&v) {
                return Err(PanoramaError::invalid(
                    name,
                    format!("0 (the input's) or 16..={MAX_OUTPUT_SIDE}"),
                    v,
                ));
            }
        }
        camera::check_path(&self.keyframes, self.smoothing, frames)
    }
}

/// The augmented video.
#[derive(Debug, Clone)]
pub struct AugmentResult {
    /// One output frame per input frame (black for unregistered frames).
    pub frames: Vec<Frame>,
    /// Virtual focal length used per frame.
    pub focal: Vec<f64>,
    /// Per frame, whether the actors' centre stayed in view (soft constraint).
    pub actors_in_view: Vec<bool>,
    /// Frames where no gap-free virtual camera was found (gaps left black).
    pub frames_with_gaps: usize,
    /// The recovered calibration.
    pub calibration: Calibration,
}

/// Everything needed to colour a mosaic pixel at time `t`.
pub struct AugmentedPanorama<'a> {
    mosaic: &'a Mosaic,
    bg: &'a BackgroundResult,
    seg: &'a SegmentResult,
    labels: HashMap<(usize, usize), usize>,
    /// Full-resolution corrections in the seam bands ([`seam_blend`]).
    seams: seam_blend::SeamDeltas,
    /// Coarse membrane per frame: `[cw·ch]` RGB corrections.
    correction: Vec<Vec<[f32; 3]>>,
    cell: usize,
    cw: usize,
    ch: usize,
}

impl AugmentedPanorama<'_> {
    /// Fill content (no correction) at mosaic pixel `(x, y)` for time `t`.
    fn fill(&self, t: usize, x: usize, y: usize) -> Option<[f32; 3]> {
        let n = self.bg.lattice.owner(x, y);
        if let Some(&s) = self.labels.get(&(n, t)) {
            if let Some(p) = self.mosaic.frames[s].as_ref().and_then(|f| f.get(x, y)) {
                return Some(p.map(|v| v as f32));
            }
        }
        self.bg.coverage.get(x, y).then(|| {
            let p = self.bg.image.get_pixel(x as u32, y as u32);
            [p[0] as f32, p[1] as f32, p[2] as f32]
        })
    }

    fn correction_at(&self, t: usize, x: usize, y: usize) -> [f32; 3] {
        let Some(c) = self.correction.get(t).filter(|c| !c.is_empty()) else {
            return [0.0; 3];
        };
        let fx = ((x as f32 + 0.5) / self.cell as f32 - 0.5).clamp(0.0, (self.cw - 1) as f32);
        let fy = ((y as f32 + 0.5) / self.cell as f32 - 0.5).clamp(0.0, (self.ch - 1) as f32);
        sample_rgb_grid(c, self.cw, self.ch, fx as f64, fy as f64)
    }

    /// Colour of mosaic pixel `(x, y)` in augmented frame `t`: the frame
    /// itself where it sees the pixel, else corrected fill; `None` = gap.
    pub fn pixel(&self, t: usize, x: usize, y: usize) -> Option<[u8; 3]> {
        if let Some(p) = self
            .mosaic
            .frames
            .get(t)
            .and_then(|f| f.as_ref())
            .and_then(|f| f.get(x, y))
        {
            return Some(p);
        }
        let f = self.fill(t, x, y)?;
        let c = self.correction_at(t, x, y);
        let s = self.seam_delta(t, x, y);
        Some([0, 1, 2].map(|k| (f[k] + s[k] + c[k]).round().clamp(0.0, 255.0) as u8))
    }

    /// True when frame `t` itself sees mosaic pixel `(x, y)`.
    pub fn from_frame(&self, t: usize, x: usize, y: usize) -> bool {
        self.mosaic
            .frames
            .get(t)
            .and_then(|f| f.as_ref())
            .is_some_and(|f| f.get(x, y).is_some())
    }

    /// [`Self::pixel`] at the nearest mosaic pixel of `(u, v)`, or `None`
    /// outside the mosaic / in a gap.
    fn pixel_at(&self, t: usize, u: f64, v: f64) -> Option<[u8; 3]> {
        let (u, v) = (u.round(), v.round());
        if u < 0.0 || v < 0.0 || u as usize >= self.mosaic.width || v as usize >= self.mosaic.height
        {
            return None;
        }
        self.pixel(t, u as usize, v as usize)
    }

    /// Colour of mosaic point `(u, v)` at time `t`; pixels not seen by frame
    /// `t` are averaged over `samples` points of the trail `(u, v) + s·d`,
    /// `s ∈ [−½, ½]` (the motion blur of [`AugmentParams::motion_blur`]).
    pub fn blurred_pixel(
        &self,
        t: usize,
        u: f64,
        v: f64,
        d: (f64, f64),
        samples: usize,
    ) -> Option<[u8; 3]> {
        let (ur, vr) = (u.round(), v.round());
        let inside = ur >= 0.0
            && vr >= 0.0
            && (ur as usize) < self.mosaic.width
            && (vr as usize) < self.mosaic.height;
        if !inside || self.from_frame(t, ur as usize, vr as usize) || samples < 2 {
            return self.pixel_at(t, u, v);
        }
        let mut acc = [0f32; 3];
        let mut n = 0usize;
        for k in 0..samples {
            let s = k as f64 / (samples - 1) as f64 - 0.5;
            if let Some(p) = self.pixel_at(t, u + s * d.0, v + s * d.1) {
                for c in 0..3 {
                    acc[c] += p[c] as f32;
                }
                n += 1;
            }
        }
        if n == 0 {
            return self.pixel_at(t, u, v);
        }
        Some(acc.map(|a| (a / n as f32).round().clamp(0.0, 255.0) as u8))
    }

    /// The whole augmented mosaic frame `t` (black in gaps).
    pub fn panorama_frame(&self, t: usize) -> Frame {
        let (w, h) = (self.mosaic.width, self.mosaic.height);
        let mut img = Frame::new(w as u32, h as u32);
        img.as_mut()
            .par_chunks_mut(3 * w)
            .enumerate()
            .for_each(|(y, row)| {
                for x in 0..w {
                    if let Some(p) = self.pixel(t, x, y) {
                        row[3 * x..3 * x + 3].copy_from_slice(&p);
                    }
                }
            });
        img
    }
}

/// Build the dynamic labels and the flicker-free membrane (§4.3.5–4.3.6).
pub fn augment_panorama<'a>(
    mosaic: &'a Mosaic,
    bg: &'a BackgroundResult,
    seg: &'a SegmentResult,
    params: &AugmentParams,
    progress: &dyn Progress,
) -> Result<AugmentedPanorama<'a>, PanoramaError> {
    let reg = mosaic.registered();
    if reg < 2 {
        return Err(PanoramaError::TooFewFrames {
            expected: 2,
            got: reg,
        });
    }
    if seg.masks.len() != mosaic.frames.len() || seg.dynamic_nodes.len() != bg.lattice.len() {
        return Err(PanoramaError::invalid(
            "segmentation",
            format!(
                "{} masks and {} node flags",
                mosaic.frames.len(),
                bg.lattice.len()
            ),
            format!("{} / {}", seg.masks.len(), seg.dynamic_nodes.len()),
        ));
    }
    for (name, v) in [
        ("alpha", params.alpha),
        ("beta", params.beta),
        ("gamma", params.gamma),
        ("phase_weight", params.phase_weight),
        ("lambda", params.lambda),
        ("temporal_weight", params.temporal_weight),
    ] {
        if !v.is_finite() || v < 0.0 {
            return Err(PanoramaError::invalid(name, "a finite value ≥ 0", v));
        }
    }
    let labels = dynamic::dynamic_labels(
        mosaic,
        bg,
        seg,
        params,
        &SubProgress::new(progress, 0.0, 0.4),
    )?;
    let mut pano = AugmentedPanorama {
        mosaic,
        bg,
        seg,
        labels,
        seams: Vec::new(),
        correction: Vec::new(),
        cell: params.blend_cell.max(1),
        cw: mosaic.width.div_ceil(params.blend_cell.max(1)),
        ch: mosaic.height.div_ceil(params.blend_cell.max(1)),
    };
    pano.seams = seam_blend::seam_deltas(&pano, params, &SubProgress::new(progress, 0.4, 0.5))?;
    if params.blend_cell > 0 {
        pano.correction = membrane(&pano, params, &SubProgress::new(progress, 0.5, 1.0))?;
    }
    Ok(pano)
}

/// Coarse 3D membrane: Dirichlet `I_t − fill` where frame `t` cleanly sees a
/// whole cell, harmonic (zero guidance) elsewhere, chunk by chunk.
fn membrane(
    pano: &AugmentedPanorama,
    p: &AugmentParams,
    progress: &dyn Progress,
) -> Result<Vec<Vec<[f32; 3]>>, PanoramaError> {
    let m = pano.mosaic;
    let cell = pano.cell;
    let (cw, ch) = (m.width.div_ceil(cell), m.height.div_ceil(cell));
    let nf = m.frames.len();
    let plane = cw * ch;
    // Cells that any frame covers at all are in the domain.
    let covered: Vec<bool> = (0..plane)
        .map(|i| {
            let (cx, cy) = (i % cw, i / cw);
            let (x, y) = (
                (cx * cell + cell / 2).min(m.width - 1),
                (cy * cell + cell / 2).min(m.height - 1),
            );
            pano.bg.coverage.get(x, y)
        })
        .collect();
    let mut out: Vec<Vec<[f32; 3]>> = vec![Vec::new(); nf];
    let chunk = p.chunk_frames.max(1);
    let mut t0 = 0;
    while t0 < nf {
        checkpoint(progress)?;
        progress.report("augment", t0 as f64 / nf as f64, "compositing");
        let t1 = (t0 + chunk).min(nf);
        let depth = t1 - t0;
        // Per (t, cell): Some(mean difference) when the frame cleanly sees the whole cell.
        let fixed: Vec<Vec<Option<[f32; 3]>>> = (t0..t1)
            .into_par_iter()
            .map(|t| {
                let mut v = vec![None; plane];
                let (Some(wf), Some(mask)) = (m.frames[t].as_ref(), pano.seg.masks[t].as_ref())
                else {
                    return v;
                };
                for (i, slot) in v.iter_mut().enumerate() {
                    let (x0, y0) = ((i % cw) * cell, (i / cw) * cell);
                    let (x1, y1) = ((x0 + cell).min(m.width), (y0 + cell).min(m.height));
                    if !wf.covers(x0, y0, x1, y1) {
                        continue;
                    }
                    let mut acc = [0f64; 3];
                    let mut n = 0usize;
                    let mut fg = false;
                    for y in y0..y1 {
                        for x in x0..x1 {
                            if mask.get(x - wf.x0, y - wf.y0) {
                                fg = true;
                                break;
                            }
                            if let (Some(q), Some(f)) = (wf.get(x, y), pano.fill(t, x, y)) {
                                for c in 0..3 {
                                    acc[c] += q[c] as f64 - f[c] as f64;
                                }
                                n += 1;
                            }
                        }
                        if fg {
                            break;
                        }
                    }
                    if !fg && n > 0 {
                        *slot = Some(acc.map(|a| (a / n as f64) as f32));
                    }
                }
                v
            })
            .collect();
        // The previous chunk's last slice is a fixed first slice of this
        // one, so the membrane is continuous across chunk boundaries.
        let lead = usize::from(t0 > 0 && !out[t0 - 1].is_empty());
        let n = plane * (depth + lead);
        let mut kind = vec![CellKind::Outside; n];
        let mut init = [vec![0f32; n], vec![0f32; n], vec![0f32; n]];
        if lead == 1 {
            for (i, v) in out[t0 - 1].iter().enumerate() {
                if covered[i] {
                    kind[i] = CellKind::Fixed;
                    for c in 0..3 {
                        init[c][i] = v[c];
                    }
                }
            }
        }
        for (dt, fx) in fixed.iter().enumerate() {
            for i in 0..plane {
                let j = (dt + lead) * plane + i;
                if !covered[i] {
                    continue;
                }
                kind[j] = match fx[i] {
                    Some(d) => {
                        for c in 0..3 {
                            init[c][j] = d[c];
                        }
                        CellKind::Fixed
                    }
                    None => CellKind::Unknown,
                };
            }
        }
        let zero = vec![0f32; n];
        let params = PoissonParams {
            tolerance: 1e-4,
            max_iterations: 200,
            axis_weights: [1.0, 1.0, p.temporal_weight],
            anchor_weight: 0.0,
        };
        let solved: Vec<Result<Vec<f32>, PanoramaError>> = (0..3)
            .into_par_iter()
            .map(|c| {
                let prob = PoissonProblem {
                    dims: [cw, ch, depth + lead],
                    kind: &kind,
                    guide: [&zero, &zero, &zero],
                    initial: &init[c],
                };
                Ok(solve(&prob, &params, progress)?.values)
            })
            .collect();
        let mut planes = Vec::with_capacity(3);
        for s in solved {
            planes.push(s?);
        }
        for dt in 0..depth {
            out[t0 + dt] = (0..plane)
                .map(|i| [0, 1, 2].map(|c| planes[c][(dt + lead) * plane + i]))
                .collect();
        }
        t0 = t1;
    }
    Ok(out)
}

/// Run the whole augmentation: dynamic background, compositing and the
/// virtual camera (thesis §4.3.5–4.3.7).
#[allow(clippy::needless_range_loop)]
pub fn augment(
    mosaic: &Mosaic,
    bg: &BackgroundResult,
    seg: &SegmentResult,
    params: &AugmentParams,
    progress: &dyn Progress,
) -> Result<AugmentResult, PanoramaError> {
    let Some(first) = mosaic.frames.iter().flatten().next() else {
        return Err(PanoramaError::TooFewFrames {
            expected: 2,
            got: 0,
        });
    };
    let (fw, fh) = first.frame_size;
    params.validate(usize::MAX)?;
    let (ow, oh) = (
        if params.output_width == 0 {
            fw
        } else {
            params.output_width
        },
        if params.output_height == 0 {
            fh
        } else {
            params.output_height
        },
    );
    if !(16..=8192).contains(&ow) || !(16..=8192).contains(&oh) {
        return Err(PanoramaError::invalid(
            "output_width/output_height",
            "16..=8192",
            format!("{ow}×{oh}"),
        ));
    }
    // Homographies frame → reference, recovered from the mosaic.
    let to_ref = mosaic.mosaic_to_reference();
    let hs: Vec<Option<Matrix3<f64>>> = mosaic
        .frames
        .iter()
        .map(|f| {
            f.as_ref()
                .and_then(|f| f.to_frame.try_inverse())
                .map(|h| to_ref * h)
        })
        .collect();
    let cal = calibrate(&hs, fw, fh)?;
    let path = rotation_path(&cal, &params.keyframes, params.smoothing)?;
    let pano = augment_panorama(
        mosaic,
        bg,
        seg,
        params,
        &SubProgress::new(progress, 0.0, 0.6),
    )?;
    let oc = ((ow as f64 - 1.0) / 2.0, (oh as f64 - 1.0) / 2.0);
    let ref_to_mosaic = to_ref.try_inverse().unwrap_or_else(Matrix3::identity);
    let covered = |m: &OutputMap| -> bool {
        let step = 16usize;
        let mut pts = Vec::new();
        for x in (0..ow as usize).step_by(step).chain([ow as usize - 1]) {
            pts.push((x, 0));
            pts.push((x, oh as usize - 1));
        }
        for y in (0..oh as usize).step_by(step).chain([oh as usize - 1]) {
            pts.push((0, y));
            pts.push((ow as usize - 1, y));
        }
        pts.iter().all(|&(x, y)| {
            m.to_mosaic(x as f64, y as f64).is_some_and(|(u, v)| {
                u >= 0.0
                    && v >= 0.0
                    && (u as usize) < mosaic.width
                    && (v as usize) < mosaic.height
                    && bg.coverage.get(u as usize, v as usize)
            })
        })
    };
    let n = mosaic.frames.len();
    let mut frames = Vec::with_capacity(n);
    let mut focal = Vec::with_capacity(n);
    let mut actors_in_view = Vec::with_capacity(n);
    let mut gaps = 0;
    for t in 0..n {
        if t % 4 == 0 {
            checkpoint(progress)?;
            progress.report("augment", 0.6 + 0.4 * t as f64 / n as f64, "virtual camera");
        }
        let (Some(pose), Some(_)) = (cal.poses[t], mosaic.frames[t].as_ref()) else {
            frames.push(Frame::new(ow, oh));
            focal.push(0.0);
            actors_in_view.push(false);
            continue;
        };
        let original = UnitQuaternion::from_rotation_matrix(&pose.rotation);
        // Actors' centre in mosaic coordinates (soft constraint).
        let actor = seg.masks[t]
            .as_ref()
            .zip(mosaic.frames[t].as_ref())
            .and_then(|(m, wf)| {
                let (mut sx, mut sy, mut c) = (0f64, 0f64, 0usize);
                for (i, &v) in m.data.iter().enumerate() {
                    if v {
                        sx += (wf.x0 + i % m.width) as f64;
                        sy += (wf.y0 + i / m.width) as f64;
                        c += 1;
                    }
                }
                (c > 0).then(|| (sx / c as f64, sy / c as f64))
            });
        let mut chosen: Option<(OutputMap, f64, bool)> = None;
        'search: for z in 0..=params.max_zoom_steps {
            let f = cal.reference_focal * params.zoom * 1.05f64.powi(z as i32);
            for a in [0.0, 0.25, 0.5, 0.75, 1.0] {
                let r = path[t].slerp(&original, a);
                let Some(o2m) = OutputMap::new(params.projection, &cal, &r, f, oc, &ref_to_mosaic)
                else {
                    continue;
                };
                if !covered(&o2m) {
                    continue;
                }
                let visible = actor.is_none_or(|(x, y)| {
                    o2m.to_output(x, y).is_some_and(|(u, v)| {
                        u >= 0.0 && v >= 0.0 && u < ow as f64 && v < oh as f64
                    })
                });
                if chosen.is_none() || visible {
                    chosen = Some((o2m, f, visible));
                }
                if visible {
                    break 'search;
                }
            }
            if chosen.is_some() {
                break;
            }
        }
        let (o2m, f, visible) = match chosen {
            Some(c) => c,
            None => {
                gaps += 1;
                let f = cal.reference_focal * params.zoom;
                let Some(o2m) =
                    OutputMap::new(params.projection, &cal, &path[t], f, oc, &ref_to_mosaic)
                else {
                    frames.push(Frame::new(ow, oh));
                    focal.push(0.0);
                    actors_in_view.push(false);
                    continue;
                };
                (o2m, f, false)
            }
        };
        // Mosaic → mosaic motion of the original camera from t to t ± 1.
        let motion = |dt: isize| -> Option<Matrix3<f64>> {
            let j = t.checked_add_signed(dt)?;
            let now = mosaic.frames[t].as_ref()?;
            let other = mosaic.frames.get(j)?.as_ref()?;
            Some(other.to_frame.try_inverse()? * now.to_frame)
        };
        let blur = if params.motion_blur > 0.0 {
            match (motion(-1), motion(1)) {
                (Some(a), Some(b)) => Some((a, b, 0.5)),
                (None, Some(b)) => Some((Matrix3::identity(), b, 1.0)),
                (Some(a), None) => Some((a, Matrix3::identity(), 1.0)),
                (None, None) => None,
            }
        } else {
            None
        };
        let mut img = Frame::new(ow, oh);
        img.as_mut()
            .par_chunks_mut(3 * ow as usize)
            .enumerate()
            .for_each(|(y, row)| {
                for x in 0..ow as usize {
                    let Some((u, v)) = o2m.to_mosaic(x as f64, y as f64) else {
                        continue;
                    };
                    let p = match &blur {
                        Some((back, fwd, per_frame)) => {
                            // Trail over the shutter: (fwd(m) − back(m)) spans
                            // 2 frames (1 when one side is missing).
                            let d = apply(back, u, v).zip(apply(fwd, u, v)).map(|(a, b)| {
                                let k = params.motion_blur * per_frame;
                                ((b.0 - a.0) * k, (b.1 - a.1) * k)
                            });
                            match d {
                                Some(d) => pano.blurred_pixel(t, u, v, d, params.blur_samples),
                                None => pano.pixel_at(t, u, v),
                            }
                        }
                        None => pano.pixel_at(t, u, v),
                    };
                    if let Some(p) = p {
                        row[3 * x..3 * x + 3].copy_from_slice(&p);
                    }
                }
            });
        frames.push(img);
        focal.push(f);
        actors_in_view.push(visible);
    }
    Ok(AugmentResult {
        frames,
        focal,
        actors_in_view,
        frames_with_gaps: gaps,
        calibration: cal,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::background::projection::Projection;
    use crate::background::tests::{lingering_scene, small_params};
    use crate::background::{build_mosaic, estimate_background, MosaicParams};
    use crate::segment::{segment, SegmentParams};
    use nalgebra::Matrix3;
    use vsynth_core::NoProgress;

    #[test]
    fn revealed_background_matches_the_world_and_follows_a_brighter_frame() {
        let (mut frames, hs, world, _) = lingering_scene(24);
        // Frames 0..=5 are over-exposed by 8 levels (below the X84 threshold):
        // the fill next to them must follow.
        for f in frames.iter_mut().take(6) {
            for p in f.pixels_mut() {
                for c in 0..3 {
                    p.0[c] = p.0[c].saturating_add(8);
                }
            }
        }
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
        let params = AugmentParams {
            blend_cell: 4,
            ..AugmentParams::default()
        };
        let pano = augment_panorama(&m, &bg, &seg, &params, &NoProgress).unwrap();
        // Frame 20 sees world x in 80..128; everything left of it is revealed.
        let f20 = pano.panorama_frame(20);
        let mut err = 0f64;
        let mut n = 0;
        for y in 0..40u32 {
            for x in 0..70u32 {
                let (a, b) = (f20.get_pixel(x, y), world.get_pixel(x, y));
                err += (0..3)
                    .map(|c| (a[c] as f64 - b[c] as f64).powi(2))
                    .sum::<f64>()
                    / 3.0;
                n += 1;
            }
        }
        let psnr = vsynth_core::metrics::psnr((err / n as f64).max(1e-9), 255.0);
        assert!(psnr > 30.0, "revealed PSNR {psnr}");
        // Next to the bright frame 3 (world x 12..60) the fill is lifted.
        let f3 = pano.panorama_frame(3);
        let lift: f64 = (0..40u32)
            .map(|y| f3.get_pixel(62, y)[1] as f64 - world.get_pixel(62, y)[1] as f64)
            .sum::<f64>()
            / 40.0;
        assert!(lift > 5.0, "fill next to the bright frame lifted by {lift}");
    }

    #[test]
    fn motion_blur_smears_only_the_fill_and_only_along_the_camera_motion() {
        // A world of vertical stripes (top half) and horizontal stripes (bottom
        // half); frames of 48×40 pan right by 4 px per frame.
        let n = 16;
        let world = Frame::from_fn(48 + 4 * (n as u32 - 1), 40, |x, y| {
            let on = if y < 20 {
                (x / 6) % 2 == 0
            } else {
                (y / 3) % 2 == 0
            };
            let v = if on { 200 } else { 40 };
            image::Rgb([v, v, v])
        });
        let frames: Vec<Frame> = (0..n)
            .map(|t| Frame::from_fn(48, 40, |x, y| *world.get_pixel(x + 4 * t as u32, y)))
            .collect();
        let hs: Vec<_> = (0..n)
            .map(|t| {
                Some(Matrix3::new(
                    1.0,
                    0.0,
                    4.0 * t as f64,
                    0.0,
                    1.0,
                    0.0,
                    0.0,
                    0.0,
                    1.0,
                ))
            })
            .collect();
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
        let base = AugmentParams {
            zoom: 0.6,
            blend_cell: 0,
            ..AugmentParams::default()
        };
        let sharp = augment(&m, &bg, &seg, &base, &NoProgress).unwrap();
        let blurred = augment(
            &m,
            &bg,
            &seg,
            &AugmentParams {
                motion_blur: 1.0,
                ..base.clone()
            },
            &NoProgress,
        )
        .unwrap();
        let (mut changed, mut eh, mut ev) = (0usize, [0f64; 2], [0f64; 2]);
        for t in 2..n - 2 {
            let (a, b) = (&sharp.frames[t], &blurred.frames[t]);
            for y in 0..a.height() - 1 {
                for x in 0..a.width() - 1 {
                    if a.get_pixel(x, y) != b.get_pixel(x, y) {
                        changed += 1;
                    }
                    for (k, img) in [a, b].iter().enumerate() {
                        let g = |x: u32, y: u32| img.get_pixel(x, y)[0] as f64;
                        eh[k] += (g(x + 1, y) - g(x, y)).powi(2);
                        ev[k] += (g(x, y + 1) - g(x, y)).powi(2);
                    }
                }
            }
        }
        assert!(changed > 500, "{changed} pixels blurred");
        // The camera pans in x: vertical edges are smeared, horizontal ones kept.
        let (rh, rv) = (eh[1] / eh[0], ev[1] / ev[0]);
        assert!(
            rh < 0.85 && rv > 0.97,
            "gradient energy ratios x {rh} y {rv}"
        );
        // Pixels the frame itself sees are never blurred; the fill is.
        let pano = augment_panorama(&m, &bg, &seg, &base, &NoProgress).unwrap();
        let (mut own, mut fill_changed) = (0, 0);
        for y in 0..m.height {
            for x in 0..m.width {
                let p = pano.blurred_pixel(8, x as f64, y as f64, (4.0, 0.0), 7);
                if pano.from_frame(8, x, y) {
                    own += 1;
                    assert_eq!(p, pano.pixel(8, x, y), "({x}, {y})");
                } else if p != pano.pixel(8, x, y) {
                    fill_changed += 1;
                }
            }
        }
        assert!(own == 48 * 40 && fill_changed > 500, "{own} {fill_changed}");
        let e = augment(
            &m,
            &bg,
            &seg,
            &AugmentParams {
                motion_blur: 1.5,
                ..base
            },
            &NoProgress,
        )
        .unwrap_err();
        assert!(e.to_string().contains("motion_blur"), "{e}");
    }

    /// The lingering scene through mosaic, background and segmentation.
    pub(crate) fn staged_lingering_scene(n: usize) -> (Mosaic, BackgroundResult, SegmentResult) {
        let (frames, hs, _, _) = lingering_scene(n);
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
        (m, bg, seg)
    }

    #[test]
    fn augment_renders_gap_free_frames_and_rejects_bad_keyframes() {
        let (m, bg, seg) = staged_lingering_scene(12);
        let params = AugmentParams {
            zoom: 1.0,
            ..AugmentParams::default()
        };
        let out = augment(&m, &bg, &seg, &params, &NoProgress).unwrap();
        assert_eq!(out.frames.len(), 12);
        assert_eq!(out.frames_with_gaps, 0);
        assert!(out.frames.iter().all(|f| f.dimensions() == (48, 40)));
        let bad = AugmentParams {
            keyframes: vec![Keyframe {
                frame: 50,
                pan_deg: 0.0,
                tilt_deg: 0.0,
                roll_deg: 0.0,
            }],
            ..AugmentParams::default()
        };
        let e = augment(&m, &bg, &seg, &bad, &NoProgress).unwrap_err();
        assert!(e.to_string().contains("keyframes[0]"), "{e}");
    }

    #[test]
    fn a_cylindrical_or_spherical_augmented_video_is_gap_free_and_not_the_plane() {
        let (m, bg, seg) = staged_lingering_scene(12);
        let base = AugmentParams {
            zoom: 1.0,
            ..AugmentParams::default()
        };
        let plane = augment(&m, &bg, &seg, &base, &NoProgress).unwrap();
        for projection in [Projection::Cylindrical, Projection::Spherical] {
            let p = AugmentParams {
                projection: Some(projection),
                ..base.clone()
            };
            let out = augment(&m, &bg, &seg, &p, &NoProgress).unwrap();
            assert_eq!(out.frames.len(), 12);
            assert_eq!(out.frames_with_gaps, 0, "{projection:?}");
            let differ = out
                .frames
                .iter()
                .zip(&plane.frames)
                .filter(|(a, b)| a != b)
                .count();
            assert!(differ > 6, "{projection:?}: {differ} frames differ");
            // No black pixels in a gap-free frame.
            let black = out.frames[6].pixels().filter(|p| p.0 == [0, 0, 0]).count();
            assert!(black < 10, "{projection:?}: {black}");
        }
    }

    #[test]
    fn augment_params_validate_is_the_one_check_of_their_bounds() {
        let field = |p: AugmentParams, frames: usize| match p.validate(frames) {
            Err(PanoramaError::InvalidInput { field, .. }) => field,
            other => panic!("{other:?}"),
        };
        let d = AugmentParams::default();
        assert!(d.validate(10).is_ok());
        // The crate's zoom range (0.05, 20] holds; 0.1 and 10 are fine.
        for zoom in [0.1, 10.0] {
            assert!(AugmentParams { zoom, ..d.clone() }.validate(10).is_ok());
        }
        assert_eq!(
            field(
                AugmentParams {
                    zoom: 0.05,
                    ..d.clone()
                },
                10
            ),
            "zoom"
        );
        let key = |frame, pan_deg| Keyframe {
            frame,
            pan_deg,
            tilt_deg: 0.0,
            roll_deg: 0.0,
        };
        let kf = |keyframes| AugmentParams {
            keyframes,
            ..d.clone()
        };
        assert!(kf(vec![key(0, 0.0), key(5, 90.0)]).validate(10).is_ok());
        assert_eq!(
            field(kf(vec![key(0, 0.0), key(5, 91.0)]), 10),
            "keyframes[1]"
        );
        assert_eq!(field(kf(vec![key(10, 0.0)]), 10), "keyframes[0]");
        assert!(kf(vec![key(10, 0.0)]).validate(usize::MAX).is_ok());
        let sized = AugmentParams {
            output_height: 8,
            ..d.clone()
        };
        assert_eq!(field(sized, 10), "output_height");
        assert_eq!(
            field(
                AugmentParams {
                    motion_blur: 1.5,
                    ..d
                },
                10
            ),
            "motion_blur"
        );
    }
}
