//! The analysis stage (thesis §2.3.1): background (§2.3.1.1), occlusion map
//! (§2.3.1.2), per-vehicle trajectories (eq. 2.1) and masks (§2.3.1.3),
//! sprites, shadow maps and the PCA appearance model with autoregressive
//! completion (§2.3.1.4). Frames where a vehicle's window is cut by the image
//! border or its mask covers static (occluder) pixels are left out of the PCA.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vsynth_core::background::{temporal_median, MedianParams};
use vsynth_core::geometry::{point_in_polygon, polygon_bounds, rasterize_coverage_region, Point};
use vsynth_core::progress::SubProgress;
use vsynth_core::video::FrameSource;
use vsynth_core::{Frame, Progress};

use crate::annotation::{validate_annotations, Rect, VehicleAnnotation};
use crate::extract::{make_shadow, make_sprite, Rgb3, WindowMap};
use crate::masks::{
    equalize_polygons, interpolate_polygon, soft_mask, to_image_coords, to_window_coords,
};
use crate::model::{
    build_vector, quantise, round_f16, split_vector, window_poly_to_sprite, VehicleModel,
};
use crate::occlusion::{occlusion_map, OcclusionMap, OcclusionParams};
use crate::pca::{self, Keep};
use crate::scene::{Road, Scene, SceneStats};
use crate::trajectory::WindowTrajectory;
use crate::TrafficError;
use vsynth_core::progress::checkpoint;

mod edited_occlusion;
#[cfg(test)]
mod test_clip;

pub use edited_occlusion::analyze_with_occlusion_image;

/// Most PCA components [`AnalyzeParams::components`] may ask for.
pub const MAX_COMPONENTS: usize = 1000;

/// Parameters of [`analyze`].
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AnalyzeParams {
    /// Temporal-median background settings.
    #[cfg_attr(feature = "schema", schema(default))]
    pub background: MedianParams,
    /// Occlusion-map settings (threshold T = 0.012).
    #[cfg_attr(feature = "schema", schema(default))]
    pub occlusion: OcclusionParams,
    /// Number of PCA components kept (k).
    pub components: usize,
    /// Optional energy fraction (0..1]: keep the fewest components reaching it (capped by `components`).
    pub energy: Option<f64>,
    /// RMS error (8-bit levels) the quantisation of the stored basis may add to a
    /// reconstruction; smaller = bigger models.
    pub quantisation_levels: f64,
    /// Longest side of the common sprite size (the largest window is scaled down to it).
    pub max_sprite_side: usize,
    /// Gaussian σ (sprite pixels) softening the rasterised masks.
    pub mask_softness: f32,
    /// Weight of mask vertex coordinates (sprite pixels) in the PCA vector.
    pub vertex_scale: f32,
    /// Most vertices of the equalised mask polygons.
    pub max_vertices: usize,
    /// A frame is left out of the PCA when more than this fraction of its mask covers static pixels.
    pub max_occluded_fraction: f64,
    /// Extend each vehicle's span by this many frames before its first and after its last keyframe
    /// (those frames are observed when fully visible, else extrapolated).
    pub extend_frames: u64,
    /// Highest autoregressive order tried (chosen by SBC).
    pub ar_max_order: usize,
    /// Extrapolated coefficients are clamped to the observed range widened by this fraction.
    pub ar_slack: f64,
    /// Horizon row; None = estimated from the trajectories.
    pub horizon_y: Option<f64>,
    /// Focal length in pixels; None = image width.
    pub focal_px: Option<f64>,
    /// Camera height above the road, metres (scales gaps for car following).
    pub camera_height_m: f64,
    /// All or nothing: any vehicle whose trajectory (eq. 2.1) or model cannot be fitted
    /// fails the whole analysis. When false (the default) such a vehicle falls back to a
    /// piecewise-linear path through its keyframes, or is skipped with a warning naming it.
    #[serde(default)]
    pub strict: bool,
}

impl Default for AnalyzeParams {
    fn default() -> Self {
        Self {
            background: MedianParams::default(),
            occlusion: OcclusionParams::default(),
            components: 20,
            energy: None,
            quantisation_levels: 3.5,
            max_sprite_side: 128,
            mask_softness: 0.7,
            vertex_scale: 0.05,
            max_vertices: 96,
            max_occluded_fraction: 0.03,
            extend_frames: 0,
            ar_max_order: 6,
            ar_slack: 0.25,
            horizon_y: None,
            focal_px: None,
            camera_height_m: 6.0,
            strict: false,
        }
    }
}

impl AnalyzeParams {
    /// Check the settings (the server calls this at submission).
    pub fn validate(&self) -> Result<(), TrafficError> {
        if !(1..=MAX_COMPONENTS).contains(&self.components) {
            return Err(TrafficError::invalid(
                "components",
                format!("1..={MAX_COMPONENTS}"),
                self.components,
            ));
        }
        // Upper bounds on the counts: each sizes an allocation or a loop.
        for (name, v, max) in [
            ("max_sprite_side", self.max_sprite_side as u64, 4096),
            ("max_vertices", self.max_vertices as u64, 4096),
            ("extend_frames", self.extend_frames, 1_000_000),
            ("ar_max_order", self.ar_max_order as u64, 64),
        ] {
            if v > max {
                return Err(TrafficError::invalid(name, format!("at most {max}"), v));
            }
        }
        for (name, v) in [("horizon_y", self.horizon_y), ("focal_px", self.focal_px)] {
            if let Some(v) = v {
                if !(v.is_finite() && v.abs() <= 1e6) {
                    return Err(TrafficError::invalid(name, "a finite number of pixels", v));
                }
            }
        }
        if !(self.ar_slack.is_finite() && (0.0..=100.0).contains(&self.ar_slack)) {
            return Err(TrafficError::invalid("ar_slack", "0..=100", self.ar_slack));
        }
        if let Some(e) = self.energy {
            if !(e > 0.0 && e <= 1.0) {
                return Err(TrafficError::invalid("energy", "a fraction in (0, 1]", e));
            }
        }
        if !(self.quantisation_levels > 0.0 && self.quantisation_levels <= 64.0) {
            return Err(TrafficError::invalid(
                "quantisation_levels",
                "a number of 8-bit levels in (0, 64]",
                self.quantisation_levels,
            ));
        }
        if self.max_sprite_side < 4 {
            return Err(TrafficError::invalid(
                "max_sprite_side",
                "at least 4",
                self.max_sprite_side,
            ));
        }
        if !(self.mask_softness >= 0.0 && self.mask_softness < 20.0) {
            return Err(TrafficError::invalid(
                "mask_softness",
                "0..20",
                self.mask_softness,
            ));
        }
        if !(self.vertex_scale > 0.0 && self.vertex_scale <= 1e6) {
            return Err(TrafficError::invalid(
                "vertex_scale",
                "a positive number",
                self.vertex_scale,
            ));
        }
        if self.max_vertices < 3 {
            return Err(TrafficError::invalid(
                "max_vertices",
                "at least 3",
                self.max_vertices,
            ));
        }
        if !(0.0..=1.0).contains(&self.max_occluded_fraction) {
            return Err(TrafficError::invalid(
                "max_occluded_fraction",
                "0..1",
                self.max_occluded_fraction,
            ));
        }
        if !(self.camera_height_m > 0.0 && self.camera_height_m.is_finite()) {
            return Err(TrafficError::invalid(
                "camera_height_m",
                "a positive number",
                self.camera_height_m,
            ));
        }
        Ok(())
    }
}

/// Analyse `source`: temporal-median background, occlusion map, then every vehicle.
pub fn analyze(
    source: &mut dyn FrameSource,
    vehicles: &[VehicleAnnotation],
    params: &AnalyzeParams,
    progress: &dyn Progress,
) -> Result<Scene, TrafficError> {
    params.validate()?;
    let info = source.info().clone();
    validate_annotations(vehicles, info.width, info.height, info.frame_count)?;
    let bg = temporal_median(
        source,
        &params.background,
        &SubProgress::new(progress, 0.0, 0.3),
    )?;
    analyze_with_background(
        source,
        &bg,
        None,
        vehicles,
        params,
        &SubProgress::new(progress, 0.3, 1.0),
    )
}

/// A vehicle's plan: everything known before the pixels are read.
struct Plan {
    name: String,
    first: i64,
    last: i64,
    traj: WindowTrajectory,
    w: usize,
    h: usize,
    windows: Vec<Rect>,
    polys: Vec<Vec<Point>>,
    observed: Vec<bool>,
    front_row: Vec<f32>,
    mask_width: Vec<f32>,
    samples: Vec<Vec<f32>>,
    raw_bytes: u64,
}

/// Analyse with a known background and optionally a given (e.g. user-edited) occlusion map.
pub fn analyze_with_background(
    source: &mut dyn FrameSource,
    background: &Frame,
    occlusion: Option<OcclusionMap>,
    vehicles: &[VehicleAnnotation],
    params: &AnalyzeParams,
    progress: &dyn Progress,
) -> Result<Scene, TrafficError> {
    let started = std::time::Instant::now();
    params.validate()?;
    let info = source.info().clone();
    validate_annotations(vehicles, info.width, info.height, info.frame_count)?;
    if background.dimensions() != (info.width, info.height) {
        return Err(TrafficError::invalid(
            "background",
            format!("{}x{}", info.width, info.height),
            format!("{}x{}", background.width(), background.height()),
        ));
    }
    let occ = match occlusion {
        Some(o) => {
            if (o.width, o.height) != (info.width, info.height) {
                return Err(TrafficError::invalid(
                    "occlusion_map",
                    format!("{}x{}", info.width, info.height),
                    format!("{}x{}", o.width, o.height),
                ));
            }
            o
        }
        None => occlusion_map(
            source,
            background,
            &params.occlusion,
            &SubProgress::new(progress, 0.0, 0.3),
        )?,
    };
    // Per vehicle: a plan, or (unless strict) a warning saying why it was left out.
    let mut warnings = Vec::new();
    let mut plans = Vec::with_capacity(vehicles.len());
    let mut kept: Vec<usize> = Vec::with_capacity(vehicles.len());
    for (i, v) in vehicles.iter().enumerate() {
        match plan_vehicle(i, v, &occ, params, info.frame_count, &mut warnings) {
            Ok(p) => {
                plans.push(p);
                kept.push(i);
            }
            Err(e) if !params.strict && is_per_vehicle(&e) => {
                warnings.push(format!("vehicle {} skipped: {e}", v.name(i)));
            }
            Err(e) => return Err(e),
        }
    }
    for w in &warnings {
        progress.warn(w);
    }
    let mut warnings = Vec::new();
    if plans.is_empty() {
        return Err(no_vehicle_left(vehicles.len()));
    }

    exclude_overlaps(&mut plans, params);

    // One pass over the frames: every vehicle observed in a frame samples it.
    let t_min = plans.iter().map(|p| p.first).min().unwrap_or(0);
    let t_max = plans.iter().map(|p| p.last).max().unwrap_or(-1);
    for t in t_min..=t_max {
        let wanted = plans
            .iter()
            .any(|p| t >= p.first && t <= p.last && p.observed[(t - p.first) as usize]);
        if !wanted {
            continue;
        }
        checkpoint(progress)?;
        let frame = source.frame(t as u64)?;
        // The other vehicles' image polygons in this frame: their pixels must not enter a
        // neighbour's shadow map (they would reappear as ghosts wherever it is drawn).
        let here: Vec<(usize, Vec<Point>)> = plans
            .iter()
            .enumerate()
            .filter(|(_, p)| t >= p.first && t <= p.last)
            .map(|(j, p)| {
                let i = (t - p.first) as usize;
                (j, to_image_coords(&p.polys[i], &p.windows[i]))
            })
            .collect();
        plans.par_iter_mut().enumerate().for_each(|(pi, p)| {
            if t < p.first || t > p.last || !p.observed[(t - p.first) as usize] {
                return;
            }
            let i = (t - p.first) as usize;
            let map = WindowMap {
                window: p.windows[i],
                w: p.w,
                h: p.h,
            };
            let content = sample_window(&frame, &map);
            let bgw = sample_window(background, &map);
            let mask = soft_mask(
                &window_poly_to_sprite(&p.polys[i], p.w, p.h),
                p.w,
                p.h,
                params.mask_softness,
            );
            let sigma = (p.w.max(p.h) as f32 / 6.0).max(1.0);
            let sprite = make_sprite(&content, &mask, sigma);
            let mut shadow = make_shadow(&content, &bgw, &mask);
            let others: Vec<Vec<Point>> = here
                .iter()
                .filter(|(j, q)| *j != pi && overlaps(q, &map.window))
                .map(|(_, q)| {
                    q.iter()
                        .map(|v| {
                            let (sx, sy) = map.to_sprite(v[0], v[1]);
                            [sx, sy]
                        })
                        .collect()
                })
                .collect();
            if !others.is_empty() {
                // Dilate by about a source pixel (soft edge) plus the mask softness.
                let grow = (p.w as f64 / map.window.width()).max(1.0) as f32;
                for q in &others {
                    let cover = soft_mask(q, p.w, p.h, params.mask_softness + grow);
                    for plane in shadow.iter_mut() {
                        for (s, c) in plane.data.iter_mut().zip(&cover.data) {
                            if *c > 0.02 {
                                *s = 1.0;
                            }
                        }
                    }
                }
            }
            p.samples.push(build_vector(
                &p.polys[i],
                &map,
                params.vertex_scale,
                &sprite,
                &shadow,
            ));
        });
        progress.report(
            "analysis: sampling",
            0.3 + 0.5 * (t - t_min) as f64 / (t_max - t_min + 1) as f64,
            "",
        );
    }
    checkpoint(progress)?;
    progress.report("analysis: PCA", 0.85, "");
    let built: Vec<Result<VehicleModel, TrafficError>> = plans
        .into_par_iter()
        .map(|p| build_model(p, background, params))
        .collect();
    let mut models = Vec::with_capacity(built.len());
    let mut annotations = Vec::with_capacity(built.len());
    for (m, &i) in built.into_iter().zip(&kept) {
        match m {
            Ok(m) => {
                models.push(m);
                annotations.push(vehicles[i].clone());
            }
            Err(e) if !params.strict && is_per_vehicle(&e) => {
                warnings.push(format!("vehicle {} skipped: {e}", vehicles[i].name(i)));
            }
            Err(e) => return Err(e),
        }
    }
    for w in &warnings {
        progress.warn(w);
    }
    if models.is_empty() {
        return Err(no_vehicle_left(vehicles.len()));
    }
    let road = assign_lanes(&mut models, &annotations, params, info.width, info.height);
    let (background_png, occlusion_png) = Scene::encode_images(background, &occ)?;
    let raw: u64 = models.iter().map(|m| m.raw_window_bytes).sum();
    let mb: u64 = models.iter().map(|m| m.model_bytes()).sum();
    let mean_psnr =
        models.iter().map(|m| m.recon_psnr_db).sum::<f64>() / models.len().max(1) as f64;
    progress.report("analysis", 1.0, "done");
    Ok(Scene {
        width: info.width,
        height: info.height,
        fps: info.fps,
        frame_count: info.frame_count,
        background_png,
        occlusion_png,
        road,
        vehicles: models,
        stats: SceneStats {
            raw_window_bytes: raw,
            model_bytes: mb,
            compression_ratio: mb as f64 / raw.max(1) as f64,
            analyze_seconds: started.elapsed().as_secs_f64(),
            mean_recon_psnr_db: mean_psnr,
        },
    })
}

#[inline]
fn catmull_rom(t: f32) -> [f32; 4] {
    let (t2, t3) = (t * t, t * t * t);
    [
        0.5 * (-t3 + 2.0 * t2 - t),
        0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
        0.5 * (-3.0 * t3 + 4.0 * t2 + t),
        0.5 * (t3 - t2),
    ]
}

/// Catmull–Rom bicubic RGB sample (clamped to the border and to 0..1); sharper than
/// bilinear, so sprites lose less detail when resampled to the common size.
pub fn sample_rgb_cubic(f: &Frame, x: f64, y: f64) -> [f32; 3] {
    let (w, h) = (f.width() as i64, f.height() as i64);
    let (x0, y0) = (x.floor(), y.floor());
    let wx = catmull_rom((x - x0) as f32);
    let wy = catmull_rom((y - y0) as f32);
    let (xi, yi) = (x0 as i64, y0 as i64);
    let raw = f.as_raw();
    let mut out = [0f32; 3];
    for (dj, wyj) in wy.iter().enumerate() {
        let yy = (yi + dj as i64 - 1).clamp(0, h - 1);
        for (di, wxi) in wx.iter().enumerate() {
            let xx = (xi + di as i64 - 1).clamp(0, w - 1);
            let o = 3 * (yy * w + xx) as usize;
            let wgt = wyj * wxi;
            for c in 0..3 {
                out[c] += wgt * raw[o + c] as f32;
            }
        }
    }
    out.map(|v| (v / 255.0).clamp(0.0, 1.0))
}

/// Resample a window of a frame to the map's sprite size (bicubic).
pub fn sample_window(f: &Frame, map: &WindowMap) -> Rgb3 {
    let mut out: Rgb3 =
        std::array::from_fn(|_| vsynth_core::imgproc::Plane::new(map.w, map.h, 0.0));
    for j in 0..map.h {
        for i in 0..map.w {
            let (x, y) = map.to_image(i as f64, j as f64);
            let v = sample_rgb_cubic(f, x, y);
            for c in 0..3 {
                out[c].data[j * map.w + i] = v[c];
            }
        }
    }
    out
}

/// Fraction of a polygon's coverage that falls on static pixels of the occlusion map.
pub fn occluded_fraction(poly: &[Point], occ: &OcclusionMap) -> f64 {
    let Some(b) = polygon_bounds(poly) else {
        return 1.0;
    };
    let x0 = b.0.floor() as i64 - 1;
    let y0 = b.1.floor() as i64 - 1;
    let w = (b.2.ceil() as i64 + 2 - x0).max(1) as usize;
    let h = (b.3.ceil() as i64 + 2 - y0).max(1) as usize;
    let cov = rasterize_coverage_region(poly, x0, y0, w, h, 2);
    let (mut tot, mut stat) = (0.0, 0.0);
    for j in 0..h {
        for i in 0..w {
            let c = cov[j * w + i] as f64;
            if c <= 0.0 {
                continue;
            }
            tot += c;
            let (x, y) = (x0 + i as i64, y0 + j as i64);
            let inside = x >= 0 && y >= 0 && x < occ.width as i64 && y < occ.height as i64;
            if !inside || !occ.is_fluctuating(x as u32, y as u32) {
                stat += c;
            }
        }
    }
    if tot > 0.0 {
        stat / tot
    } else {
        1.0
    }
}

/// True when the bounds of `poly` meet the window.
fn overlaps(poly: &[Point], w: &Rect) -> bool {
    polygon_bounds(poly).is_some_and(|b| b.0 < w.x1 && b.2 > w.x0 && b.1 < w.y1 && b.3 > w.y0)
}

/// Leave out of the PCA the frames where other annotated vehicles cover more than
/// `max_occluded_fraction` of a vehicle's mask (the appearance model holds one vehicle),
/// unless that would leave fewer than a quarter of its usable frames.
fn exclude_overlaps(plans: &mut [Plan], params: &AnalyzeParams) {
    let image_poly = |p: &Plan, t: i64| {
        let i = (t - p.first) as usize;
        to_image_coords(&p.polys[i], &p.windows[i])
    };
    let mut drop: Vec<Vec<usize>> = vec![Vec::new(); plans.len()];
    for (i, p) in plans.iter().enumerate() {
        for t in p.first..=p.last {
            let fi = (t - p.first) as usize;
            if !p.observed[fi] {
                continue;
            }
            let own = image_poly(p, t);
            let others: Vec<Vec<Point>> = plans
                .iter()
                .enumerate()
                .filter(|(j, q)| *j != i && t >= q.first && t <= q.last)
                .map(|(_, q)| image_poly(q, t))
                .filter(|q| overlaps(q, &p.windows[fi]))
                .collect();
            if !others.is_empty() && covered_fraction(&own, &others) > params.max_occluded_fraction
            {
                drop[i].push(fi);
            }
        }
    }
    for (p, d) in plans.iter_mut().zip(drop) {
        let before = p.observed.iter().filter(|o| **o).count();
        // A vehicle covered nearly all along (e.g. two annotations of one car) keeps its
        // frames: a blended model beats none.
        if before - d.len() < (before / 4).max(2) {
            continue;
        }
        for fi in d {
            p.observed[fi] = false;
        }
    }
}

/// Fraction of the coverage of `poly` whose pixel centres fall inside any of `others`.
fn covered_fraction(poly: &[Point], others: &[Vec<Point>]) -> f64 {
    let Some(b) = polygon_bounds(poly) else {
        return 0.0;
    };
    let x0 = b.0.floor() as i64 - 1;
    let y0 = b.1.floor() as i64 - 1;
    let w = (b.2.ceil() as i64 + 2 - x0).max(1) as usize;
    let h = (b.3.ceil() as i64 + 2 - y0).max(1) as usize;
    let cov = rasterize_coverage_region(poly, x0, y0, w, h, 2);
    let (mut tot, mut hit) = (0.0, 0.0);
    for j in 0..h {
        for i in 0..w {
            let c = cov[j * w + i] as f64;
            if c <= 0.0 {
                continue;
            }
            tot += c;
            let (x, y) = ((x0 + i as i64) as f64, (y0 + j as i64) as f64);
            if others.iter().any(|q| point_in_polygon(q, x, y)) {
                hit += c;
            }
        }
    }
    if tot > 0.0 {
        hit / tot
    } else {
        0.0
    }
}

/// True for the errors that concern one vehicle (the others can still be analysed).
fn is_per_vehicle(e: &TrafficError) -> bool {
    matches!(
        e,
        TrafficError::Numerical {
            vehicle: Some(_),
            ..
        } | TrafficError::InvalidInput {
            vehicle: Some(_),
            ..
        }
    )
}

fn no_vehicle_left(n: usize) -> TrafficError {
    TrafficError::invalid(
        "vehicles",
        "at least one vehicle that can be analysed",
        format!("all {n} were skipped (see the warnings)"),
    )
}

/// A vehicle's analysed span (frames `first..=last`) and window trajectory.
#[derive(Debug, Clone)]
pub struct FittedSpan {
    pub first: i64,
    pub last: i64,
    pub trajectory: WindowTrajectory,
}

/// The span [`analyze`] gives vehicle `v`: its keyframes widened by `extend_frames`.
fn span_of(v: &VehicleAnnotation, params: &AnalyzeParams, frame_count: u64) -> (i64, i64) {
    let kf = &v.keyframes;
    let (Some(k0), Some(kn)) = (kf.first(), kf.last()) else {
        return (0, -1);
    };
    let first = k0.frame.saturating_sub(params.extend_frames) as i64;
    let last =
        (kn.frame.saturating_add(params.extend_frames)).min(frame_count.saturating_sub(1)) as i64;
    (first, last)
}

/// The trajectory check of [`analyze`], shared with [`crate::propose`]: fit the window
/// trajectory of eq. 2.1 over the vehicle's span and require a proper window (wider and
/// taller than a pixel) in every frame of it. Errors name the vehicle (`index` when it
/// has no id) and the reason. `v` must have passed [`validate_annotations`].
pub fn fit_trajectory(
    index: usize,
    v: &VehicleAnnotation,
    params: &AnalyzeParams,
    frame_count: u64,
) -> Result<FittedSpan, TrafficError> {
    let name = v.name(index);
    let (first, last) = span_of(v, params, frame_count);
    let keys: Vec<(f64, Rect)> = v
        .keyframes
        .iter()
        .map(|k| (k.frame as f64, k.window))
        .collect();
    let traj =
        WindowTrajectory::fit(&keys, (first as f64, last as f64)).map_err(|(field, msg)| {
            TrafficError::Numerical {
                vehicle: Some(name.clone()),
                message: format!("{field}: {msg}"),
            }
        })?;
    for t in first..=last {
        let win = traj.at(t as f64);
        if !(win.width() > 1.0 && win.height() > 1.0) {
            return Err(TrafficError::Numerical {
                vehicle: Some(name),
                message: format!("the fitted window collapses at frame {t}: {win:?}"),
            });
        }
    }
    Ok(FittedSpan {
        first,
        last,
        trajectory: traj,
    })
}

/// [`fit_trajectory`], or unless `params.strict` the piecewise-linear path through the
/// keyframes (which cannot fail), noting the fallback in `warnings`.
fn trajectory_or_fallback(
    index: usize,
    v: &VehicleAnnotation,
    params: &AnalyzeParams,
    frame_count: u64,
    warnings: &mut Vec<String>,
) -> Result<FittedSpan, TrafficError> {
    match fit_trajectory(index, v, params, frame_count) {
        Ok(s) => Ok(s),
        Err(e) if params.strict => Err(e),
        Err(e) => {
            warnings.push(format!(
                "{e}; vehicle {} follows a piecewise-linear path through its keyframes instead",
                v.name(index)
            ));
            let keys: Vec<(f64, Rect)> = v
                .keyframes
                .iter()
                .map(|k| (k.frame as f64, k.window))
                .collect();
            let (first, last) = span_of(v, params, frame_count);
            Ok(FittedSpan {
                first,
                last,
                trajectory: WindowTrajectory::through_keyframes(&keys),
            })
        }
    }
}

fn plan_vehicle(
    index: usize,
    v: &VehicleAnnotation,
    occ: &OcclusionMap,
    params: &AnalyzeParams,
    frame_count: u64,
    warnings: &mut Vec<String>,
) -> Result<Plan, TrafficError> {
    let name = v.name(index);
    let id = v.id.clone().unwrap_or_else(|| format!("#{index}"));
    let kf = &v.keyframes;
    let FittedSpan {
        first,
        last,
        trajectory: traj,
    } = trajectory_or_fallback(index, v, params, frame_count, warnings)?;
    let max_w = kf.iter().map(|k| k.window.width()).fold(0.0, f64::max);
    let max_h = kf.iter().map(|k| k.window.height()).fold(0.0, f64::max);
    let s = (params.max_sprite_side as f64 / max_w.max(max_h)).min(1.0);
    let (w, h) = (
        ((max_w * s).ceil() as usize).max(4),
        ((max_h * s).ceil() as usize).max(4),
    );
    let wc: Vec<Vec<Point>> = kf
        .iter()
        .map(|k| to_window_coords(&k.mask, &k.window))
        .collect();
    let eq = equalize_polygons(&wc, params.max_vertices);
    let times: Vec<f64> = kf.iter().map(|k| k.frame as f64).collect();
    let n = (last - first + 1) as usize;
    let mut windows = Vec::with_capacity(n);
    let mut polys = Vec::with_capacity(n);
    let mut observed = Vec::with_capacity(n);
    let mut front_row = Vec::with_capacity(n);
    let mut mask_width = Vec::with_capacity(n);
    let mut raw = 0u64;
    for t in first..=last {
        let win = traj.at(t as f64);
        let poly = interpolate_polygon(&times, &eq, t as f64);
        let img_poly = to_image_coords(&poly, &win);
        let b = polygon_bounds(&img_poly).unwrap_or((0.0, 0.0, 0.0, 0.0));
        front_row.push(b.3 as f32);
        mask_width.push((b.2 - b.0) as f32);
        let inside = win.inside(occ.width, occ.height);
        observed.push(inside && occluded_fraction(&img_poly, occ) <= params.max_occluded_fraction);
        raw += (win.width().round() * win.height().round()).max(0.0) as u64 * 3;
        windows.push(win);
        polys.push(poly);
    }
    if observed.iter().filter(|o| **o).count() < 2 {
        return Err(TrafficError::invalid_vehicle(
            name,
            "keyframes",
            "a vehicle fully visible and unoccluded in at least 2 frames of its span",
            format!("{} usable frames", observed.iter().filter(|o| **o).count()),
        ));
    }
    Ok(Plan {
        name: id,
        first,
        last,
        traj,
        w,
        h,
        windows,
        polys,
        observed,
        front_row,
        mask_width,
        samples: Vec::new(),
        raw_bytes: raw,
    })
}

/// Fit the PCA, complete the coefficients by AR and measure the reconstruction.
fn build_model(
    p: Plan,
    background: &Frame,
    params: &AnalyzeParams,
) -> Result<VehicleModel, TrafficError> {
    let pca = pca::fit(
        &p.samples,
        Keep {
            k: params.components,
            energy: params.energy,
        },
    );
    let k = pca.basis.len();
    let n = p.observed.len();
    let obs_idx: Vec<usize> = (0..n).filter(|i| p.observed[*i]).collect();
    let mut coeffs = vec![0f32; n * k];
    for comp in 0..k {
        let mut series: Vec<Option<f64>> = vec![None; n];
        for (si, &fi) in obs_idx.iter().enumerate() {
            series[fi] = Some(pca.coeffs[si][comp] as f64);
        }
        let filled = crate::ar::fill_gaps(&series, params.ar_max_order, params.ar_slack);
        for (fi, v) in filled.iter().enumerate() {
            coeffs[fi * k + comp] = *v as f32;
        }
    }
    round_f16(&mut coeffs);
    let nv2 = 2 * p.polys.first().map(|q| q.len()).unwrap_or(0);
    let rms: Vec<f64> = pca
        .eigenvalues
        .iter()
        .map(|l| (l / p.samples.len().max(1) as f64).sqrt())
        .collect();
    let qz = quantise(
        &pca.mean,
        &pca.basis,
        nv2,
        p.w,
        &rms,
        params.quantisation_levels / 255.0,
    );
    let mut model = VehicleModel {
        id: p.name,
        lane: 0,
        first_frame: p.first,
        last_frame: p.last,
        trajectory: p.traj,
        sprite_width: p.w,
        sprite_height: p.h,
        n_vertices: p.polys.first().map(|q| q.len()).unwrap_or(0),
        vertex_scale: params.vertex_scale,
        mask_softness: params.mask_softness,
        dim: pca.dim,
        eigenvalues: pca.eigenvalues.clone(),
        mean_vertices: qz.mean_vertices,
        basis_vertices: qz.basis_vertices,
        mean_lo: qz.mean_lo,
        mean_step: qz.mean_step,
        basis_steps: qz.basis_steps,
        pixels_z: qz.pixels_z,
        coeffs,
        observed: p.observed,
        front_row: p.front_row,
        mask_width: p.mask_width,
        keyframes: Vec::new(),
        recon_psnr_db: 0.0,
        raw_window_bytes: p.raw_bytes,
    };
    // Reconstruction quality over the observed frames (windows composited on the background).
    let dec = model.decode()?;
    let mut se = 0.0;
    let mut count = 0usize;
    for (si, &fi) in obs_idx.iter().enumerate() {
        let win = p.windows[fi];
        let map = WindowMap {
            window: win,
            w: p.w,
            h: p.h,
        };
        let bgw = sample_window(background, &map);
        let orig = split_vector(&model, &p.samples[si], win);
        let rec =
            crate::pca::reconstruct(&dec.mean, &dec.basis, &model.coeffs[fi * k..(fi + 1) * k]);
        let rec = split_vector(&model, &rec, win);
        se += composite_se(&orig, &rec, &bgw);
        count += 3 * p.w * p.h;
    }
    drop(dec);
    model.recon_psnr_db = psnr(se / count.max(1) as f64);
    Ok(model)
}

/// Sum of squared differences between two appearances composited over `bg`.
pub fn composite_se(a: &crate::model::Appearance, b: &crate::model::Appearance, bg: &Rgb3) -> f64 {
    let mut se = 0.0;
    for i in 0..a.mask.data.len() {
        for (c, bgc) in bg.iter().enumerate() {
            let g = bgc.data[i];
            let va = a.mask.data[i] * a.sprite[c].data[i]
                + (1.0 - a.mask.data[i]) * g * a.shadow[c].data[i];
            let vb = b.mask.data[i] * b.sprite[c].data[i]
                + (1.0 - b.mask.data[i]) * g * b.shadow[c].data[i];
            let d = (va.clamp(0.0, 1.0) - vb.clamp(0.0, 1.0)) as f64;
            se += d * d;
        }
    }
    se
}

/// PSNR (dB) of a mean squared error on a 0..1 scale.
pub fn psnr(mse: f64) -> f64 {
    if mse <= 1e-12 {
        120.0
    } else {
        vsynth_core::metrics::psnr(mse, 1.0)
    }
}

/// Window bottom-centre path of a model over its span: (bottom row, centre x, width).
fn path(m: &VehicleModel) -> Vec<(f64, f64, f64)> {
    (m.first_frame..=m.last_frame)
        .map(|t| {
            let w = m.trajectory.at(t as f64);
            (w.y1, (w.x0 + w.x1) / 2.0, w.width())
        })
        .collect()
}

/// Least-squares line `v = a + b·u` through `(u, v)` pairs; None when `u` does not vary.
fn line_fit(pts: impl Iterator<Item = (f64, f64)> + Clone) -> Option<(f64, f64)> {
    let n = pts.clone().count() as f64;
    if n < 2.0 {
        return None;
    }
    let (su, sv) = pts
        .clone()
        .fold((0.0, 0.0), |(a, b), (u, v)| (a + u, b + v));
    let (mu, mv) = (su / n, sv / n);
    let (mut cov, mut var) = (0.0, 0.0);
    for (u, v) in pts {
        cov += (u - mu) * (v - mv);
        var += (u - mu) * (u - mu);
    }
    (var > 1e-9).then(|| {
        let b = cov / var;
        (mv - b * mu, b)
    })
}

/// Horizon estimate of one vehicle: on a flat road seen by a pinhole camera the window
/// width is proportional to its bottom row's distance below the horizon, so the width
/// regressed on the bottom row vanishes at the horizon.
fn horizon_of(p: &[(f64, f64, f64)]) -> Option<f64> {
    let (a, b) = line_fit(p.iter().map(|q| (q.0, q.2)))?;
    // Width must grow toward the bottom of the image.
    (b > 1e-3).then(|| -a / b)
}

/// Estimate the horizon and group vehicles into lanes by where they were filmed: two
/// vehicles share a lane when the straight path of one's window bottom centre passes
/// within a third of the other's width along the other's observed rows (rows where both
/// paths are defined, extrapolated when they do not overlap). Lanes are numbered left to
/// right by their path's column at the lowest observed row.
fn assign_lanes(
    models: &mut [VehicleModel],
    ann: &[VehicleAnnotation],
    params: &AnalyzeParams,
    width: u32,
    height: u32,
) -> Road {
    let paths: Vec<Vec<(f64, f64, f64)>> = models.iter().map(path).collect();
    let min_front = models
        .iter()
        .flat_map(|m| m.front_row.iter().copied())
        .fold(f32::INFINITY, f32::min) as f64;
    let mut hs: Vec<f64> = paths
        .iter()
        .filter_map(|p| horizon_of(p))
        .filter(|h| h.is_finite() && *h < min_front - 1.0 && *h > -(height as f64) * 2.0)
        .collect();
    hs.sort_by(|a, b| a.total_cmp(b));
    let horizon = params
        .horizon_y
        .or_else(|| hs.get(hs.len() / 2).copied())
        .unwrap_or(min_front - 0.25 * height as f64);
    // Column of each path as a line in the row: x = a + b·y.
    let lines: Vec<Option<(f64, f64)>> = paths
        .iter()
        .map(|p| line_fit(p.iter().map(|q| (q.0, q.1))))
        .collect();
    let same = |i: usize, j: usize| -> bool {
        let Some(li) = lines[i] else {
            return false;
        };
        // Mean distance of j's observed centres from i's line, in units of j's width.
        let d = paths[j]
            .iter()
            .map(|q| ((li.0 + li.1 * q.0 - q.1) / q.2.max(1.0)).abs())
            .sum::<f64>()
            / paths[j].len().max(1) as f64;
        d < 1.0 / 3.0
    };
    let n = models.len();
    let mut group: Vec<usize> = (0..n).collect();
    fn root(g: &mut [usize], mut i: usize) -> usize {
        while g[i] != i {
            g[i] = g[g[i]];
            i = g[i];
        }
        i
    }
    for i in 0..n {
        for j in i + 1..n {
            if same(i, j) && same(j, i) {
                let (a, b) = (root(&mut group, i), root(&mut group, j));
                group[a] = b;
            }
        }
    }
    // Order groups by their mean column at the lowest row any vehicle was seen at.
    let bottom = paths
        .iter()
        .flat_map(|p| p.iter().map(|q| q.0))
        .fold(f64::NEG_INFINITY, f64::max)
        .min(height as f64);
    let col = |i: usize| match lines[i] {
        Some((a, b)) => a + b * bottom,
        None => paths[i].last().map(|q| q.1).unwrap_or(0.0),
    };
    let mut roots: Vec<usize> = (0..n).map(|i| root(&mut group, i)).collect();
    let mut keys: Vec<(f64, usize)> = Vec::new();
    let mut uniq: Vec<usize> = roots.clone();
    uniq.sort_unstable();
    uniq.dedup();
    for r in &uniq {
        let members: Vec<usize> = (0..n).filter(|i| roots[*i] == *r).collect();
        let x = members.iter().map(|&i| col(i)).sum::<f64>() / members.len() as f64;
        keys.push((x, *r));
    }
    keys.sort_by(|a, b| a.0.total_cmp(&b.0));
    for r in roots.iter_mut() {
        *r = keys.iter().position(|k| k.1 == *r).unwrap_or(0);
    }
    let mut lanes = 0;
    for (i, m) in models.iter_mut().enumerate() {
        m.lane = ann[i].lane.unwrap_or(roots[i]);
        m.keyframes = ann[i].keyframes.clone();
        lanes = lanes.max(m.lane + 1);
    }
    Road {
        horizon_y: horizon,
        focal_px: params.focal_px.unwrap_or(width as f64),
        camera_height_m: params.camera_height_m,
        lanes,
    }
}
