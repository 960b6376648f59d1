//! Before/after MP4s of the augmented panoramic video (issue #19): the whole
//! augmented mosaic per frame, once without eq. 4.25 and seam blending
//! (`lambda = 0`, `seam_band_px = 0`: "before") and once with the defaults
//! ("after"). Run by `scripts/augment_before_after.sh`; by hand:
//!
//! `cargo run --release -p vsynth-bench --example augment_before_after -- OUT_DIR [REAL_VIDEO]`
//!
//! - `OUT_DIR/dynamic_pan_{before,after}.mp4`: the procedural panning scene
//!   with water, a wheel and foliage (`vsynth_scenes::dynamic_pan`, 192×128
//!   frames over a 512-px world, 160 frames, truth homographies).
//! - with `REAL_VIDEO` (a static-camera clip, e.g.
//!   `../shared/data/video/traffic_overpass.avi`): a pan is made from it by
//!   cropping a window that sweeps across the frame (so parts of the scene go
//!   unseen and must be filled), the crops are registered for real, and
//!   `OUT_DIR/real_{before,after}.mp4` are written. `AB_FRAMES` (default 160)
//!   and `AB_START` (default 0) choose the stretch of the clip.
//!
//! Prints one JSON line per clip with the temporal seam figures of both runs.

use nalgebra::Matrix3;
use std::path::{Path, PathBuf};
use vsynth_core::video::{self, MediaLimits, OutputFormat};
use vsynth_core::{Frame, NoProgress};
use vsynth_panorama::augment::{augment_panorama, AugmentParams, AugmentedPanorama};
use vsynth_panorama::background::{
    build_mosaic, estimate_background, BackgroundParams, Mosaic, MosaicParams,
};
use vsynth_panorama::register::{register_frames, RegisterParams};
use vsynth_panorama::segment::{segment, SegmentParams};
use vsynth_scenes::dynamic_pan::{DynamicPan, DynamicPanParams};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn env_usize(k: &str, d: usize) -> usize {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}

/// Mean frame-to-frame change (8-bit levels) of filled pixels, and the
/// share of filled pixel-frames.
fn fill_change(pano: &AugmentedPanorama, m: &Mosaic) -> (f64, f64) {
    let (mut d, mut n, mut filled, mut all) = (0f64, 0usize, 0usize, 0usize);
    let mut prev: Option<Frame> = None;
    for t in 0..m.frames.len() {
        let cur = pano.panorama_frame(t);
        for y in 0..m.height {
            for x in 0..m.width {
                all += 1;
                if pano.from_frame(t, x, y) || pano.pixel(t, x, y).is_none() {
                    continue;
                }
                filled += 1;
                if let Some(p) = &prev {
                    if t > 0 && !pano.from_frame(t - 1, x, y) {
                        let (a, b) = (
                            cur.get_pixel(x as u32, y as u32),
                            p.get_pixel(x as u32, y as u32),
                        );
                        d += (0..3)
                            .map(|c| (a[c] as f64 - b[c] as f64).abs())
                            .sum::<f64>()
                            / 3.0;
                        n += 1;
                    }
                }
            }
        }
        prev = Some(cur);
    }
    (d / n.max(1) as f64, filled as f64 / all.max(1) as f64)
}

/// Write the augmented mosaic of every frame (cropped to even sides).
fn write_mp4(pano: &AugmentedPanorama, m: &Mosaic, path: &Path, fps: f64) -> Res<()> {
    let (w, h) = ((m.width & !1) as u32, (m.height & !1) as u32);
    let mut sink =
        video::create_writer(path, OutputFormat::Mp4, w, h, fps, &MediaLimits::default())?;
    for t in 0..m.frames.len() {
        let f = pano.panorama_frame(t);
        let f = image::imageops::crop_imm(&f, 0, 0, w, h).to_image();
        sink.push(&f)?;
    }
    sink.finish()?;
    Ok(())
}

/// Mosaic, background and segmentation, then both augmentations → MP4s.
fn before_after(
    name: &str,
    frames: &[Frame],
    hs: &[Option<Matrix3<f64>>],
    out: &Path,
    fps: f64,
) -> Res<()> {
    let m = build_mosaic(frames, hs, &MosaicParams::default(), &NoProgress)?;
    let bg = estimate_background(&m, &BackgroundParams::default(), &NoProgress)?;
    let seg = segment(
        &m,
        &bg.image,
        &bg.lattice,
        &SegmentParams::default(),
        &NoProgress,
    )?;
    let before_p = AugmentParams {
        lambda: 0.0,
        seam_band_px: 0,
        ..AugmentParams::default()
    };
    let mut report = serde_json::Map::new();
    report.insert("clip".into(), name.into());
    report.insert(
        "mosaic".into(),
        format!("{}x{}, {} frames", m.width, m.height, m.frames.len()).into(),
    );
    for (tag, p) in [("before", before_p), ("after", AugmentParams::default())] {
        let pano = augment_panorama(&m, &bg, &seg, &p, &NoProgress)?;
        let (change, share) = fill_change(&pano, &m);
        let path = out.join(format!("{name}_{tag}.mp4"));
        write_mp4(&pano, &m, &path, fps)?;
        report.insert(format!("{tag}_fill_change"), change.into());
        report.insert("filled_share".into(), share.into());
        report.insert(format!("{tag}_mp4"), path.display().to_string().into());
    }
    println!("{}", serde_json::Value::Object(report));
    Ok(())
}

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = PathBuf::from(args.first().ok_or("usage: OUT_DIR [REAL_VIDEO]")?);
    std::fs::create_dir_all(&out)?;

    let sp = DynamicPanParams {
        width: 192,
        height: 128,
        world_width: 512,
        frames: 160,
        ..DynamicPanParams::default()
    };
    let scene = DynamicPan::new(&sp)?;
    let frames = scene.frames()?;
    let hs: Vec<Option<Matrix3<f64>>> = scene.homographies.iter().map(|h| Some(*h)).collect();
    before_after("dynamic_pan", &frames, &hs, &out, 25.0)?;

    let Some(real) = args.get(1) else {
        return Ok(());
    };
    let cache = out.join("index-cache");
    std::fs::create_dir_all(&cache)?;
    let mut src = video::open(Path::new(real), &MediaLimits::default(), &cache)?;
    let info = src.info().clone();
    let (start, n) = (env_usize("AB_START", 0), env_usize("AB_FRAMES", 160));
    let n = n.min((info.frame_count as usize).saturating_sub(start));
    if n < 8 {
        return Err(format!("{real}: fewer than 8 frames from {start}").into());
    }
    // A window of 60 % of the width sweeping across and back once.
    let (fw, fh) = (info.width, info.height);
    let cw = ((fw as f64 * 0.6) as u32) & !1;
    let span = (fw - cw) as f64;
    let mut crops = Vec::with_capacity(n);
    for i in 0..n {
        let f = src.frame((start + i) as u64)?;
        let s = i as f64 / (n - 1) as f64;
        let x = (span * (1.0 - (std::f64::consts::TAU * s).cos()) / 2.0).round() as u32;
        crops.push(image::imageops::crop_imm(&f, x, 0, cw, fh).to_image());
    }
    let reg = register_frames(&crops, &RegisterParams::default(), &NoProgress)?;
    for w in &reg.warnings {
        eprintln!("registration warning: {w}");
    }
    before_after("real", &crops, &reg.homographies, &out, info.fps)?;
    Ok(())
}
