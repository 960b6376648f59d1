//! The command line: `vsynth run`, `vsynth demo`, `vsynth keys`, `vsynth openapi`.

mod common;

use common::*;
use vsynth_core::video::OutputFormat;

#[test]
fn run_executes_a_job_file_in_process_and_writes_its_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let mut scene = shapes_scene(64, 48, 11);
    write_video(&mut scene, &dir.path().join("clip.zip"), OutputFormat::Zip);
    std::fs::write(
        dir.path().join("job.json"),
        r#"{"kind": "background.median", "inputs": {"video": "clip.zip"}, "params": {"step": 1}}"#,
    )
    .unwrap();
    let out = dir.path().join("out");
    let r = std::process::Command::new(exe())
        .arg("run")
        .arg(dir.path().join("job.json"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let bg = image::open(out.join("background.png")).unwrap().to_rgb8();
    assert_eq!(&bg, scene.background());

    // A bad job file is an error naming the problem, not a panic.
    std::fs::write(
        dir.path().join("bad.json"),
        r#"{"kind": "background.median", "inputs": {"video": "clip.zip"}, "params": {"step": 0}}"#,
    )
    .unwrap();
    let r = std::process::Command::new(exe())
        .arg("run")
        .arg(dir.path().join("bad.json"))
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("step"));
}

#[test]
fn demo_runs_every_shipped_job_on_procedural_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let r = std::process::Command::new(exe())
        .arg("demo")
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let truth = image::open(dir.path().join("shapes-true-background.png"))
        .unwrap()
        .to_rgb8();
    let bg = image::open(dir.path().join("median/background.png"))
        .unwrap()
        .to_rgb8();
    assert_eq!(bg.dimensions(), truth.dimensions());
    assert!(dir.path().join("probe/probe.json").is_file());
    assert!(
        std::fs::read_dir(dir.path().join("transcode"))
            .unwrap()
            .count()
            > 0
    );
}

#[test]
fn openapi_command_prints_the_generated_document() {
    let r = std::process::Command::new(exe())
        .arg("openapi")
        .output()
        .unwrap();
    assert!(r.status.success());
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert!(v["paths"]["/v1/jobs"].is_object());
}

#[test]
fn bench_prints_one_json_object_with_the_suite_and_its_metrics() {
    let r = std::process::Command::new(exe())
        .args(["bench", "media", "--quick", "--json"])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(v["suite"], "media");
    assert!(v["metrics"]["median_bg_s_50x360p"].as_f64().unwrap() > 0.0);
    assert!(v["metrics"]["peak_rss_mb"].as_f64().unwrap() > 1.0);
    let r = std::process::Command::new(exe())
        .args(["bench", "nope"])
        .output()
        .unwrap();
    assert!(!r.status.success());
}
