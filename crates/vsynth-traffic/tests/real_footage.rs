//! Real footage: propose → analyze → synthesize on the first 300 frames of
//! `traffic_overpass.avi` (skipped with a notice when the data folder is absent).

use std::process::Command;
use std::time::Instant;

use vsynth_core::background::{temporal_median, MedianParams};
use vsynth_core::video::MemorySource;
use vsynth_core::{Frame, NoProgress};
use vsynth_traffic::{
    analyze_with_background, preset, propose_with_background, synthesize, AnalyzeParams,
    PresetParams, ProposeParams, SynthParams,
};

fn decode(path: &std::path::Path, frames: usize) -> Option<Vec<Frame>> {
    let out = Command::new("ffmpeg")
        .args(["-loglevel", "error", "-i"])
        .arg(path)
        .args([
            "-frames:v",
            &frames.to_string(),
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "pipe:1",
        ])
        .output()
        .ok()?;
    let (w, h) = (320usize, 240usize);
    let n = out.stdout.len() / (w * h * 3);
    (n > 0).then(|| {
        (0..n)
            .filter_map(|i| {
                Frame::from_raw(
                    w as u32,
                    h as u32,
                    out.stdout[i * w * h * 3..(i + 1) * w * h * 3].to_vec(),
                )
            })
            .collect()
    })
}

#[test]
fn real_overpass_footage_runs_propose_analyze_and_synthesize() {
    let Some(path) = vsynth_core::testing::shared_file("video/traffic_overpass.avi") else {
        return;
    };
    let ffmpeg = std::process::Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok();
    if !vsynth_core::testing::require("ffmpeg", ffmpeg) {
        return;
    }
    // With ffmpeg present, a decode failure is a failure, not a skip.
    let frames = decode(&path, 300).expect("the shared overpass clip decodes");
    let n = frames.len();
    let mut src = MemorySource::new(frames, 60.0).unwrap();
    let t0 = Instant::now();
    let bg = temporal_median(&mut src, &MedianParams::default(), &NoProgress).unwrap();
    println!("frames {n}, background {:.2}s", t0.elapsed().as_secs_f64());
    let t1 = Instant::now();
    let props =
        propose_with_background(&mut src, &bg, &ProposeParams::default(), &NoProgress).unwrap();
    println!(
        "proposals: {} in {:.2}s",
        props.len(),
        t1.elapsed().as_secs_f64()
    );
    for p in &props {
        let k = &p.annotation.keyframes;
        println!(
            "  {:?} isolation {:.2} track {} frames {}..{} windows {:?} .. {:?}",
            p.annotation.id,
            p.isolation,
            p.track_len,
            p.first_frame,
            p.last_frame,
            k[0].window,
            k[k.len() - 1].window
        );
    }
    assert!(!props.is_empty(), "no proposals on real footage");
    // Analyse the top proposals, skipping any whose trajectory cannot be fitted.
    let mut chosen = Vec::new();
    for p in props.iter().take(6) {
        if chosen.len() == 3 {
            break;
        }
        let mut trial = chosen.clone();
        trial.push(p.annotation.clone());
        match analyze_with_background(
            &mut src,
            &bg,
            None,
            &trial,
            &AnalyzeParams::default(),
            &NoProgress,
        ) {
            Ok(_) => chosen = trial,
            Err(e) => println!("  skipping {:?}: {e}", p.annotation.id),
        }
    }
    assert!(!chosen.is_empty());
    let t2 = Instant::now();
    let scene = analyze_with_background(
        &mut src,
        &bg,
        None,
        &chosen,
        &AnalyzeParams::default(),
        &NoProgress,
    )
    .unwrap();
    println!("analysis of {} vehicles: {:.2}s ({:.2}s/vehicle), compression {:.2}x, lanes {}, horizon {:.1}", scene.vehicles.len(), t2.elapsed().as_secs_f64(), t2.elapsed().as_secs_f64() / scene.vehicles.len() as f64, scene.stats.compression_ratio, scene.road.lanes, scene.road.horizon_y);
    for v in &scene.vehicles {
        println!(
            "  {} lane {} span {}..{} observed {} k {} recon {:.2} dB sprite {}x{}",
            v.id,
            v.lane,
            v.first_frame,
            v.last_frame,
            v.observed.iter().filter(|o| **o).count(),
            v.k(),
            v.recon_psnr_db,
            v.sprite_width,
            v.sprite_height
        );
        assert!(v.recon_psnr_db > 20.0);
    }
    let out_dir = std::env::temp_dir().join("vsynth_traffic_real");
    let _ = std::fs::create_dir_all(&out_dir);
    for name in ["jam", "sudden_stop", "reverse"] {
        let sc = preset(
            &scene,
            name,
            &PresetParams {
                duration_s: 3.0,
                fps: Some(30.0),
                seed: 2,
                density: 1.0,
            },
        )
        .unwrap();
        let t = Instant::now();
        let mut objects = 0usize;
        let summary = synthesize(
            &scene,
            &sc,
            &SynthParams::default(),
            &NoProgress,
            |f, frame, truth| {
                objects += truth.objects.len();
                if f == 45 {
                    let _ = frame.save(out_dir.join(format!("{name}_045.png")));
                }
                Ok(())
            },
        )
        .unwrap();
        println!(
            "  {name}: {} instances, {} frames, {} object-frames, {:.1} fps",
            sc.instances.len(),
            summary.frames,
            objects,
            summary.frames as f64 / t.elapsed().as_secs_f64()
        );
    }
}
