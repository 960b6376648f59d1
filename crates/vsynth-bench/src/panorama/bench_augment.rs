//! Measured goals of the augmented video in time (thesis §4.3.5–4.3.7) on
//! the procedural panning scene with dynamic texture
//! (`vsynth_scenes::dynamic_pan`), whose truth covers the whole world at
//! every time, and of the calibration on procedural cameras with known `K`.
//!
//! - `temporal_seam_ratio`: mean frame-to-frame change (8-bit levels) of
//!   filled dynamic pixels across chunk boundaries of the 3D MRF ÷ the same
//!   inside chunks (1 = the boundaries are invisible).
//! - `augment_dynamic_psnr_db`: filled dynamic pixels vs the truth at the
//!   same time (right phase), next to the per-pixel temporal median of the
//!   warped frames (`median_dynamic_psnr_db`) at the same pixels.
//! - `flicker_index_fill`: mean frame-to-frame change of filled static
//!   pixels; `flicker_index_input`: the same of the input frames over static
//!   pixels they see at both times (sensor noise).
//! - `*_before`: the same temporal figures in the same run without eq. 4.25
//!   for the static nodes next to the dynamic region (`lambda = 0`) and
//!   without seam blending (`seam_band_px = 0`): the method before both.
//! - `calib_focal_err_pct`, `calib_pp_err_px`: mean focal error over frames
//!   and principal-point error of [`vsynth_panorama::augment::camera::calibrate`].
//!
//! The homographies are the scene's truth, so the numbers measure the
//! augmentation alone.

use nalgebra::Matrix3;
use serde::Serialize;
use vsynth_core::NoProgress;
use vsynth_panorama::augment::camera::calibrate;
use vsynth_panorama::augment::{augment_panorama, AugmentParams};
use vsynth_panorama::background::{
    build_mosaic, estimate_background, BackgroundParams, MosaicParams,
};
use vsynth_panorama::segment::{segment, SegmentParams};
use vsynth_panorama::PanoramaError;
use vsynth_scenes::camera::{CameraSceneParams, CameraWorld};
use vsynth_scenes::dynamic_pan::{DynamicPan, DynamicPanParams};

use super::bench::psnr;

/// Metrics of the augmented video in time and of the calibration.
#[derive(Debug, Clone, Serialize)]
pub struct AugmentBench {
    /// Frames and chunk length of the dynamic-pan run.
    pub dynamic_pan_frames: usize,
    pub dynamic_pan_chunk_frames: usize,
    pub temporal_seam_ratio: f64,
    /// Mean change at chunk boundaries and inside chunks (8-bit levels).
    pub seam_change_boundary: f64,
    pub seam_change_inside: f64,
    pub augment_dynamic_psnr_db: f64,
    pub median_dynamic_psnr_db: f64,
    /// The same run without eq. 4.25 and seam blending (see the module docs;
    /// NaN when not measured).
    pub temporal_seam_ratio_before: f64,
    pub seam_change_boundary_before: f64,
    pub seam_change_inside_before: f64,
    pub augment_dynamic_psnr_db_before: f64,
    pub flicker_index_fill_before: f64,
    /// Filled dynamic pixels measured (over all frames).
    pub filled_dynamic_pixels: usize,
    pub flicker_index_fill: f64,
    pub flicker_index_input: f64,
    pub calib_focal_err_pct: f64,
    pub calib_pp_err_px: f64,
    /// Aspect ratio error `|a − a_true|` of the calibration.
    pub calib_aspect_err: f64,
    /// The same two errors from exact homographies (the three above carry
    /// [`CALIB_NOISE_PX`] of registration noise).
    pub calib_focal_err_pct_exact: f64,
    pub calib_pp_err_px_exact: f64,
    /// The camera scene of the main bench (truth homographies + the same
    /// noise): focal and principal-point errors, and whether the linear
    /// calibration was ill-conditioned (fallback to a centred principal point).
    pub calib_scene_focal_err_pct: f64,
    pub calib_scene_pp_err_px: f64,
    pub calib_scene_fallback: bool,
    pub dynamic_pan_s: f64,
}

/// Registration noise (pixels, per point of a 3×3 grid) on the procedural
/// camera's homographies for the `calib_*` metrics.
pub const CALIB_NOISE_PX: f64 = 0.3;

fn mean_abs(a: [u8; 3], b: [u8; 3]) -> f64 {
    (0..3)
        .map(|c| (a[c] as f64 - b[c] as f64).abs())
        .sum::<f64>()
        / 3.0
}

/// Temporal metrics of the augmented video of a [`DynamicPan`] scene.
pub fn dynamic_pan_metrics(
    scene_params: &DynamicPanParams,
    params: &AugmentParams,
) -> Result<AugmentBench, PanoramaError> {
    let t_start = std::time::Instant::now();
    let scene = DynamicPan::new(scene_params)?;
    let frames = scene.frames()?;
    let hs: Vec<Option<Matrix3<f64>>> = scene.homographies.iter().map(|h| Some(*h)).collect();
    let m = build_mosaic(&frames, &hs, &MosaicParams::default(), &NoProgress)?;
    let bg = estimate_background(&m, &BackgroundParams::default(), &NoProgress)?;
    let seg = segment(
        &m,
        &bg.image,
        &bg.lattice,
        &SegmentParams::default(),
        &NoProgress,
    )?;
    let pano = augment_panorama(&m, &bg, &seg, params, &NoProgress)?;
    let (median, _) = super::bench::baselines(&m);
    let (ox, oy) = (m.origin.0.round() as i64, m.origin.1.round() as i64);
    let dmask = scene.dynamic_mask();
    let world = |x: usize, y: usize| -> Option<(usize, usize)> {
        let (wx, wy) = (x as i64 + ox, y as i64 + oy);
        (wx >= 0 && wy >= 0 && (wx as usize) < dmask.width && (wy as usize) < dmask.height)
            .then_some((wx as usize, wy as usize))
    };
    let chunk = params.chunk_frames.max(2);
    let nf = frames.len();
    let (mut bnd, mut ins) = ([0f64; 2], [0f64; 2]);
    let (mut fill_fl, mut in_fl) = ([0f64; 2], [0f64; 2]);
    let (mut sq, mut sq_med, mut n_dyn) = (0f64, 0f64, 0usize);
    let mut prev: Option<image::RgbImage> = None;
    for t in 0..nf {
        let cur = pano.panorama_frame(t);
        let truth = scene.truth(t);
        for y in 0..m.height {
            for x in 0..m.width {
                let Some((wx, wy)) = world(x, y) else {
                    continue;
                };
                let dynamic = dmask.get(wx, wy);
                let seen = pano.from_frame(t, x, y);
                let filled = !seen && pano.pixel(t, x, y).is_some();
                let p = cur.get_pixel(x as u32, y as u32).0;
                if filled && dynamic {
                    let q = truth.get_pixel(wx as u32, wy as u32).0;
                    let r = median.get_pixel(x as u32, y as u32).0;
                    for c in 0..3 {
                        sq += (p[c] as f64 - q[c] as f64).powi(2);
                        sq_med += (r[c] as f64 - q[c] as f64).powi(2);
                    }
                    n_dyn += 1;
                }
                let Some(prev) = prev.as_ref() else {
                    continue;
                };
                let was_seen = pano.from_frame(t - 1, x, y);
                let was_filled = !was_seen && pano.pixel(t - 1, x, y).is_some();
                let d = mean_abs(p, prev.get_pixel(x as u32, y as u32).0);
                if filled && was_filled {
                    let acc = if dynamic {
                        if t % chunk == 0 {
                            &mut bnd
                        } else {
                            &mut ins
                        }
                    } else {
                        &mut fill_fl
                    };
                    acc[0] += d;
                    acc[1] += 1.0;
                }
                if seen && was_seen && !dynamic {
                    in_fl[0] += d;
                    in_fl[1] += 1.0;
                }
            }
        }
        prev = Some(cur);
    }
    let mean = |a: [f64; 2]| if a[1] > 0.0 { a[0] / a[1] } else { 0.0 };
    let (cal_f, cal_pp, cal_a) = calibration_errors(CALIB_NOISE_PX);
    let (cal_f0, cal_pp0, _) = calibration_errors(0.0);
    let (scene_f, scene_pp, scene_fallback) = camera_scene_calibration_errors(CALIB_NOISE_PX)?;
    Ok(AugmentBench {
        dynamic_pan_frames: nf,
        dynamic_pan_chunk_frames: chunk,
        temporal_seam_ratio: mean(bnd) / mean(ins).max(1e-9),
        seam_change_boundary: mean(bnd),
        seam_change_inside: mean(ins),
        augment_dynamic_psnr_db: psnr(sq, n_dyn),
        median_dynamic_psnr_db: psnr(sq_med, n_dyn),
        temporal_seam_ratio_before: f64::NAN,
        seam_change_boundary_before: f64::NAN,
        seam_change_inside_before: f64::NAN,
        augment_dynamic_psnr_db_before: f64::NAN,
        flicker_index_fill_before: f64::NAN,
        filled_dynamic_pixels: n_dyn,
        flicker_index_fill: mean(fill_fl),
        flicker_index_input: mean(in_fl),
        calib_focal_err_pct: cal_f,
        calib_pp_err_px: cal_pp,
        calib_aspect_err: cal_a,
        calib_focal_err_pct_exact: cal_f0,
        calib_pp_err_px_exact: cal_pp0,
        calib_scene_focal_err_pct: scene_f,
        calib_scene_pp_err_px: scene_pp,
        calib_scene_fallback: scene_fallback,
        dynamic_pan_s: t_start.elapsed().as_secs_f64(),
    })
}

pub use vsynth_panorama::augment::synthetic::{procedural_camera, ProceduralCamera};

/// `hs` refitted (DLT) from a 3×3 grid of point pairs whose reference side
/// carries a deterministic error of about `sigma_px` pixels: registration
/// noise.
pub fn perturbed(
    hs: &[Option<Matrix3<f64>>],
    w: u32,
    h: u32,
    sigma_px: f64,
) -> Vec<Option<Matrix3<f64>>> {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut noise = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        // Uniform in [-√3, √3]·σ has standard deviation σ.
        ((state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * 3f64.sqrt() * sigma_px
    };
    hs.iter()
        .map(|m| {
            let m = m.as_ref()?;
            let mut src = Vec::new();
            let mut dst = Vec::new();
            for j in 0..3 {
                for i in 0..3 {
                    let p = [
                        i as f64 * (w - 1) as f64 / 2.0,
                        j as f64 * (h - 1) as f64 / 2.0,
                    ];
                    let q = vsynth_core::homography::apply(m, p);
                    src.push(p);
                    dst.push([q[0] + noise(), q[1] + noise()]);
                }
            }
            vsynth_core::homography::fit_dlt(&src, &dst).ok()
        })
        .collect()
}

/// `(mean focal error %, principal-point error px, aspect error)` of the
/// calibration on [`procedural_camera`] (60 frames of 640×360) whose
/// homographies carry `sigma_px` of registration noise.
pub fn calibration_errors(sigma_px: f64) -> (f64, f64, f64) {
    let (hs, focal, pp, aspect) = procedural_camera(60, 640, 360);
    let hs = perturbed(&hs, 640, 360, sigma_px);
    let Ok(cal) = calibrate(&hs, 640, 360) else {
        return (100.0, f64::INFINITY, f64::INFINITY);
    };
    let (mut e, mut n) = (0.0, 0usize);
    for (p, f) in cal.poses.iter().zip(&focal) {
        match p {
            Some(p) => e += (p.focal - f).abs() / f,
            None => e += 1.0,
        }
        n += 1;
    }
    let pp_err = (cal.center.0 - pp.0).hypot(cal.center.1 - pp.1);
    (
        100.0 * e / n.max(1) as f64,
        pp_err,
        (cal.aspect - aspect).abs(),
    )
}

/// `(mean focal error %, principal-point error px, fell back)` of the
/// calibration on the truth homographies of the procedural camera scene
/// (`vsynth_scenes::camera`, 60 frames of 320×180, square pixels, centred
/// principal point) with `sigma_px` of registration noise.
pub fn camera_scene_calibration_errors(sigma_px: f64) -> Result<(f64, f64, bool), PanoramaError> {
    let sp = CameraSceneParams {
        width: 320,
        height: 180,
        frames: 60,
        ..CameraSceneParams::default()
    };
    let world = CameraWorld::new(&sp)?;
    let hs: Vec<Option<Matrix3<f64>>> = world.homographies().iter().map(|h| Some(*h)).collect();
    let hs = perturbed(&hs, sp.width, sp.height, sigma_px);
    let cal = calibrate(&hs, sp.width, sp.height)?;
    let (mut e, mut n) = (0.0, 0usize);
    for (i, p) in cal.poses.iter().enumerate() {
        let (Some(p), Some(k)) = (p, world.intrinsics(i)) else {
            continue;
        };
        e += (p.focal - k[(0, 0)]).abs() / k[(0, 0)];
        n += 1;
    }
    let k0 = world.intrinsics(0).unwrap_or_else(Matrix3::identity);
    let pp = (cal.center.0 - k0[(0, 2)]).hypot(cal.center.1 - k0[(1, 2)]);
    Ok((100.0 * e / n.max(1) as f64, pp, cal.warning.is_some()))
}

/// The augment bench: quick = the default 160-frame 96×64 scene, full = 320
/// frames of 192×128 over a 512-pixel world.
pub fn bench_augment(quick: bool) -> Result<AugmentBench, PanoramaError> {
    let sp = if quick {
        DynamicPanParams::default()
    } else {
        DynamicPanParams {
            width: 192,
            height: 128,
            world_width: 512,
            frames: 320,
            ..DynamicPanParams::default()
        }
    };
    let before = dynamic_pan_metrics(
        &sp,
        &AugmentParams {
            lambda: 0.0,
            seam_band_px: 0,
            ..AugmentParams::default()
        },
    )?;
    let mut b = dynamic_pan_metrics(&sp, &AugmentParams::default())?;
    b.temporal_seam_ratio_before = before.temporal_seam_ratio;
    b.seam_change_boundary_before = before.seam_change_boundary;
    b.seam_change_inside_before = before.seam_change_inside;
    b.augment_dynamic_psnr_db_before = before.augment_dynamic_psnr_db;
    b.flicker_index_fill_before = before.flicker_index_fill;
    Ok(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quick_augment_bench_reports_every_metric() {
        let b = bench_augment(true).unwrap();
        println!("{}", serde_json::to_string_pretty(&b).unwrap());
        assert!(b.filled_dynamic_pixels > 1000, "{b:?}");
        assert!(
            b.seam_change_inside > 0.0 && b.flicker_index_input > 0.0,
            "{b:?}"
        );
        // Eq. 4.25 and the seam blending make the chunk boundaries less
        // visible without losing fidelity to the truth (same run).
        assert!(
            b.temporal_seam_ratio < b.temporal_seam_ratio_before,
            "{b:?}"
        );
        assert!(
            b.augment_dynamic_psnr_db >= b.augment_dynamic_psnr_db_before,
            "{b:?}"
        );
        assert!(b.flicker_index_fill <= b.flicker_index_input, "{b:?}");
    }
}
