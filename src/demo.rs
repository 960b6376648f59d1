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
    println!("demo outputs are in {}", out.display());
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
