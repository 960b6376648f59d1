//! Planning of the analysis (thesis §2.3.1.3, eq. 2.1): per vehicle,
//! everything known before the pixels are read — its span, the window
//! trajectory fitted to the keyframes, the common sprite size, the
//! equalised mask polygons of every frame and which frames are usable for
//! the PCA (inside the image, not occluded).

use vsynth_core::geometry::{polygon_bounds, Point};

use super::overlap::occluded_fraction;
use super::AnalyzeParams;
use crate::annotation::{Rect, VehicleAnnotation};
use crate::masks::{equalize_polygons, interpolate_polygon, to_image_coords, to_window_coords};
use crate::occlusion::OcclusionMap;
use crate::trajectory::WindowTrajectory;
use crate::TrafficError;

/// A vehicle's plan: everything known before the pixels are read.
pub(super) struct Plan {
    /// The vehicle's id (`#index` without one).
    pub(super) name: String,
    /// Its span, frames `first..=last`.
    pub(super) first: i64,
    pub(super) last: i64,
    pub(super) traj: WindowTrajectory,
    /// The common sprite size.
    pub(super) w: usize,
    pub(super) h: usize,
    /// Per frame of the span: the window and the mask polygon in window coordinates.
    pub(super) windows: Vec<Rect>,
    pub(super) polys: Vec<Vec<Point>>,
    /// Per frame: usable for the PCA.
    pub(super) observed: Vec<bool>,
    /// Per frame: the mask's lowest image row and its width.
    pub(super) front_row: Vec<f32>,
    pub(super) mask_width: Vec<f32>,
    /// The PCA vectors of the observed frames, in frame order (filled by sampling).
    pub(super) samples: Vec<Vec<f32>>,
    /// Bytes of the raw RGB windows of the span.
    pub(super) raw_bytes: u64,
}

/// A vehicle's analysed span (frames `first..=last`) and window trajectory.
#[derive(Debug, Clone)]
pub struct FittedSpan {
    pub first: i64,
    pub last: i64,
    pub trajectory: WindowTrajectory,
}

/// The span [`super::analyze`] gives vehicle `v`: its keyframes widened by `extend_frames`.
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

/// The trajectory check of [`super::analyze`], shared with [`crate::propose`]: fit the window
/// trajectory of eq. 2.1 over the vehicle's span and require a proper window (wider and
/// taller than a pixel) in every frame of it. Errors name the vehicle (`index` when it
/// has no id) and the reason. `v` must have passed
/// [`crate::annotation::validate_annotations`].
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

/// Plan vehicle `index`; an error when fewer than two frames of its span are usable.
pub(super) fn plan_vehicle(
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

#[cfg(test)]
mod tests {
    use super::super::test_clip::{box_at, clip, CLIP_FRAMES, CLIP_H, CLIP_W};
    use super::*;

    fn open_road() -> OcclusionMap {
        OcclusionMap {
            width: CLIP_W,
            height: CLIP_H,
            fluctuating: vec![true; (CLIP_W * CLIP_H) as usize],
        }
    }

    #[test]
    fn the_span_is_widened_by_extend_frames_within_the_video() {
        let (_, v) = clip();
        let p = AnalyzeParams {
            extend_frames: 5,
            ..AnalyzeParams::default()
        };
        assert_eq!(span_of(&v[0], &p, CLIP_FRAMES), (0, CLIP_FRAMES as i64 - 1));
        let mut late = v[0].clone();
        late.keyframes[0].frame = 8;
        assert_eq!(span_of(&late, &p, CLIP_FRAMES).0, 3);
        let none = VehicleAnnotation {
            keyframes: Vec::new(),
            ..v[0].clone()
        };
        assert_eq!(span_of(&none, &p, CLIP_FRAMES), (0, -1));
    }

    #[test]
    fn the_fitted_trajectory_passes_through_the_keyframe_windows() {
        let (_, v) = clip();
        let span = fit_trajectory(0, &v[0], &AnalyzeParams::default(), CLIP_FRAMES)
            .expect("a straight drive fits");
        assert_eq!((span.first, span.last), (0, CLIP_FRAMES as i64 - 1));
        for k in &v[0].keyframes {
            let w = span.trajectory.at(k.frame as f64);
            assert!((w.x0 - k.window.x0).abs() < 0.5, "{w:?} vs {:?}", k.window);
            assert!((w.y1 - k.window.y1).abs() < 0.5, "{w:?} vs {:?}", k.window);
        }
    }

    #[test]
    fn a_plan_has_one_window_and_mask_per_frame_and_every_frame_usable_on_an_open_road() {
        let (_, v) = clip();
        let mut warnings = Vec::new();
        let p = plan_vehicle(
            0,
            &v[0],
            &open_road(),
            &AnalyzeParams::default(),
            CLIP_FRAMES,
            &mut warnings,
        )
        .expect("plans");
        let n = CLIP_FRAMES as usize;
        assert_eq!(
            (p.windows.len(), p.polys.len(), p.observed.len()),
            (n, n, n)
        );
        assert!(p.observed.iter().all(|o| *o));
        assert_eq!(p.name, "box0");
        // The box is 10×8 in a 14×12 window: the sprite keeps the window's size.
        assert_eq!((p.w, p.h), (14, 12));
        let b = box_at(0, 12);
        assert!(
            (p.front_row[12] as f64 - b[3]).abs() < 0.5,
            "{}",
            p.front_row[12]
        );
        assert!((p.mask_width[12] as f64 - (b[2] - b[0])).abs() < 0.5);
        assert!(p.raw_bytes > 0 && p.samples.is_empty());
    }

    #[test]
    fn a_vehicle_behind_a_static_occluder_all_along_cannot_be_planned() {
        let (_, v) = clip();
        let mut occ = open_road();
        // Rows 0..20 static: box 0 (rows 8..16) is hidden in every frame.
        for n in 0..(20 * CLIP_W) as usize {
            occ.fluctuating[n] = false;
        }
        let e = plan_vehicle(
            0,
            &v[0],
            &occ,
            &AnalyzeParams::default(),
            CLIP_FRAMES,
            &mut Vec::new(),
        )
        .err()
        .expect("occluded");
        assert!(e.to_string().contains("0 usable frames"), "{e}");
        assert!(plan_vehicle(
            1,
            &v[1],
            &occ,
            &AnalyzeParams::default(),
            CLIP_FRAMES,
            &mut Vec::new()
        )
        .is_ok());
    }
}
