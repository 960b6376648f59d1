//! Frame registration (thesis §4.3.2): per-frame homographies to a reference
//! frame for a rotating/zooming camera.
//!
//! Pipeline ([`register`]):
//! 1. **Features** (§4.3.2.1, [`features`]): every frame is read once from a
//!    `vsynth_core::video::FrameSource` (never all RGB frames in memory),
//!    reduced to 8-bit luma at a working width (large frames are halved),
//!    and Shi–Tomasi corners are detected. A pair `(i, j)` is matched by
//!    tracking `i`'s corners into `j` with pyramidal Lucas–Kanade, starting
//!    from the predicted warp (equivalent to the thesis' pre-warping), then
//!    RANSAC 4-point DLT and LM refinement of the symmetric transfer error.
//!    Confidence = number of inliers.
//! 2. **Topology-independent alignment** (§4.3.2.2, [`align`]): outward from
//!    the reference, each frame links to the closest committed frame in a
//!    sliding window whose match has ≥ `min_inliers` inliers (else the most
//!    confident one), chaining homographies (eq. 4.8).
//! 3. **Topology-dependent alignment** (§4.3.2.3, Table 4.1): rounds that
//!    link the unconnected frames to the frames connected in the previous
//!    round, candidates filtered by the normalised centroid distance (eq. 4.9)
//!    of the step-2 footprints and sorted by temporal distance, so frames on
//!    a loop back link directly to the reference.
//! 4. **Bundle adjustment** (§4.3.2.4, eqs. 4.10–4.11, [`bundle`]): grid
//!    points of all measured links, block-sparse Levenberg–Marquardt from
//!    the tree solution, reference fixed.
//!
//! Homographies map **frame pixels to reference-frame pixels** (pixel centres
//! at integers), the convention of `vsynth_scenes::camera`. The mosaic is the
//! reference plane translated by [`MosaicBounds::offset`].
//!
//! Bad input: fewer than two frames is an error; frames that cannot be linked
//! get `None` and are listed in [`Registration::unlinked`] with a warning;
//! large residuals on accepted links (parallax or camera translation) add a
//! warning.
//!
//! **Radial distortion** (optional, [`RegisterParams::radial_distortion`],
//! §4.2.1.4, model in [`crate::lens`]): one or two coefficients shared by
//! all frames are estimated jointly with the homographies by a
//! correspondence-based bundle adjustment (the links' inlier matches are
//! undistorted before the homographies; the coefficients are one global
//! parameter block, starting from 0). When the estimate moves the frame
//! corners by more than a quarter of a working pixel, steps 1–3 are run a
//! second time with undistorted corners and tracks (so RANSAC keeps the
//! peripheral matches a distorted homography fit had to reject), followed by
//! the joint adjustment again. Implausible estimates (a coefficient beyond
//! ±0.5 or a lens folding over within the frame) are rejected with a
//! warning and the registration falls back to no distortion. The homographies
//! then act on undistorted pixels ([`Registration::lens`]); later stages warp
//! through the lens ([`crate::background::MosaicParams::lens`]).

mod align;
mod bundle;
mod document;
mod features;
mod render;

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};
use vsynth_core::homography::apply;
use vsynth_core::progress::{Progress, SubProgress};
use vsynth_core::video::{FrameSource, MemorySource};
use vsynth_core::Frame;

pub use document::{HomographyRows, RegistrationDoc};
pub use render::{encode_png, render_mosaic_preview, render_topology};
/// The share of one frame another sees (`vsynth_core::homography::frame_overlap`).
pub use vsynth_core::homography::frame_overlap;

use crate::lens::RadialDistortion;
use crate::PanoramaError;

/// Parameters of [`register`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegisterParams {
    /// Reference frame (its homography is the identity).
    pub reference: usize,
    /// Frames wider than this are halved (repeatedly) for feature work.
    pub max_working_width: usize,
    /// Shi–Tomasi corners per frame at most.
    pub max_corners: usize,
    /// Lucas–Kanade pyramid levels.
    pub pyramid_levels: usize,
    /// RANSAC inlier threshold per direction, working pixels.
    pub inlier_threshold_px: f64,
    /// Inliers for a link to count as confident (the thesis' threshold).
    pub min_inliers: usize,
    /// Weakest link accepted as a fallback when nothing is confident.
    pub min_link_inliers: usize,
    /// Half-width of the §4.3.2.2 sliding window, frames.
    pub window: usize,
    /// Overlap test of eq. 4.9: candidates need δ_ij ≤ this.
    pub max_overlap_distance: f64,
    /// Candidates tried per frame and round in §4.3.2.3.
    pub max_candidates: usize,
    /// Skip §4.3.2.3 (keep the sequential tree).
    pub relink: bool,
    /// Run the bundle adjustment.
    pub bundle_adjust: bool,
    /// Grid points per side per link in the adjustment.
    pub ba_grid: usize,
    /// LM iterations of the adjustment at most.
    pub ba_iterations: usize,
    /// Warn when the median inlier RMS of accepted links exceeds this (working px).
    pub parallax_warn_px: f64,
    /// Warn when the median fraction of tracked corners that are inliers is below this.
    pub parallax_min_inlier_ratio: f64,
    /// Warn when two consecutive registered frames share less than this
    /// fraction of their area (a fast pan: few common corners per link).
    pub low_overlap_warn: f64,
    /// Radial lens distortion coefficients to estimate (§4.2.1.4): 0 = off
    /// (default; the frames are taken as undistorted), 1 = `k1`, 2 = `k1`
    /// and `k2` of [`crate::lens::RadialDistortion`]. Needs `bundle_adjust`.
    pub radial_distortion: usize,
}

impl Default for RegisterParams {
    fn default() -> Self {
        Self {
            reference: 0,
            max_working_width: 720,
            max_corners: 200,
            pyramid_levels: 3,
            inlier_threshold_px: 1.5,
            min_inliers: 40,
            min_link_inliers: 12,
            window: 4,
            max_overlap_distance: 0.6,
            max_candidates: 3,
            relink: true,
            bundle_adjust: true,
            ba_grid: 5,
            ba_iterations: 30,
            parallax_warn_px: 1.0,
            parallax_min_inlier_ratio: 0.6,
            low_overlap_warn: 0.5,
            radial_distortion: 0,
        }
    }
}

/// Upper bounds of the registration's size parameters: far above any useful
/// setting, low enough that no request can make the work unbounded.
const MAX_WORKING_WIDTH: usize = 8192;
const MAX_CORNERS: usize = 20_000;
const MAX_WINDOW: usize = 1000;
const MAX_CANDIDATES: usize = 1000;
const MAX_BA_ITERATIONS: usize = 1000;

impl RegisterParams {
    /// Check every field's range for a video of `frames` frames (the
    /// registration does this first; job adapters call it at submission,
    /// with `usize::MAX` when the frame count is not known yet).
    pub fn validate(&self, frames: usize) -> Result<(), PanoramaError> {
        for (name, v, max) in [
            (
                "max_working_width",
                self.max_working_width,
                MAX_WORKING_WIDTH,
            ),
            ("max_corners", self.max_corners, MAX_CORNERS),
            ("window", self.window, MAX_WINDOW),
            ("max_candidates", self.max_candidates, MAX_CANDIDATES),
            ("ba_iterations", self.ba_iterations, MAX_BA_ITERATIONS),
            ("min_inliers", self.min_inliers, MAX_CORNERS),
        ] {
            if v > max {
                return Err(PanoramaError::invalid(name, format!("≤ {max}"), v));
            }
        }
        for (name, v) in [
            ("parallax_warn_px", self.parallax_warn_px),
            ("parallax_min_inlier_ratio", self.parallax_min_inlier_ratio),
            ("low_overlap_warn", self.low_overlap_warn),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(PanoramaError::invalid(name, "a finite number ≥ 0", v));
            }
        }
        if self.reference >= frames {
            return Err(PanoramaError::invalid(
                "reference",
                format!("0..{frames}"),
                self.reference,
            ));
        }
        if self.max_working_width < 64 {
            return Err(PanoramaError::invalid(
                "max_working_width",
                "≥ 64",
                self.max_working_width,
            ));
        }
        if self.max_corners < 8 {
            return Err(PanoramaError::invalid(
                "max_corners",
                "≥ 8",
                self.max_corners,
            ));
        }
        if !(1..=8).contains(&self.pyramid_levels) {
            return Err(PanoramaError::invalid(
                "pyramid_levels",
                "1..=8",
                self.pyramid_levels,
            ));
        }
        if !(self.inlier_threshold_px.is_finite() && self.inlier_threshold_px > 0.0) {
            return Err(PanoramaError::invalid(
                "inlier_threshold_px",
                "a positive number",
                self.inlier_threshold_px,
            ));
        }
        if self.min_link_inliers < 8 || self.min_inliers < self.min_link_inliers {
            return Err(PanoramaError::invalid(
                "min_inliers",
                "min_inliers ≥ min_link_inliers ≥ 8",
                format!("{} / {}", self.min_inliers, self.min_link_inliers),
            ));
        }
        if self.window == 0 {
            return Err(PanoramaError::invalid("window", "≥ 1", 0));
        }
        if !(self.max_overlap_distance.is_finite() && self.max_overlap_distance >= 0.0) {
            return Err(PanoramaError::invalid(
                "max_overlap_distance",
                "a non-negative number",
                self.max_overlap_distance,
            ));
        }
        if self.max_candidates == 0 {
            return Err(PanoramaError::invalid("max_candidates", "≥ 1", 0));
        }
        if self.ba_grid < 2 || self.ba_grid > 20 {
            return Err(PanoramaError::invalid("ba_grid", "2..=20", self.ba_grid));
        }
        if self.radial_distortion > 2 {
            return Err(PanoramaError::invalid(
                "radial_distortion",
                "0 (off), 1 (k1) or 2 (k1 and k2)",
                self.radial_distortion,
            ));
        }
        if self.radial_distortion > 0 && !self.bundle_adjust {
            return Err(PanoramaError::invalid(
                "radial_distortion",
                "0 when bundle_adjust is off (the lens is estimated in the adjustment)",
                self.radial_distortion,
            ));
        }
        Ok(())
    }
}

/// How a link was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgeKind {
    /// §4.3.2.2 sliding-window link (temporal neighbour).
    Sequential,
    /// §4.3.2.3 topology-dependent link (e.g. a loop back to the reference).
    Relinked,
}

/// A measured link of the topology graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Edge {
    pub from: usize,
    pub to: usize,
    /// Frame `from` → frame `to`, full-resolution pixels, row-major.
    pub homography: [[f64; 3]; 3],
    /// Confidence: RANSAC/LM inliers.
    pub inliers: usize,
    /// Tracked corners offered to RANSAC.
    pub tracked: usize,
    /// Corners of `from` predicted inside `to` and offered to the tracker.
    pub offered: usize,
    /// Inlier RMS transfer error, full-resolution pixels.
    pub rms_px: f64,
    pub kind: EdgeKind,
}

/// The mosaic rectangle in reference coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MosaicBounds {
    pub min: [f64; 2],
    pub max: [f64; 2],
    /// Mosaic pixel = reference pixel + offset.
    pub offset: [f64; 2],
    pub width: u32,
    pub height: u32,
}

/// Bundle-adjustment summary: disagreement of the two routes to the
/// reference (full-resolution px) over the grid points or, with lens
/// estimation, over the links' inlier matches (last adjustment).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BundleReport {
    pub initial_rms_px: f64,
    pub final_rms_px: f64,
    pub iterations: usize,
}

/// The result of [`register`].
#[derive(Debug, Clone)]
pub struct Registration {
    pub reference: usize,
    pub frame_size: (u32, u32),
    /// Frame → reference (full-resolution pixels); `None` for unlinked frames.
    pub homographies: Vec<Option<Matrix3<f64>>>,
    /// The tree solution before bundle adjustment (after re-linking).
    pub tree_homographies: Vec<Option<Matrix3<f64>>>,
    /// The §4.3.2.2 sequential solution.
    pub sequential_homographies: Vec<Option<Matrix3<f64>>>,
    /// Parent of each frame in the final tree (None for the reference/unlinked).
    pub parents: Vec<Option<usize>>,
    /// All accepted links (sequential and re-linked).
    pub edges: Vec<Edge>,
    pub bounds: MosaicBounds,
    pub unlinked: Vec<usize>,
    pub warnings: Vec<String>,
    pub bundle: Option<BundleReport>,
    /// The lens (full-resolution pixels); the identity unless
    /// `radial_distortion > 0`. Every homography acts on pixels undistorted
    /// by it.
    pub lens: RadialDistortion,
}

impl Registration {
    /// Frame `i` → mosaic pixels: `T(offset) H_i`, acting on *undistorted*
    /// frame pixels (see [`Registration::lens`], [`Registration::mosaic_point`]).
    pub fn mosaic_from_frame(&self, i: usize) -> Option<Matrix3<f64>> {
        let o = self.bounds.offset;
        let t = Matrix3::new(1.0, 0.0, o[0], 0.0, 1.0, o[1], 0.0, 0.0, 1.0);
        Some(t * self.homographies.get(i).copied().flatten()?)
    }

    /// Delivered pixel `p` of frame `i` → mosaic pixel (through the lens).
    pub fn mosaic_point(&self, i: usize, p: [f64; 2]) -> Option<[f64; 2]> {
        let q = apply(&self.mosaic_from_frame(i)?, self.lens.undistort(p));
        (q[0].is_finite() && q[1].is_finite()).then_some(q)
    }
}

/// [`register`] over frames in memory (all of one size).
pub fn register_frames(
    frames: &[Frame],
    params: &RegisterParams,
    progress: &dyn Progress,
) -> Result<Registration, PanoramaError> {
    let first = frames.first().ok_or(PanoramaError::TooFewFrames {
        expected: 2,
        got: 0,
    })?;
    if let Some((i, f)) = frames
        .iter()
        .enumerate()
        .find(|(_, f)| f.dimensions() != first.dimensions())
    {
        return Err(PanoramaError::invalid(
            format!("frames[{i}]"),
            format!("{}x{}", first.width(), first.height()),
            format!("{}x{}", f.width(), f.height()),
        ));
    }
    let mut src = MemorySource::borrowed(frames, 25.0)?;
    register(&mut src, params, progress)
}

fn scale_h(h: &Matrix3<f64>, scale: f64) -> Matrix3<f64> {
    // full = S⁻¹ · work · S with S = diag(scale, scale, 1).
    let s = Matrix3::new(scale, 0.0, 0.0, 0.0, scale, 0.0, 0.0, 0.0, 1.0);
    let si = Matrix3::new(1.0 / scale, 0.0, 0.0, 0.0, 1.0 / scale, 0.0, 0.0, 0.0, 1.0);
    let m = si * h * s;
    m / m[(2, 2)]
}

/// Register every frame of `source` to `params.reference` (§4.3.2).
pub fn register(
    source: &mut dyn FrameSource,
    params: &RegisterParams,
    progress: &dyn Progress,
) -> Result<Registration, PanoramaError> {
    let info = source.info().clone();
    let n = info.frame_count as usize;
    if n < 2 {
        return Err(PanoramaError::TooFewFrames {
            expected: 2,
            got: n,
        });
    }
    params.validate(n)?;
    let r = params.reference;
    let mut store =
        features::FeatureStore::read(source, params, &SubProgress::new(progress, 0.0, 0.25))?;
    let lensing = params.radial_distortion > 0;
    // Progress: features 0–0.25, alignment to 0.85 (two passes with a lens), adjustment to 1.
    let pass_end = if lensing { 0.55 } else { 0.85 };
    let mut pass = align_pass(&store, params, r, progress, (0.25, pass_end))?;
    let mut warnings = Vec::new();
    let mut lens_work = store.lens;
    let linked = |tree: &[Option<Matrix3<f64>>]| tree.iter().filter(|h| h.is_some()).count();
    let mut adjusted: Option<(Vec<Option<Matrix3<f64>>>, BundleReport)> = None;
    if lensing && linked(&pass.tree) >= 2 && !pass.edges.is_empty() {
        let size = (store.width, store.height);
        let first = bundle::bundle_adjust_lens(
            &pass.tree,
            &pass.edges,
            r,
            size,
            store.lens,
            params.radial_distortion,
            params.ba_iterations,
            &SubProgress::new(progress, 0.55, 0.6),
        )?;
        if !first.lens.is_plausible() {
            warnings.push(format!(
                "radial distortion estimate k1 = {:.4}, k2 = {:.4} is implausible (|k| > {} or a lens folding over) and was rejected; the frames are taken as undistorted",
                first.lens.k1,
                first.lens.k2,
                crate::lens::MAX_COEFFICIENT
            ));
        } else {
            let corner_shift = (first.lens.k1 + first.lens.k2).abs() * first.lens.radius;
            let mut out = first;
            if corner_shift > 0.25 {
                // Match again through the estimated lens, then adjust jointly again.
                store.lens = out.lens;
                pass = align_pass(&store, params, r, progress, (0.6, 0.9))?;
                if linked(&pass.tree) >= 2 && !pass.edges.is_empty() {
                    let second = bundle::bundle_adjust_lens(
                        &pass.tree,
                        &pass.edges,
                        r,
                        size,
                        out.lens,
                        params.radial_distortion,
                        params.ba_iterations,
                        &SubProgress::new(progress, 0.9, 1.0),
                    )?;
                    if second.lens.is_plausible() {
                        out = second;
                    } else {
                        warnings.push(format!(
                            "radial distortion refinement k1 = {:.4}, k2 = {:.4} is implausible; keeping the first estimate",
                            second.lens.k1, second.lens.k2
                        ));
                    }
                }
            }
            lens_work = out.lens;
            let rep = BundleReport {
                initial_rms_px: out.initial_rms / store.scale,
                final_rms_px: out.final_rms / store.scale,
                iterations: out.iterations,
            };
            adjusted = Some((out.homographies, rep));
        }
    }
    let AlignPass {
        seq,
        tree,
        edges: work_edges,
    } = pass;
    let unlinked: Vec<usize> = (0..n).filter(|&i| tree[i].is_none()).collect();
    if !unlinked.is_empty() {
        warnings.insert(
            0,
            format!(
                "{} of {n} frames could not be linked to the reference and are left out: {:?}",
                unlinked.len(),
                unlinked
            ),
        );
    }
    // Parents: the last accepted edge out of each frame that is in the final tree.
    let mut parents = vec![None; n];
    for e in &work_edges {
        if tree[e.from].is_some() && tree[e.to].is_some() {
            parents[e.from] = Some(e.to);
        }
    }
    parallax_warnings(&work_edges, params, store.scale, &mut warnings);
    let linked = n - unlinked.len();
    let (final_work, bundle) = match adjusted {
        Some((hs, rep)) => (hs, Some(rep)),
        None if params.bundle_adjust && linked >= 2 && !work_edges.is_empty() => {
            let out = bundle::bundle_adjust(
                &tree,
                &work_edges,
                r,
                (store.width, store.height),
                params.ba_grid,
                params.ba_iterations,
                &SubProgress::new(progress, 0.85, 1.0),
            )?;
            let rep = BundleReport {
                initial_rms_px: out.initial_rms / store.scale,
                final_rms_px: out.final_rms / store.scale,
                iterations: out.iterations,
            };
            (out.homographies, Some(rep))
        }
        None => (tree.clone(), None),
    };
    let lens = RadialDistortion::new(lens_work.k1, lens_work.k2, info.width, info.height);
    let to_full = |v: &[Option<Matrix3<f64>>]| -> Vec<Option<Matrix3<f64>>> {
        v.iter()
            .map(|h| h.map(|h| scale_h(&h, store.scale)))
            .collect()
    };
    let homographies = to_full(&final_work);
    let edges = work_edges
        .iter()
        .map(|e| {
            let h = scale_h(&e.fit.h, store.scale);
            Edge {
                from: e.from,
                to: e.to,
                homography: [
                    [h[(0, 0)], h[(0, 1)], h[(0, 2)]],
                    [h[(1, 0)], h[(1, 1)], h[(1, 2)]],
                    [h[(2, 0)], h[(2, 1)], h[(2, 2)]],
                ],
                inliers: e.fit.inliers,
                tracked: e.fit.tracked,
                offered: e.fit.offered,
                rms_px: e.fit.rms_px / store.scale,
                kind: e.kind,
            }
        })
        .collect();
    let bounds = mosaic_bounds(&homographies, info.width, info.height, &lens)?;
    if let Some(w) = overlap_warning(&homographies, info.width, info.height, params) {
        warnings.push(w);
    }
    for w in &warnings {
        progress.warn(w);
    }
    Ok(Registration {
        reference: r,
        frame_size: (info.width, info.height),
        homographies,
        tree_homographies: to_full(&tree),
        sequential_homographies: to_full(&seq),
        parents,
        edges,
        bounds,
        unlinked,
        warnings,
        bundle,
        lens,
    })
}

/// The homographies of one run of steps 1–3 (working coordinates).
struct AlignPass {
    seq: Vec<Option<Matrix3<f64>>>,
    tree: Vec<Option<Matrix3<f64>>>,
    edges: Vec<align::WorkEdge>,
}

/// §4.3.2.2 then (unless `relink` is off) §4.3.2.3, with `store.lens`.
fn align_pass(
    store: &features::FeatureStore,
    params: &RegisterParams,
    r: usize,
    progress: &dyn Progress,
    span: (f64, f64),
) -> Result<AlignPass, PanoramaError> {
    let mid = span.0 + (span.1 - span.0) * 0.4;
    let mut edges = Vec::new();
    let seq = align::sequential(
        store,
        params,
        r,
        &SubProgress::new(progress, span.0, mid),
        &mut edges,
    )?;
    let tree = if params.relink {
        let seq_edges = edges.clone();
        align::relink(
            store,
            params,
            r,
            &seq,
            &seq_edges,
            &SubProgress::new(progress, mid, span.1),
            &mut edges,
        )?
    } else {
        seq.clone()
    };
    Ok(AlignPass { seq, tree, edges })
}

/// Warn when accepted links fit a homography poorly: a large median inlier
/// RMS, or a low median inlier ratio (many tracks moving inconsistently, as
/// with parallax from camera translation).
fn parallax_warnings(
    edges: &[align::WorkEdge],
    params: &RegisterParams,
    scale: f64,
    warnings: &mut Vec<String>,
) {
    let median = |mut v: Vec<f64>| -> Option<f64> {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    };
    if let Some(med) = median(edges.iter().map(|e| e.fit.rms_px).collect()) {
        if med > params.parallax_warn_px {
            warnings.push(format!(
                "median link residual {:.2} px exceeds {:.2} px: parallax or camera translation; a homography model may not fit{}",
                med / scale,
                params.parallax_warn_px / scale,
                if params.radial_distortion == 0 {
                    " (or lens distortion: try radial_distortion)"
                } else {
                    ""
                }
            ));
        }
    }
    // Longer baselines show parallax better: prefer the re-linked edges.
    let relinked: Vec<&align::WorkEdge> = edges
        .iter()
        .filter(|e| e.kind == EdgeKind::Relinked)
        .collect();
    let pool: Vec<&align::WorkEdge> = if relinked.is_empty() {
        edges.iter().collect()
    } else {
        relinked
    };
    let ratios = pool
        .iter()
        .map(|e| e.fit.inliers as f64 / e.fit.offered.max(1) as f64)
        .collect();
    if let Some(med) = median(ratios) {
        if med < params.parallax_min_inlier_ratio {
            warnings.push(format!(
                "only {:.0} % of corners track consistently with the links' homographies (median): parallax, camera translation or large moving objects",
                100.0 * med
            ));
        }
    }
}

/// Warn when consecutive registered frames overlap by less than
/// `low_overlap_warn` (the smallest overlap and where it is).
fn overlap_warning(
    homographies: &[Option<Matrix3<f64>>],
    width: u32,
    height: u32,
    params: &RegisterParams,
) -> Option<String> {
    let (i, ov) = homographies
        .windows(2)
        .enumerate()
        .filter_map(|(i, p)| {
            Some((
                i,
                frame_overlap(p[0].as_ref()?, p[1].as_ref()?, width, height),
            ))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    (ov < params.low_overlap_warn).then(|| {
        format!(
            "low overlap: frames {i} and {} share only {:.0} % of their area (below {:.0} %): the camera pans fast for the frame rate, links rest on few common corners and the registration may drift or break",
            i + 1,
            100.0 * ov,
            100.0 * params.low_overlap_warn
        )
    })
}

/// Bounding box of all registered frame footprints in the reference plane
/// (frame borders undistorted by `lens`, then mapped by the homographies).
pub fn mosaic_bounds(
    homographies: &[Option<Matrix3<f64>>],
    width: u32,
    height: u32,
    lens: &RadialDistortion,
) -> Result<MosaicBounds, PanoramaError> {
    let (w, h) = (width as f64, height as f64);
    let border: Vec<[f64; 2]> = lens
        .border_points(w, h, 16)
        .into_iter()
        .map(|p| lens.undistort(p))
        .collect();
    let (mut min, mut max) = ([f64::MAX; 2], [f64::MIN; 2]);
    for hm in homographies.iter().flatten() {
        for &c in &border {
            let q = apply(hm, c);
            if !(q[0].is_finite() && q[1].is_finite()) {
                continue;
            }
            for k in 0..2 {
                min[k] = min[k].min(q[k]);
                max[k] = max[k].max(q[k]);
            }
        }
    }
    if min[0] > max[0] {
        return Err(PanoramaError::TooFewFrames {
            expected: 1,
            got: 0,
        });
    }
    let offset = [-min[0].floor(), -min[1].floor()];
    let mw = (max[0].ceil() + offset[0]) as u64 + 1;
    let mh = (max[1].ceil() + offset[1]) as u64 + 1;
    if mw * mh > 1 << 28 {
        return Err(PanoramaError::invalid(
            "mosaic size",
            "≤ 2^28 pixels (a diverging registration?)",
            format!("{mw}x{mh}"),
        ));
    }
    Ok(MosaicBounds {
        min,
        max,
        offset,
        width: mw as u32,
        height: mh as u32,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use vsynth_core::NoProgress;
    use vsynth_scenes::camera::{CameraSceneParams, CameraWorld};

    fn small_scene(frames: usize) -> CameraSceneParams {
        CameraSceneParams {
            width: 320,
            height: 180,
            frames,
            ..CameraSceneParams::default()
        }
    }

    fn render(p: &CameraSceneParams) -> (CameraWorld, Vec<Frame>) {
        let world = CameraWorld::new(p).unwrap();
        let frames = world.frames();
        (world, frames)
    }

    #[test]
    fn a_looping_pan_is_registered_to_subpixel_accuracy_with_direct_links_to_the_reference() {
        let p = small_scene(48);
        let (world, frames) = render(&p);
        let reg = register_frames(&frames, &RegisterParams::default(), &NoProgress).unwrap();
        assert!(reg.unlinked.is_empty(), "{:?}", reg.warnings);
        let (rms, worst) =
            crate::accuracy::registration_error(&reg.homographies, world.homographies(), 320, 180);
        let (tree, _) = crate::accuracy::registration_error(
            &reg.tree_homographies,
            world.homographies(),
            320,
            180,
        );
        eprintln!(
            "rms {rms:.3} worst {worst:.3} tree {tree:.3} bundle {:?}",
            reg.bundle
        );
        assert!(rms < 0.5, "rms {rms}");
        assert!(worst < 1.5, "worst {worst}");
        // The path comes back to the reference view: some frames link to it directly.
        assert!(reg
            .edges
            .iter()
            .any(|e| e.kind == EdgeKind::Relinked && e.to == 0 && e.from > 15));
        assert!(reg.bounds.width > 320 && reg.bounds.height >= 180);
        // Actors and the pond are not mistaken for parallax.
        assert!(reg.warnings.is_empty(), "{:?}", reg.warnings);
        let topo = render_topology(&reg, None, 400);
        assert!(topo.pixels().any(|p| p.0 == [40, 230, 60]));
        assert!(encode_png(&topo)
            .unwrap()
            .starts_with(&[0x89, b'P', b'N', b'G']));
    }

    /// Register `frames` of a loop seen through the lens `k1`, with `coefficients` estimated;
    /// returns the registration and its error in undistorted reference pixels.
    fn lens_run(frames: usize, k1: f64, k2: f64, coefficients: usize) -> (Registration, f64) {
        let p = CameraSceneParams {
            radial_k1: k1,
            radial_k2: k2,
            ..small_scene(frames)
        };
        let (world, frames) = render(&p);
        let params = RegisterParams {
            radial_distortion: coefficients,
            ..RegisterParams::default()
        };
        let t = std::time::Instant::now();
        let reg = register_frames(&frames, &params, &NoProgress).unwrap();
        let truth = RadialDistortion::new(k1, k2, 320, 180);
        let (rms, worst) = crate::accuracy::registration_error_with_lens(
            &reg.homographies,
            &reg.lens,
            world.homographies(),
            &truth,
            320,
            180,
        );
        eprintln!(
            "k1, k2 truth {k1}, {k2}; coefficients {coefficients}: estimate k1 {:.4} k2 {:.4}, reg rms {rms:.3} worst {worst:.3} px, unlinked {:?}, {:.1} s, bundle {:?}, warnings {:?}",
            reg.lens.k1,
            reg.lens.k2,
            reg.unlinked,
            t.elapsed().as_secs_f64(),
            reg.bundle,
            reg.warnings
        );
        (reg, rms)
    }

    #[test]
    fn a_distorted_loop_is_registered_far_better_when_k1_is_estimated_and_k1_is_recovered() {
        let k1 = 0.1;
        let (off, rms_off) = lens_run(48, k1, 0.0, 0);
        let (on, rms_on) = lens_run(48, k1, 0.0, 1);
        assert!(off.lens.is_identity());
        assert!((on.lens.k1 - k1).abs() < 0.01, "k1 {} vs {k1}", on.lens.k1);
        assert_eq!(on.lens.k2, 0.0);
        assert!(on.unlinked.is_empty(), "{:?}", on.warnings);
        assert!(rms_on < 0.5, "rms with the lens {rms_on}");
        assert!(
            rms_on < 0.1 * rms_off,
            "{rms_on} vs {rms_off} without the lens"
        );
    }

    #[test]
    fn two_coefficients_recover_a_lens_with_an_r4_term() {
        let (k1, k2) = (0.06, 0.05);
        let (on, rms_on) = lens_run(48, k1, k2, 2);
        let (one, rms_one) = lens_run(48, k1, k2, 1);
        // k1 and k2 trade off against each other; the corner displacement
        // (k1 + k2) and the mid-radius one (k1/4 + k2/16) are what matter.
        let corner = on.lens.k1 + on.lens.k2;
        let mid = on.lens.k1 / 4.0 + on.lens.k2 / 16.0;
        assert!((corner - (k1 + k2)).abs() < 0.01, "{:?}", on.lens);
        assert!(
            (mid - (k1 / 4.0 + k2 / 16.0)).abs() < 0.004,
            "{:?}",
            on.lens
        );
        assert!(rms_on < 0.5, "{rms_on}");
        assert!(
            rms_on <= rms_one + 0.05,
            "{rms_on} vs {rms_one} with k1 only"
        );
        assert!(one.lens.k1 > 0.05, "{:?}", one.lens);
    }

    #[test]
    fn on_an_undistorted_loop_the_lens_estimate_stays_near_zero_and_costs_no_accuracy() {
        let (off, rms_off) = lens_run(48, 0.0, 0.0, 0);
        let (on, rms_on) = lens_run(48, 0.0, 0.0, 1);
        assert!(off.lens.is_identity());
        assert!(on.lens.k1.abs() < 0.003, "{:?}", on.lens);
        assert!(rms_on < rms_off + 0.03, "{rms_on} vs {rms_off}");
        let (two, rms_two) = lens_run(48, 0.0, 0.0, 2);
        assert!((two.lens.k1 + two.lens.k2).abs() < 0.003, "{:?}", two.lens);
        assert!(
            two.lens.k1.abs() < 0.01 && two.lens.k2.abs() < 0.01,
            "{:?}",
            two.lens
        );
        assert!(rms_two < rms_off + 0.1, "{rms_two} vs {rms_off}");
    }

    #[test]
    fn an_unrelated_frame_is_reported_unlinked_and_the_rest_is_kept() {
        let p = CameraSceneParams {
            loops: 0.15,
            ..small_scene(12)
        };
        let (world, mut frames) = render(&p);
        // Frame 11 (the last) shows something else entirely.
        let mut s = 99u32;
        frames[11] = Frame::from_fn(320, 180, |_, _| {
            s = s.wrapping_mul(1664525).wrapping_add(1013904223);
            image::Rgb([(s >> 24) as u8, (s >> 16) as u8, (s >> 8) as u8])
        });
        let reg = register_frames(&frames, &RegisterParams::default(), &NoProgress).unwrap();
        assert_eq!(reg.unlinked, vec![11]);
        assert!(reg.homographies[11].is_none());
        assert!(reg
            .warnings
            .iter()
            .any(|w| w.contains("could not be linked")));
        let (rms, _) =
            crate::accuracy::registration_error(&reg.homographies, world.homographies(), 320, 180);
        assert!(rms < 0.5, "{rms}");
    }

    #[test]
    fn fewer_than_two_frames_or_a_bad_reference_are_errors() {
        let f = Frame::new(64, 64);
        assert!(matches!(
            register_frames(
                std::slice::from_ref(&f),
                &RegisterParams::default(),
                &NoProgress
            ),
            Err(PanoramaError::TooFewFrames { .. })
        ));
        let bad = RegisterParams {
            reference: 5,
            ..RegisterParams::default()
        };
        let e = register_frames(&[f.clone(), f.clone()], &bad, &NoProgress).unwrap_err();
        assert!(e.to_string().contains("reference"), "{e}");
        for bad in [
            RegisterParams {
                radial_distortion: 3,
                ..RegisterParams::default()
            },
            RegisterParams {
                radial_distortion: 1,
                bundle_adjust: false,
                ..RegisterParams::default()
            },
        ] {
            let e = register_frames(&[f.clone(), f.clone()], &bad, &NoProgress).unwrap_err();
            assert!(
                matches!(&e, PanoramaError::InvalidInput { field, .. } if field == "radial_distortion"),
                "{e}"
            );
        }
    }

    #[test]
    fn two_layers_moving_apart_trigger_a_parallax_warning() {
        // A middle band and the outer bands of a textured scene translate in opposite
        // directions, as near and far layers do under camera translation.
        let tex = |x: f64, y: f64| {
            let v = 0.5
                + 0.25 * (x * 0.37).sin() * (y * 0.29).cos()
                + 0.2 * ((x + 2.0 * y) * 0.13).sin();
            let g = if ((x / 9.0).floor() + (y / 7.0).floor()) as i64 % 3 == 0 {
                0.3
            } else {
                0.0
            };
            ((v + g).clamp(0.0, 1.0) * 255.0) as u8
        };
        let frames: Vec<Frame> = (0..8)
            .map(|i| {
                Frame::from_fn(240, 160, |x, y| {
                    let dx = if (60..180).contains(&x) {
                        2.0 * i as f64
                    } else {
                        -2.0 * i as f64
                    };
                    let v = tex(x as f64 + dx, y as f64);
                    image::Rgb([v, v, v])
                })
            })
            .collect();
        let reg = register_frames(&frames, &RegisterParams::default(), &NoProgress).unwrap();
        assert!(
            reg.warnings.iter().any(|w| w.contains("parallax")),
            "{:?}",
            reg.warnings
        );
    }
    #[test]
    fn a_fast_pan_warns_of_low_overlap_and_a_slow_one_does_not() {
        // Homographies of a pan translating `step` px per frame of 320×180.
        let pan = |step: f64| -> Vec<Option<Matrix3<f64>>> {
            (0..6)
                .map(|i| {
                    let dx = step * i as f64;
                    Some(Matrix3::new(1.0, 0.0, dx, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0))
                })
                .collect()
        };
        let p = RegisterParams::default();
        let fast = overlap_warning(&pan(176.0), 320, 180, &p);
        assert!(
            fast.as_ref().is_some_and(|w| w.contains("low overlap")),
            "{fast:?}"
        );
        assert_eq!(overlap_warning(&pan(40.0), 320, 180, &p), None);
        // Unlinked frames are not compared (they have their own warning).
        let mut gaps = pan(40.0);
        gaps[2] = None;
        assert_eq!(overlap_warning(&gaps, 320, 180, &p), None);
        // The measure itself: a 40 px shift of a 320 px frame keeps 7/8 of it.
        let t = |dx: f64| Matrix3::new(1.0, 0.0, dx, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!((frame_overlap(&t(0.0), &t(40.0), 320, 180) - 0.875).abs() < 0.05);
        assert_eq!(frame_overlap(&t(0.0), &t(400.0), 320, 180), 0.0);
    }

    /// The fast-pan clip registered for real; `(warnings, registered
    /// overlaps of consecutive frames, true overlaps)`.
    fn register_fast_pan(last_step: f64) -> (Vec<String>, Vec<f64>, Vec<f64>) {
        use vsynth_scenes::fast_pan::{FastPan, FastPanParams};
        let scene = FastPan::new(&FastPanParams {
            last_step,
            ..FastPanParams::default()
        })
        .unwrap();
        let reg = register_frames(&scene.frames, &RegisterParams::default(), &NoProgress).unwrap();
        assert!(reg.unlinked.is_empty(), "unlinked {:?}", reg.unlinked);
        let (w, h) = (scene.params.width, scene.params.height);
        let measured = reg
            .homographies
            .windows(2)
            .map(|p| match (p[0].as_ref(), p[1].as_ref()) {
                (Some(a), Some(b)) => frame_overlap(a, b, w, h),
                _ => 0.0,
            })
            .collect();
        (reg.warnings, measured, scene.overlaps)
    }

    #[test]
    fn registering_a_pan_whose_last_frames_barely_overlap_warns_of_low_overlap() {
        let (warnings, measured, truth) = register_fast_pan(0.6);
        // The scene does what it claims: the last pair shares well under half.
        let min_true = truth.iter().copied().fold(1.0, f64::min);
        assert!(min_true < 0.45, "true overlaps {truth:?}");
        // The registration found the same geometry (no guessing from a broken chain)…
        for (m, t) in measured.iter().zip(&truth) {
            assert!(
                (m - t).abs() <= 0.03,
                "registered {measured:?} vs true {truth:?}"
            );
        }
        // …and says so, naming a pair that truly shares less than half.
        let w = warnings
            .iter()
            .find(|w| w.contains("low overlap"))
            .unwrap_or_else(|| panic!("no low-overlap warning in {warnings:?}"));
        let named: Vec<usize> = (0..truth.len())
            .filter(|&i| w.contains(&format!("frames {i} and {} share", i + 1)))
            .collect();
        assert!(
            named.len() == 1 && truth[named[0]] < 0.5,
            "{w} (true overlaps {truth:?})"
        );
    }

    #[test]
    fn registering_the_same_pan_at_a_moderate_speed_does_not_warn_of_low_overlap() {
        let (warnings, measured, truth) = register_fast_pan(0.3);
        let min_true = truth.iter().copied().fold(1.0, f64::min);
        assert!(min_true > 0.6, "true overlaps {truth:?}");
        for (m, t) in measured.iter().zip(&truth) {
            assert!(
                (m - t).abs() <= 0.03,
                "registered {measured:?} vs true {truth:?}"
            );
        }
        assert!(
            !warnings.iter().any(|w| w.contains("low overlap")),
            "{warnings:?}"
        );
    }
}
