//! `vsynth demo`: the shipped demo jobs, end to end on built-in procedural inputs.

use std::collections::BTreeMap;
use std::path::Path;

use vsynth_core::video::{self, FrameSource, MediaLimits, OutputFormat};
use vsynth_scenes::shapes::{ShapesParams, ShapesScene};

type DemoResult = Result<(), Box<dyn std::error::Error + Send + Sync>>;

pub fn run(out: &Path) -> DemoResult {
    std::fs::create_dir_all(out)?;
    let workers = crate::config::default_workers();
    let limits = MediaLimits::default();

    println!("== static camera with moving shapes (procedural, exact background known)");
    let mut scene = ShapesScene::new(&ShapesParams::default());
    let input = out.join("shapes.y4m");
    write_y4m(&mut scene, &input, &limits)?;
    scene
        .background()
        .save(out.join("shapes-true-background.png"))?;
    println!("input: {}", input.display());

    let inputs = BTreeMap::from([("video".to_string(), input.clone())]);
    println!("-- media.probe");
    crate::local::run_job(
        "media.probe",
        inputs.clone(),
        &serde_json::json!({}),
        &out.join("probe"),
        workers,
        false,
    )?;
    println!("-- background.median");
    crate::local::run_job(
        "background.median",
        inputs.clone(),
        &serde_json::json!({}),
        &out.join("median"),
        workers,
        false,
    )?;
    let format = if video::ffmpeg_available(&limits) {
        "mp4"
    } else {
        "zip"
    };
    println!("-- media.transcode to {format}");
    crate::local::run_job(
        "media.transcode",
        inputs,
        &serde_json::json!({"format": format, "width": 160}),
        &out.join("transcode"),
        workers,
        false,
    )?;

    traffic(out, workers, &limits)?;
    sprites(out, workers, &limits)?;
    pose(out, workers)?;
    panorama(out, workers, &limits)?;
    println!("demo outputs are in {}", out.display());
    Ok(())
}

/// Traffic (thesis ch. 2): analyse a procedural road clip with exact annotations, render `sudden_stop`.
fn traffic(out: &Path, workers: usize, limits: &MediaLimits) -> DemoResult {
    println!("== traffic: procedural road, 3 annotated vehicles");
    let clip = vsynth_bench::traffic::procedural::procedural_clip(320, 240, 3, 90, 5);
    let mut src = vsynth_core::video::MemorySource::new(clip.frames.clone(), 30.0)?;
    let input = out.join("road.y4m");
    write_y4m(&mut src, &input, limits)?;
    let analysis = out.join("traffic-analyze");
    crate::local::run_job(
        "traffic.analyze",
        BTreeMap::from([("video".to_string(), input)]),
        &serde_json::json!({"vehicles": clip.annotations}),
        &analysis,
        workers,
        false,
    )?;
    println!("-- traffic.synthesize sudden_stop");
    crate::local::run_job(
        "traffic.synthesize",
        BTreeMap::from([("scene".to_string(), analysis.join("scene.bin"))]),
        &serde_json::json!({"preset": "sudden_stop", "preset_options": {"duration_s": 4.0}}),
        &out.join("traffic-sudden-stop"),
        workers,
        false,
    )?;
    Ok(())
}

/// Articulated sprites (thesis §3.3): a jumping-jack puppet performs a waving motion.
fn sprites(out: &Path, workers: usize, limits: &MediaLimits) -> DemoResult {
    use vsynth_scenes::puppet::{clip, Motion};
    println!("== sprites: a jumping-jack puppet animated into a wave");
    let (frames, source) = clip(Motion::JumpingJacks, 72, 320, 240, 24.0);
    let (_, target) = clip(Motion::Wave, 48, 320, 240, 24.0);
    let mut src = vsynth_core::video::MemorySource::new(frames, 24.0)?;
    let input = out.join("puppet.y4m");
    write_y4m(&mut src, &input, limits)?;
    let seq = |poses: &[vsynth_scenes::puppet::Pose]| {
        let frames: Vec<_> = poses
            .iter()
            .map(|p| serde_json::json!({"joints": p.to_vec()}))
            .collect();
        serde_json::json!({"topology": "human21", "fps": 24.0, "frames": frames})
    };
    crate::local::run_job(
        "sprites.animate",
        BTreeMap::from([("video".to_string(), input)]),
        &serde_json::json!({"source_skeletons": seq(&source), "target_skeletons": seq(&target)}),
        &out.join("sprites-animate"),
        workers,
        false,
    )?;
    Ok(())
}

/// Image-based pose synthesis (thesis §3.4): a clothed puppet in a new pose from three photos.
fn pose(out: &Path, workers: usize) -> DemoResult {
    println!("== pose: a clothed puppet synthesised in a new pose from 3 photos");
    let scene = vsynth_scenes::wardrobe::scene(240, 300, 3);
    let dir = out.join("pose-inputs");
    std::fs::create_dir_all(&dir)?;
    let mut inputs = BTreeMap::new();
    let mut skeletons = Vec::new();
    for (i, shot) in scene.inputs.iter().enumerate() {
        let (photo, mask) = (
            dir.join(format!("photo{}.png", i + 1)),
            dir.join(format!("mask{}.png", i + 1)),
        );
        shot.image.save(&photo)?;
        shot.mask.save(&mask)?;
        inputs.insert(format!("photo{}", i + 1), photo);
        inputs.insert(format!("mask{}", i + 1), mask);
        skeletons.push(shot.pose.to_vec());
    }
    let background = dir.join("background.png");
    scene.background.save(&background)?;
    inputs.insert("background".into(), background);
    scene.target.image.save(out.join("pose-truth.png"))?;
    crate::local::run_job(
        "pose.synthesize",
        inputs,
        &serde_json::json!({"skeletons": skeletons, "target": scene.target.pose.to_vec()}),
        &out.join("pose-synthesize"),
        workers,
        false,
    )?;
    Ok(())
}

/// Augmented panoramic video (thesis ch. 4): a simulated pan, registered and re-rendered wider.
fn panorama(out: &Path, workers: usize, limits: &MediaLimits) -> DemoResult {
    use vsynth_scenes::camera::{render, CameraSceneParams};
    println!(
        "== panorama: a simulated panning camera, registered and re-rendered with a wider view"
    );
    let scene = render(&CameraSceneParams {
        width: 320,
        height: 180,
        frames: 60,
        ..CameraSceneParams::default()
    })?;
    let mut src = vsynth_core::video::MemorySource::new(scene.frames, 25.0)?;
    let input = out.join("pan.y4m");
    write_y4m(&mut src, &input, limits)?;
    let video = BTreeMap::from([("video".to_string(), input.clone())]);
    let reg = out.join("panorama-register");
    crate::local::run_job(
        "panorama.register",
        video,
        &serde_json::json!({}),
        &reg,
        workers,
        false,
    )?;
    let staged = BTreeMap::from([
        ("video".to_string(), input),
        ("registration".to_string(), reg.join("registration.json")),
    ]);
    println!("-- panorama.augment");
    crate::local::run_job(
        "panorama.augment",
        staged,
        &serde_json::json!({"zoom": 0.8}),
        &out.join("panorama-augment"),
        workers,
        false,
    )?;
    Ok(())
}

/// Write every frame of a source to a Y4M file.
pub fn write_y4m(src: &mut dyn FrameSource, path: &Path, limits: &MediaLimits) -> DemoResult {
    let info = src.info().clone();
    let mut w = video::create_writer(
        path,
        OutputFormat::Y4m,
        info.width,
        info.height,
        info.fps,
        limits,
    )?;
    for i in 0..info.frame_count {
        w.push(&src.frame(i)?)?;
    }
    w.finish()?;
    Ok(())
}
