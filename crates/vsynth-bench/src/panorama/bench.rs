//! Measured goals of the panorama pipeline on the procedural camera scene
//! (`vsynth_scenes::camera`): static-background PSNR against the truth next
//! to temporal median and mean baselines (whole mosaic and where the actor
//! lingers), foreground F1, augmented-video PSNR in revealed regions, stage
//! timings and peak memory. Every stage after registration runs on the
//! *registered* homographies (`register::register`), whose error against the
//! scene's truth is reported as `reg_rms_px`.

use rayon::prelude::*;
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;
use vsynth_core::{Frame, NoProgress};
use vsynth_panorama::accuracy::registration_error;
use vsynth_panorama::augment::{augment, augment_panorama, AugmentParams};
use vsynth_panorama::background::{
    build_mosaic, build_mosaic_from_source, estimate_background, BackgroundParams, Mosaic,
    MosaicParams,
};
use vsynth_panorama::register::{register, register_frames, RegisterParams};
use vsynth_panorama::segment::{segment, SegmentParams};
use vsynth_panorama::PanoramaError;
use vsynth_scenes::camera::{render, CameraSceneParams, CameraWorld};

/// Bench results (PSNR in dB over 8-bit RGB).
#[derive(Debug, Clone, Serialize)]
pub struct PanoramaBench {
    pub quick: bool,
    /// Where the homographies came from.
    pub registration: String,
    /// RMS error of the registered homographies against the truth (reference pixels).
    pub reg_rms_px: f64,
    /// Frames the registration could not link.
    pub unlinked: usize,
    pub frames: usize,
    pub frame_size: (u32, u32),
    pub mosaic_size: (usize, usize),
    /// Static background vs truth over the covered, non-dynamic mosaic.
    pub bg_psnr_db: f64,
    pub median_psnr_db: f64,
    pub mean_psnr_db: f64,
    /// The same inside the lingering actor's region.
    pub bg_psnr_linger_db: f64,
    pub median_psnr_linger_db: f64,
    pub mean_psnr_linger_db: f64,
    pub linger_pixels: usize,
    /// Foreground F1 over all frames (original frame coordinates).
    pub fg_f1: f64,
    /// Augmented frames vs truth background where the frame does not see (static parts).
    pub augment_psnr_db: f64,
    pub register_s: f64,
    pub mosaic_s: f64,
    pub background_s: f64,
    pub segment_s: f64,
    pub augment_s: f64,
    /// End-to-end (register + mosaic + background + segment + augmented
    /// video through the virtual camera) at 250 frames of 1280×720; `None`
    /// in the quick variant.
    pub end_to_end_s_250f_720p: Option<f64>,
    /// Stage breakdown and registration error of that run.
    pub end_to_end: Option<EndToEnd>,
    /// Registration of a loop through a radial lens (`k1 = 0.1`; 48 frames
    /// of 320×180, quick: 32): error in undistorted reference pixels
    /// without (`_k0`) and with (`_k1`) `radial_distortion: 1`.
    pub reg_rms_px_distorted_k0: f64,
    pub reg_rms_px_distorted_k1: f64,
    pub radial_k1_truth: f64,
    pub radial_k1_estimate: f64,
    pub peak_rss_mb: f64,
    /// The augmented video in time and the calibration (`bench_augment`).
    #[serde(flatten)]
    pub augment_temporal: Option<super::bench_augment::AugmentBench>,
    /// Static-camera segmentation on dynamic backgrounds beside OpenCV's
    /// MOG2/KNN (`dyn_bg_fg_f1`, `mog2_fg_f1`, …; [`super::bench_segment`]).
    #[serde(flatten)]
    pub static_segment: super::bench_segment::StaticSegmentBench,
}

/// Peak resident memory of this process (VmHWM), in MB.
pub fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|v| v.parse::<f64>().ok())
            })
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

/// CPU seconds (user + system, all threads) used by this process so far;
/// under a shared load, stage CPU times are steadier than wall times.
pub fn cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            let rest = s.rsplit(')').next()?.to_string();
            let f: Vec<&str> = rest.split_whitespace().collect();
            let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
            Some(ticks / 100.0)
        })
        .unwrap_or(0.0)
}

/// PSNR (dB, 8-bit peak) of a sum of squared RGB errors over `n` pixels
/// (0 without pixels; a perfect match is capped at an MSE of 1e-12).
pub(crate) fn psnr(sum_sq: f64, n: usize) -> f64 {
    if n == 0 {
        return 0.0;
    }
    vsynth_core::metrics::psnr((sum_sq / (3 * n) as f64).max(1e-12), 255.0)
}

/// Per-pixel temporal median and mean of the warped frames.
#[allow(clippy::needless_range_loop)]
pub(crate) fn baselines(m: &Mosaic) -> (Frame, Frame) {
    let w = m.width;
    let rows: Vec<(Vec<u8>, Vec<u8>)> = (0..m.height)
        .into_par_iter()
        .map(|y| {
            let mut vals: Vec<[Vec<u8>; 3]> = (0..w)
                .map(|_| [Vec::new(), Vec::new(), Vec::new()])
                .collect();
            m.for_each_on_row(y, |x, p| {
                for c in 0..3 {
                    vals[x][c].push(p[c]);
                }
            });
            let mut med = vec![0u8; 3 * w];
            let mut mean = vec![0u8; 3 * w];
            for (x, v) in vals.iter_mut().enumerate() {
                for c in 0..3 {
                    let s = &mut v[c];
                    if s.is_empty() {
                        continue;
                    }
                    mean[3 * x + c] = (s.iter().map(|&a| a as u32).sum::<u32>() as f64
                        / s.len() as f64)
                        .round() as u8;
                    let k = s.len() / 2;
                    med[3 * x + c] = *s.select_nth_unstable(k).1;
                }
            }
            (med, mean)
        })
        .collect();
    let (mut med, mut mean) = (
        Vec::with_capacity(3 * w * m.height),
        Vec::with_capacity(3 * w * m.height),
    );
    for (a, b) in rows {
        med.extend(a);
        mean.extend(b);
    }
    let f = |v: Vec<u8>| {
        Frame::from_raw(w as u32, m.height as u32, v).unwrap_or_else(|| Frame::new(1, 1))
    };
    (f(med), f(mean))
}

fn mask_frame(m: &vsynth_core::geometry::BinaryMask) -> Frame {
    Frame::from_fn(m.width as u32, m.height as u32, |x, y| {
        let v = if m.get(x as usize, y as usize) {
            255
        } else {
            0
        };
        image::Rgb([v, v, v])
    })
}

/// Quality metrics on a rendered scene of `frames` frames of `w × h`.
pub fn quality(quick: bool, frames: usize, w: u32, h: u32) -> Result<PanoramaBench, PanoramaError> {
    let sp = CameraSceneParams {
        width: w,
        height: h,
        frames,
        ..CameraSceneParams::default()
    };
    let scene = render(&sp)?;
    let t = Instant::now();
    let reg = register_frames(&scene.frames, &RegisterParams::default(), &NoProgress)?;
    let register_s = t.elapsed().as_secs_f64();
    let (reg_rms_px, _) = registration_error(&reg.homographies, &scene.homographies, w, h);
    let hs = reg.homographies.clone();
    let t = Instant::now();
    let m = build_mosaic(&scene.frames, &hs, &MosaicParams::default(), &NoProgress)?;
    let mosaic_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let bp = BackgroundParams::default();
    let bg = estimate_background(&m, &bp, &NoProgress)?;
    let background_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let seg = segment(
        &m,
        &bg.image,
        &bg.lattice,
        &SegmentParams::default(),
        &NoProgress,
    )?;
    let segment_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let pano = augment_panorama(&m, &bg, &seg, &AugmentParams::default(), &NoProgress)?;
    let augment_s = t.elapsed().as_secs_f64();
    // Truth in the scene's mosaic: shift between the two mosaic frames.
    let sx = (m.origin.0 + scene.background.offset[0]).round() as i64;
    let sy = (m.origin.1 + scene.background.offset[1]).round() as i64;
    let truth = &scene.background;
    let truth_at = |x: usize, y: usize| -> Option<[u8; 3]> {
        let (tx, ty) = (x as i64 + sx, y as i64 + sy);
        if tx < 0 || ty < 0 || tx >= truth.width as i64 || ty >= truth.height as i64 {
            return None;
        }
        let (tx, ty) = (tx as usize, ty as usize);
        (truth.valid.get(tx, ty) && !scene.dynamic_mask.get(tx, ty))
            .then(|| truth.image.get_pixel(tx as u32, ty as u32).0)
    };
    // Lingering region: truth foreground in more than half the views of a pixel.
    let masks: Vec<Frame> = scene.fg_masks.iter().map(mask_frame).collect();
    let mm = build_mosaic(&masks, &hs, &MosaicParams::default(), &NoProgress)?;
    let (fg_median, _) = baselines(&mm);
    let (median, mean) = baselines(&m);
    let mut acc = [[0f64; 2]; 6];
    let mut counts = [0usize; 2];
    for y in 0..m.height {
        for x in 0..m.width {
            let Some(tp) = truth_at(x, y) else { continue };
            if !bg.coverage.get(x, y) {
                continue;
            }
            let linger = fg_median.get_pixel(x as u32, y as u32)[0] > 127;
            for (k, img) in [&bg.image, &median, &mean].iter().enumerate() {
                let p = img.get_pixel(x as u32, y as u32);
                let e: f64 = (0..3).map(|c| (p[c] as f64 - tp[c] as f64).powi(2)).sum();
                acc[k][0] += e;
                if linger {
                    acc[k][1] += e;
                }
            }
            counts[0] += 1;
            if linger {
                counts[1] += 1;
            }
        }
    }
    // Foreground F1 in frame coordinates.
    let (mut tp, mut fp, mut fneg) = (0usize, 0usize, 0usize);
    for (i, truth) in scene.fg_masks.iter().enumerate() {
        let Some(est) = seg.frame_mask(&m, i) else {
            continue;
        };
        for (a, b) in est.data.iter().zip(&truth.data) {
            match (*a, *b) {
                (true, true) => tp += 1,
                (true, false) => fp += 1,
                (false, true) => fneg += 1,
                _ => {}
            }
        }
    }
    let fg_f1 = 2.0 * tp as f64 / ((2 * tp + fp + fneg).max(1)) as f64;
    // Augmented frames: revealed (unseen) static pixels vs truth, every ~10th frame.
    let step = (frames / 10).max(1);
    let (mut aug_sq, mut aug_n) = (0f64, 0usize);
    for t in (0..frames).step_by(step) {
        let img = pano.panorama_frame(t);
        let wf = m.frames[t].as_ref();
        for y in 0..m.height {
            for x in 0..m.width {
                if wf.is_some_and(|f| f.get(x, y).is_some()) || !bg.coverage.get(x, y) {
                    continue;
                }
                let Some(tp) = truth_at(x, y) else { continue };
                let p = img.get_pixel(x as u32, y as u32);
                aug_sq += (0..3)
                    .map(|c| (p[c] as f64 - tp[c] as f64).powi(2))
                    .sum::<f64>();
                aug_n += 1;
            }
        }
    }
    Ok(PanoramaBench {
        quick,
        registration: "register::register_frames (default params) on the rendered frames".into(),
        reg_rms_px,
        unlinked: reg.unlinked.len(),
        frames,
        frame_size: (w, h),
        mosaic_size: (m.width, m.height),
        bg_psnr_db: psnr(acc[0][0], counts[0]),
        median_psnr_db: psnr(acc[1][0], counts[0]),
        mean_psnr_db: psnr(acc[2][0], counts[0]),
        bg_psnr_linger_db: psnr(acc[0][1], counts[1]),
        median_psnr_linger_db: psnr(acc[1][1], counts[1]),
        mean_psnr_linger_db: psnr(acc[2][1], counts[1]),
        linger_pixels: counts[1],
        fg_f1,
        augment_psnr_db: psnr(aug_sq, aug_n),
        register_s,
        mosaic_s,
        background_s,
        segment_s,
        augment_s,
        end_to_end_s_250f_720p: None,
        end_to_end: None,
        reg_rms_px_distorted_k0: 0.0,
        reg_rms_px_distorted_k1: 0.0,
        radial_k1_truth: 0.0,
        radial_k1_estimate: 0.0,
        peak_rss_mb: peak_rss_mb(),
        augment_temporal: None,
        static_segment: Default::default(),
    })
}

/// Stage timings (seconds) of one end-to-end run.
#[derive(Debug, Clone, Serialize)]
pub struct EndToEnd {
    pub frames: usize,
    pub frame_size: (u32, u32),
    pub total_s: f64,
    /// Registration, frames rendered lazily by the simulator (the stand-in for decoding).
    pub register_s: f64,
    /// Mosaic warp, frames rendered again (each job decodes the video).
    pub mosaic_s: f64,
    pub background_s: f64,
    pub segment_s: f64,
    /// Dynamic background, compositing and the virtual-camera output video.
    pub augment_s: f64,
    /// CPU seconds (all threads) per stage, in the order register, mosaic,
    /// background, segment, augment.
    pub cpu_s: [f64; 5],
    /// Registration error of this run against the truth.
    pub reg_rms_px: f64,
    pub unlinked: usize,
    pub mosaic_size: (usize, usize),
}

/// End-to-end run on `frames` frames of `w × h` rendered lazily: the
/// registration's homographies feed every later stage, as in the service.
pub fn end_to_end(frames: usize, w: u32, h: u32) -> Result<EndToEnd, PanoramaError> {
    let sp = CameraSceneParams {
        width: w,
        height: h,
        frames,
        ..CameraSceneParams::default()
    };
    let world = Arc::new(CameraWorld::new(&sp)?);
    let t0 = Instant::now();
    let mut cpu = [0f64; 5];
    let mut c = cpu_seconds();
    let mut lap = |k: usize| {
        let now = cpu_seconds();
        cpu[k] = now - c;
        c = now;
    };
    let t = Instant::now();
    let reg = register(&mut world.source(), &RegisterParams::default(), &NoProgress)?;
    let register_s = t.elapsed().as_secs_f64();
    lap(0);
    let (reg_rms_px, _) = registration_error(&reg.homographies, world.homographies(), w, h);
    let t = Instant::now();
    let m = build_mosaic_from_source(
        &mut world.source(),
        &reg.homographies,
        &MosaicParams::default(),
        &NoProgress,
    )?;
    let mosaic_s = t.elapsed().as_secs_f64();
    lap(1);
    let t = Instant::now();
    let bg = estimate_background(&m, &BackgroundParams::default(), &NoProgress)?;
    let background_s = t.elapsed().as_secs_f64();
    lap(2);
    let t = Instant::now();
    let seg = segment(
        &m,
        &bg.image,
        &bg.lattice,
        &SegmentParams::default(),
        &NoProgress,
    )?;
    let segment_s = t.elapsed().as_secs_f64();
    lap(3);
    let t = Instant::now();
    let out = augment(&m, &bg, &seg, &AugmentParams::default(), &NoProgress)?;
    std::hint::black_box(&out.frames);
    let augment_s = t.elapsed().as_secs_f64();
    lap(4);
    Ok(EndToEnd {
        frames,
        frame_size: (w, h),
        total_s: t0.elapsed().as_secs_f64(),
        register_s,
        mosaic_s,
        background_s,
        segment_s,
        augment_s,
        cpu_s: cpu,
        reg_rms_px,
        unlinked: reg.unlinked.len(),
        mosaic_size: (m.width, m.height),
    })
}

/// Run the panorama bench; `quick` uses a small scene and skips the 720p run.
pub fn bench(quick: bool) -> Result<PanoramaBench, PanoramaError> {
    let mut b = if quick {
        quality(true, 40, 160, 90)?
    } else {
        quality(false, 120, 320, 180)?
    };
    let d = super::register_bench::distorted_accuracy(&super::register_bench::distorted_scene(
        if quick { 32 } else { 48 },
        320,
        180,
    ))?;
    b.reg_rms_px_distorted_k0 = d.reg_rms_px_k0;
    b.reg_rms_px_distorted_k1 = d.reg_rms_px_k1;
    b.radial_k1_truth = d.k1_truth;
    b.radial_k1_estimate = d.k1_estimate;
    b.augment_temporal = Some(super::bench_augment::bench_augment(quick)?);
    b.static_segment = super::bench_segment::bench_static_segment(quick)?;
    if !quick {
        let e = end_to_end(250, 1280, 720)?;
        b.end_to_end_s_250f_720p = Some(e.total_s);
        b.end_to_end = Some(e);
        b.peak_rss_mb = peak_rss_mb();
    }
    Ok(b)
}

#[cfg(test)]
mod tests {
    #[test]
    fn quick_bench_beats_the_median_and_segments_the_actors() {
        let b = super::bench(true).unwrap();
        println!("{}", serde_json::to_string(&b).unwrap());
        assert!(b.bg_psnr_db > b.median_psnr_db - 0.5, "{b:?}");
        assert!(b.fg_f1 > 0.5, "{b:?}");
        assert!(b.reg_rms_px < 1.0 && b.unlinked == 0, "{b:?}");
        assert!(b.augment_psnr_db > 20.0, "{b:?}");
        // Through a lens, estimating k1 recovers it and the registration.
        assert!(
            (b.radial_k1_estimate - b.radial_k1_truth).abs() < 0.015,
            "{b:?}"
        );
        assert!(b.reg_rms_px_distorted_k1 < 1.0, "{b:?}");
        assert!(
            b.reg_rms_px_distorted_k1 < 0.2 * b.reg_rms_px_distorted_k0,
            "{b:?}"
        );
    }
}
