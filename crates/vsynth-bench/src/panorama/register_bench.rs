//! Registration benchmark (§4.3.2): accuracy against the camera simulator's
//! exact homographies on a looping path, before and after bundle adjustment,
//! time per frame, and a check on real footage (a simulated pan/zoom crop of
//! a static-camera video with known crop homographies).

use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::Matrix3;
use serde::Serialize;
use vsynth_core::homography::apply;
use vsynth_core::video::{self, FrameSource, MediaLimits};
use vsynth_core::{Frame, NoProgress};
use vsynth_scenes::camera::{CameraSceneParams, CameraWorld};

use vsynth_panorama::lens::RadialDistortion;
use vsynth_panorama::register::{register, register_frames, RegisterParams, Registration};
use vsynth_panorama::PanoramaError;

/// Registration error of one run against the truth.
#[derive(Debug, Clone, Serialize)]
pub struct RegisterAccuracy {
    pub frames: usize,
    pub width: u32,
    pub height: u32,
    /// RMS over linked frames and a 10×10 grid of frame points of
    /// `‖π(H_est p) − π(H_true p)‖` in reference pixels.
    pub reg_rms_px: f64,
    /// Same for the tree solution (after re-linking, before bundle adjustment).
    pub reg_rms_px_tree: f64,
    /// Same for the §4.3.2.2 sequential chain.
    pub reg_rms_px_sequential: f64,
    /// Worst frame's RMS after bundle adjustment.
    pub reg_max_frame_rms_px: f64,
    pub linked: usize,
    pub unlinked: usize,
    pub edges: usize,
    pub relinked_edges: usize,
    pub ba_iterations: usize,
    /// Registration wall time per frame (excluding rendering/decoding), ms.
    pub ms_per_frame: f64,
    pub warnings: Vec<String>,
}

/// Metrics of [`bench`].
#[derive(Debug, Clone, Serialize)]
pub struct RegisterBench {
    pub quick: bool,
    /// Looping camera path with actors and dynamic background.
    pub synthetic: RegisterAccuracy,
    /// Goal: `synthetic.reg_rms_px ≤ 0.5`.
    pub goal_reg_rms_px: f64,
    pub goal_met: bool,
    /// Pan/zoom crop of `pedestrians_vtest.avi` (None when the file or ffmpeg is absent).
    pub real: Option<RegisterAccuracy>,
    /// Seconds to render the synthetic clip (not part of the registration time).
    pub render_s: f64,
}

pub use vsynth_panorama::accuracy::{registration_error, registration_error_with_lens};

fn accuracy(reg: &Registration, truth: &[Matrix3<f64>], secs: f64) -> RegisterAccuracy {
    let (w, h) = reg.frame_size;
    let (rms, worst) = registration_error(&reg.homographies, truth, w, h);
    let n = reg.homographies.len();
    RegisterAccuracy {
        frames: n,
        width: w,
        height: h,
        reg_rms_px: rms,
        reg_rms_px_tree: registration_error(&reg.tree_homographies, truth, w, h).0,
        reg_rms_px_sequential: registration_error(&reg.sequential_homographies, truth, w, h).0,
        reg_max_frame_rms_px: worst,
        linked: n - reg.unlinked.len(),
        unlinked: reg.unlinked.len(),
        edges: reg.edges.len(),
        relinked_edges: reg
            .edges
            .iter()
            .filter(|e| e.kind == vsynth_panorama::register::EdgeKind::Relinked)
            .count(),
        ba_iterations: reg.bundle.map_or(0, |b| b.iterations),
        ms_per_frame: 1000.0 * secs / n.max(1) as f64,
        warnings: reg.warnings.clone(),
    }
}

/// Register a camera-simulator clip and score it.
pub fn synthetic_accuracy(
    scene: &CameraSceneParams,
    params: &RegisterParams,
) -> Result<(RegisterAccuracy, f64), PanoramaError> {
    let t0 = Instant::now();
    let world = CameraWorld::new(scene)?;
    let frames = world.frames();
    let render_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let reg = register_frames(&frames, params, &NoProgress)?;
    let secs = t1.elapsed().as_secs_f64();
    Ok((accuracy(&reg, world.homographies(), secs), render_s))
}

/// Registration of a loop seen through a known radial lens, without and
/// with `k1` estimation (`radial_distortion` 0 and 1).
#[derive(Debug, Clone, Serialize)]
pub struct DistortedAccuracy {
    pub frames: usize,
    pub width: u32,
    pub height: u32,
    pub k1_truth: f64,
    /// Estimated `k1` with `radial_distortion: 1`.
    pub k1_estimate: f64,
    /// RMS error in undistorted reference pixels
    /// ([`registration_error_with_lens`]) without lens estimation.
    pub reg_rms_px_k0: f64,
    /// The same with `k1` estimated.
    pub reg_rms_px_k1: f64,
    /// Registration wall time per frame, ms, without and with the lens.
    pub ms_per_frame_k0: f64,
    pub ms_per_frame_k1: f64,
    pub unlinked_k1: usize,
}

/// Register `scene` (its `radial_k1`, `radial_k2` are the truth) with
/// `radial_distortion` 0 and 1 and score both in undistorted coordinates.
pub fn distorted_accuracy(scene: &CameraSceneParams) -> Result<DistortedAccuracy, PanoramaError> {
    let world = CameraWorld::new(scene)?;
    let frames = world.frames();
    let (w, h) = (scene.width, scene.height);
    let truth = RadialDistortion::new(scene.radial_k1, scene.radial_k2, w, h);
    let run = |k: usize| -> Result<(Registration, f64, f64), PanoramaError> {
        let params = RegisterParams {
            radial_distortion: k,
            ..RegisterParams::default()
        };
        let t = Instant::now();
        let reg = register_frames(&frames, &params, &NoProgress)?;
        let ms = 1000.0 * t.elapsed().as_secs_f64() / frames.len().max(1) as f64;
        let (rms, _) = registration_error_with_lens(
            &reg.homographies,
            &reg.lens,
            world.homographies(),
            &truth,
            w,
            h,
        );
        Ok((reg, rms, ms))
    };
    let (_, rms0, ms0) = run(0)?;
    let (reg1, rms1, ms1) = run(1)?;
    Ok(DistortedAccuracy {
        frames: scene.frames,
        width: w,
        height: h,
        k1_truth: scene.radial_k1,
        k1_estimate: reg1.lens.k1,
        reg_rms_px_k0: rms0,
        reg_rms_px_k1: rms1,
        ms_per_frame_k0: ms0,
        ms_per_frame_k1: ms1,
        unlinked_k1: reg1.unlinked.len(),
    })
}

/// The distorted loop of the benches: the default path seen through `k1 = 0.1`
/// (a frame corner moves by 10 % of the half diagonal).
pub fn distorted_scene(frames: usize, width: u32, height: u32) -> CameraSceneParams {
    CameraSceneParams {
        width,
        height,
        frames,
        radial_k1: 0.1,
        ..CameraSceneParams::default()
    }
}

/// The sample video, searched from the working directory upwards.
pub fn find_pedestrians_video() -> Option<PathBuf> {
    let rel = Path::new("shared/data/video/pedestrians_vtest.avi");
    let mut dir = std::env::current_dir().ok()?;
    loop {
        for base in [dir.clone(), dir.join("..")] {
            let p = base.join(rel);
            if p.exists() {
                return Some(p);
            }
        }
        let p = Path::new("/work").join(rel);
        if p.exists() {
            return Some(p);
        }
        if !dir.pop() {
            return None;
        }
    }
}

/// Crop `i` → source pixels: `[[z,0,ox],[0,z,oy],[0,0,1]]` for a known pan/zoom path.
fn crop_transform(i: usize, n: usize) -> Matrix3<f64> {
    let t = i as f64 / (n.max(2) - 1) as f64;
    let z = 1.0 + 0.15 * (std::f64::consts::PI * t).sin();
    let ox = 20.0 + 180.0 * t;
    let oy = 60.0 + 40.0 * (std::f64::consts::TAU * t).sin();
    Matrix3::new(z, 0.0, ox, 0.0, z, oy, 0.0, 0.0, 1.0)
}

/// Simulate a pan/zoom over the first `n` frames of the static-camera
/// pedestrians video (decoded through `vsynth_core::video`), register the
/// `w × h` crops and score them against the known crop homographies.
/// `Ok(None)` when the file or ffmpeg is missing.
pub fn real_footage_accuracy(
    n: usize,
    w: u32,
    h: u32,
    params: &RegisterParams,
) -> Result<Option<RegisterAccuracy>, PanoramaError> {
    let Some(path) = find_pedestrians_video() else {
        return Ok(None);
    };
    let limits = MediaLimits::default();
    if !video::ffmpeg_available(&limits) {
        return Ok(None);
    }
    let cache = std::env::temp_dir().join("vsynth-register-real-cache");
    let mut src: Box<dyn FrameSource> = video::open(&path, &limits, &cache)?;
    let count = (src.info().frame_count as usize).min(n);
    let mut crops = Vec::with_capacity(count);
    for i in 0..count {
        let f = src.frame(i as u64)?;
        let a = crop_transform(i, count);
        let planes = vsynth_core::imgproc::planes_from_rgb(&f);
        let crop = Frame::from_fn(w, h, |x, y| {
            let s = apply(&a, [x as f64, y as f64]);
            let mut px = [0u8; 3];
            for c in 0..3 {
                px[c] = (planes[c].sample(s[0] as f32, s[1] as f32) * 255.0)
                    .round()
                    .clamp(0.0, 255.0) as u8;
            }
            image::Rgb(px)
        });
        crops.push(crop);
    }
    let a0_inv = crop_transform(0, count)
        .try_inverse()
        .unwrap_or_else(Matrix3::identity);
    let truth: Vec<Matrix3<f64>> = (0..count)
        .map(|i| a0_inv * crop_transform(i, count))
        .collect();
    let t = Instant::now();
    let reg = register(
        &mut vsynth_core::video::MemorySource::new(crops, 10.0)?,
        params,
        &NoProgress,
    )?;
    Ok(Some(accuracy(&reg, &truth, t.elapsed().as_secs_f64())))
}

/// Run the registration bench: 300 frames at 640×360 on a looping path
/// (`quick`: 60 frames at 320×180), plus the real-footage check.
pub fn bench(quick: bool) -> Result<RegisterBench, PanoramaError> {
    let scene = if quick {
        CameraSceneParams {
            width: 320,
            height: 180,
            frames: 60,
            ..CameraSceneParams::default()
        }
    } else {
        CameraSceneParams::default()
    };
    let params = RegisterParams::default();
    let (synthetic, render_s) = synthetic_accuracy(&scene, &params)?;
    let real = if quick {
        real_footage_accuracy(30, 320, 240, &params)?
    } else {
        real_footage_accuracy(150, 480, 360, &params)?
    };
    let goal = 0.5;
    Ok(RegisterBench {
        quick,
        goal_met: synthetic.reg_rms_px <= goal && synthetic.unlinked == 0,
        synthetic,
        goal_reg_rms_px: goal,
        real,
        render_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quick_bench_meets_the_goal_and_registers_a_simulated_pan_over_real_footage() {
        let b = bench(true).unwrap();
        assert!(b.goal_met, "{:?}", b.synthetic);
        assert!(b.synthetic.reg_rms_px < b.synthetic.reg_rms_px_sequential);
        match b.real {
            None => eprintln!(
                "notice: pedestrians_vtest.avi or ffmpeg not found; real-footage check skipped"
            ),
            Some(acc) => {
                eprintln!("real footage: {acc:?}");
                assert_eq!(acc.unlinked, 0, "{:?}", acc.warnings);
                assert!(acc.reg_rms_px < 1.0, "{}", acc.reg_rms_px);
            }
        }
    }
}
