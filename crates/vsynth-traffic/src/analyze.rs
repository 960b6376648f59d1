//! The analysis stage (thesis §2.3.1): background (§2.3.1.1), occlusion map
//! (§2.3.1.2), per-vehicle trajectories (eq. 2.1) and masks (§2.3.1.3),
//! sprites, shadow maps and the PCA appearance model with autoregressive
//! completion (§2.3.1.4). Frames where a vehicle's window is cut by the image
//! border or its mask covers static (occluder) pixels are left out of the PCA.
//!
//! The stages live beside this file: `planning` (spans, trajectories,
//! masks per frame), `overlap` (occluded and covered fractions),
//! `samplers` (bicubic windows, one frame's PCA sample), `model_building`
//! (PCA, AR completion, quantisation, reconstruction quality) and `road`
//! (horizon and lanes); [`analyze_with_occlusion_image`] re-runs the analysis
//! with a user-edited occlusion map.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vsynth_core::background::{temporal_median, MedianParams};
use vsynth_core::geometry::Point;
use vsynth_core::progress::SubProgress;
use vsynth_core::video::FrameSource;
use vsynth_core::{Frame, Progress};

use crate::annotation::validate_annotations;
use crate::masks::to_image_coords;
use crate::model::VehicleModel;
use crate::occlusion::{occlusion_map, OcclusionMap, OcclusionParams};
use crate::scene::{Scene, SceneStats};
use crate::{TrafficError, VehicleAnnotation};
use vsynth_core::progress::checkpoint;

mod edited_occlusion;
mod model_building;
mod overlap;
mod planning;
mod road;
mod samplers;
#[cfg(test)]
mod test_clip;

pub use edited_occlusion::analyze_with_occlusion_image;
pub use model_building::{composite_se, psnr};
pub use overlap::occluded_fraction;
pub use planning::{fit_trajectory, FittedSpan};
pub use samplers::{sample_rgb_cubic, sample_window};

use model_building::build_model;
use overlap::exclude_overlaps;
use planning::plan_vehicle;
use road::assign_lanes;
use samplers::sample_frame;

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
    analyze_over_median(source, None, vehicles, params, progress)
}

/// Check the inputs, compute the temporal median, then analyse over it with
/// `occlusion` (computed when `None`).
fn analyze_over_median(
    source: &mut dyn FrameSource,
    occlusion: Option<OcclusionMap>,
    vehicles: &[VehicleAnnotation],
    params: &AnalyzeParams,
    progress: &dyn Progress,
) -> Result<Scene, TrafficError> {
    params.validate()?;
    let info = source.info().clone();
    validate_annotations(vehicles, info.width, info.height, info.frame_count)?;
    // Checked before the median, which is the expensive part.
    if let Some(o) = &occlusion {
        if (o.width, o.height) != (info.width, info.height) {
            return Err(TrafficError::invalid(
                "occlusion_map",
                format!("{}x{}", info.width, info.height),
                format!("{}x{}", o.width, o.height),
            ));
        }
    }
    let bg = temporal_median(
        source,
        &params.background,
        &SubProgress::new(progress, 0.0, 0.3),
    )?;
    analyze_with_background(
        source,
        &bg,
        occlusion,
        vehicles,
        params,
        &SubProgress::new(progress, 0.3, 1.0),
    )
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
            sample_frame(p, pi, t, &frame, background, &here, params);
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

#[cfg(test)]
mod tests {
    use super::test_clip::{clip, CLIP_FRAMES};
    use super::*;
    use vsynth_core::progress::WarningLog;
    use vsynth_core::{Classify, ErrorKind, NoProgress};

    #[test]
    fn two_boxes_on_two_rows_become_two_vehicles_in_two_lanes() {
        let (mut src, vehicles) = clip();
        let scene =
            analyze(&mut src, &vehicles, &AnalyzeParams::default(), &NoProgress).expect("analysis");
        assert_eq!(scene.vehicles.len(), 2);
        assert_eq!(scene.frame_count, CLIP_FRAMES);
        assert_eq!(scene.road.lanes, 2);
        assert_ne!(scene.vehicles[0].lane, scene.vehicles[1].lane);
        for v in &scene.vehicles {
            assert!(v.recon_psnr_db > 20.0, "{}: {}", v.id, v.recon_psnr_db);
            assert!(v.observed.iter().all(|o| *o));
        }
        // The same inputs give the same scene (up to the measured time).
        let again =
            analyze(&mut src, &vehicles, &AnalyzeParams::default(), &NoProgress).expect("analysis");
        assert_eq!(again.vehicles, scene.vehicles);
    }

    #[test]
    fn unusable_vehicles_are_skipped_with_a_warning_and_fail_a_strict_analysis() {
        let (mut src, vehicles) = clip();
        let all_static = image::GrayImage::new(src.info().width, src.info().height);
        let log = WarningLog::default();
        let scene = analyze_with_occlusion_image(
            &mut src,
            &vehicles,
            &all_static,
            &AnalyzeParams::default(),
            &log,
        );
        // Everything static: no vehicle is usable, and each is named in a warning.
        let e = scene.expect_err("no vehicle left");
        assert_eq!(e.kind(), ErrorKind::field("vehicles"));
        let warnings = log.warnings();
        let skipped = warnings.iter().filter(|w| w.contains("skipped")).count();
        assert_eq!(skipped, 2, "{warnings:?}");
        let strict = AnalyzeParams {
            strict: true,
            ..AnalyzeParams::default()
        };
        let e =
            analyze_with_occlusion_image(&mut src, &vehicles, &all_static, &strict, &NoProgress)
                .expect_err("strict");
        assert!(
            matches!(
                e,
                TrafficError::InvalidInput {
                    vehicle: Some(_),
                    ..
                }
            ),
            "{e}"
        );
    }
}
