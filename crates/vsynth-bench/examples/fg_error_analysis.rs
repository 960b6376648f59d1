//! Per-category foreground errors of the moving-camera segmentation on the
//! procedural camera scene (edges, dynamic background, elsewhere; per
//! decile of the clip), by hand:
//! `cargo run --release -p vsynth-bench --example fg_error_analysis`
//! (`FG_FRAMES`, `FG_SEED`, `FG_RUNS`, `FG_GAP`, `FG_LAMBDA100`, `FG_ITERS`
//! override the scene and the segmentation settings).

use nalgebra::Matrix3;
use std::time::Instant;
use vsynth_bench::panorama::bench::cpu_seconds;
use vsynth_core::geometry::{dilate, erode};
use vsynth_core::NoProgress;
use vsynth_panorama::background::{
    build_mosaic, estimate_background, BackgroundParams, MosaicParams,
};
use vsynth_panorama::segment::{segment, SegmentParams};
use vsynth_scenes::camera::{render, CameraSceneParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let frames: usize = std::env::var("FG_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(120);
    let sp = CameraSceneParams {
        width: 320,
        height: 180,
        frames,
        seed: std::env::var("FG_SEED")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(1),
        ..CameraSceneParams::default()
    };
    let scene = render(&sp)?;
    let hs: Vec<Option<Matrix3<f64>>> = scene.homographies.iter().map(|h| Some(*h)).collect();
    let m = build_mosaic(&scene.frames, &hs, &MosaicParams::default(), &NoProgress)?;
    let bg = estimate_background(&m, &BackgroundParams::default(), &NoProgress)?;
    let env = |k: &str, d: usize| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let dp = SegmentParams::default();
    let sp = SegmentParams {
        mode_runs: env("FG_RUNS", dp.mode_runs),
        mode_gap: env("FG_GAP", dp.mode_gap),
        smoothness: env("FG_LAMBDA100", (dp.smoothness * 100.0) as usize) as f32 / 100.0,
        smooth_iterations: env("FG_ITERS", dp.smooth_iterations),
        ..dp
    };
    let (t, c) = (Instant::now(), cpu_seconds());
    let seg = segment(&m, &bg.image, &bg.lattice, &sp, &NoProgress)?;
    println!(
        "segment {:.2}s wall, {:.2}s cpu",
        t.elapsed().as_secs_f64(),
        cpu_seconds() - c
    );
    // fp: [edge, dynamic, other]; fn: [edge, interior]
    let mut fp = [0usize; 3];
    let mut fneg = [0usize; 2];
    let mut tp = 0usize;
    let mut fn_dyn = 0usize;
    let mut per_decile = vec![[0usize; 3]; 10];
    for (i, truth) in scene.fg_masks.iter().enumerate() {
        let est = seg.frame_mask(&m, i).ok_or("an unregistered frame")?;
        let near = dilate(truth, 2);
        let core = erode(truth, 2);
        let h = scene.mosaic_from_frame(i);
        let d = &mut per_decile[i * 10 / frames];
        for y in 0..truth.height {
            for x in 0..truth.width {
                let (a, b) = (est.get(x, y), truth.get(x, y));
                match (a, b) {
                    (true, true) => {
                        tp += 1;
                        d[0] += 1
                    }
                    (true, false) => {
                        d[1] += 1;
                        let q = h * nalgebra::Vector3::new(x as f64, y as f64, 1.0);
                        let (mx, my) = (q.x / q.z, q.y / q.z);
                        let dynamic = mx >= 0.0
                            && my >= 0.0
                            && scene
                                .dynamic_mask
                                .get_or_false(mx.round() as isize, my.round() as isize);
                        if near.get(x, y) {
                            fp[0] += 1
                        } else if dynamic {
                            fp[1] += 1
                        } else {
                            fp[2] += 1
                        }
                    }
                    (false, true) => {
                        d[2] += 1;
                        let q = h * nalgebra::Vector3::new(x as f64, y as f64, 1.0);
                        let (mx, my) = (q.x / q.z, q.y / q.z);
                        if mx >= 0.0
                            && my >= 0.0
                            && scene
                                .dynamic_mask
                                .get_or_false(mx.round() as isize, my.round() as isize)
                        {
                            fn_dyn += 1;
                        }
                        if core.get(x, y) {
                            fneg[1] += 1
                        } else {
                            fneg[0] += 1
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    let f1 =
        2.0 * tp as f64 / (2 * tp + fp.iter().sum::<usize>() + fneg.iter().sum::<usize>()) as f64;
    println!("fn over truth-dynamic pixels {fn_dyn}");
    println!("f1 {f1:.4} tp {tp} fp[edge,dyn,other] {fp:?} fn[edge,interior] {fneg:?}");
    for (k, d) in per_decile.iter().enumerate() {
        println!("decile {k}: tp {} fp {} fn {}", d[0], d[1], d[2]);
    }
    let dyn_nodes = seg.dynamic_nodes.iter().filter(|d| **d).count();
    println!("dynamic nodes {dyn_nodes}/{}", seg.dynamic_nodes.len());
    Ok(())
}
