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

#[test]
fn a_server_started_for_a_parent_exits_when_the_parent_is_killed() {
    let dir = tempfile::tempdir().unwrap();
    // bash is the parent: it starts the server with the parent's pid set,
    // prints the server's pid, and is then killed with SIGKILL.
    let script = format!(
        "{env}=$$ '{exe}' serve --bind 127.0.0.1:0 --data-dir '{data}' >/dev/null 2>&1 & echo $!; sleep 60",
        env = vsynth::spawn::PARENT_ENV,
        exe = exe().display(),
        data = dir.path().join("data").display(),
    );
    let mut parent = std::process::Command::new("bash")
        .args(["-c", &script])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(parent.stdout.take().unwrap()),
        &mut line,
    )
    .unwrap();
    let server: u32 = line.trim().parse().unwrap();
    let alive = || std::path::Path::new(&format!("/proc/{server}")).exists();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    assert!(alive(), "the server did not start");
    parent.kill().unwrap();
    parent.wait().unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    while alive() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    // A zombie (exited, not yet reaped by init) counts as gone.
    let state = std::fs::read_to_string(format!("/proc/{server}/stat")).unwrap_or_default();
    assert!(
        !alive() || state.split_whitespace().nth(2) == Some("Z"),
        "the server {server} outlived its parent"
    );
}
