//! The web studio: embedded files served with the right types and security
//! headers, and an end-to-end run in headless Chromium (playwright-core, see
//! tests/browser) against a real server: traffic annotate → analyze →
//! sudden_stop synthesis → playback with boxes → a painted occluder hides
//! the vehicles behind it in a second render, sprite joint marking →
//! tracking → skeleton overlay → a correction re-tracked from its frame only
//! → an occlusion mark and a lock from the confidence timeline → animation
//! with its frame-order plot; and the work flow on the shared pedestrian
//! clip: a tus upload resumed after dropped connections, zoom and place
//! joints, reload and find the draft, re-upload without a duplicate, a long
//! output streamed by signed URL, a tracking failure corrected from the
//! confidence timeline, seven jobs over one event stream; and job forms
//! rendered from `GET /v1/kinds` (web/kindform.js) on every page that send the
//! changed params, and the drafts of the panorama, pose, traffic and sprites
//! pages restored after a reload. Screenshots: `target/studio-screens/`.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use common::*;
use serde_json::Value;
use vsynth_core::video::{MemorySource, OutputFormat};

#[tokio::test]
async fn studio_files_are_served_with_types_caching_and_security_headers() {
    let t = TestServer::start();
    let files = vsynth::routes::studio::files();
    assert!(files.iter().any(|(n, _)| *n == "app.js"));
    let mut paths: Vec<(String, &str)> = files
        .iter()
        .map(|(n, ct)| (format!("/studio/{n}"), *ct))
        .collect();
    paths.push(("/".into(), "text/html; charset=utf-8"));
    for (path, ct) in paths {
        let r = t.client.get(t.url(&path)).send().await.unwrap();
        assert_eq!(r.status(), 200, "{path}");
        let h = r.headers().clone();
        assert_eq!(h["content-type"], ct, "{path}");
        let csp = h["content-security-policy"].to_str().unwrap();
        assert!(csp.contains("default-src 'self'"), "{path}: {csp}");
        assert!(csp.contains("media-src 'self' blob:"), "{path}: {csp}");
        assert!(csp.contains("img-src 'self' blob: data:"), "{path}: {csp}");
        assert_eq!(h["x-frame-options"], "DENY", "{path}");
        assert_eq!(h["referrer-policy"], "no-referrer", "{path}");
        assert_eq!(h["x-content-type-options"], "nosniff", "{path}");
        assert_eq!(h["cache-control"], "no-cache", "{path}");
        let etag = h["etag"].to_str().unwrap().to_string();
        let body = r.text().await.unwrap();
        assert!(!body.is_empty(), "{path}");
        if path == "/" {
            assert!(body.contains("/studio/app.js"), "{body}");
        }
        let r = t
            .client
            .get(t.url(&path))
            .header("if-none-match", &etag)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 304, "{path}");
    }
    // Modules only import files that are embedded.
    for (name, _) in &files {
        if !name.ends_with(".js") {
            continue;
        }
        let src = std::fs::read_to_string(
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("web")
                .join(name),
        )
        .unwrap();
        for imp in src
            .match_indices("from './")
            .chain(src.match_indices("import('./"))
        {
            let rest = &src[imp.0 + imp.1.len()..];
            let file = &rest[..rest.find('\'').unwrap()];
            assert!(
                files.iter().any(|(n, _)| *n == file),
                "{name} imports {file}, which is not embedded"
            );
        }
    }
    let r = t
        .client
        .get(t.url("/studio/nothing.js"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
    assert_eq!(
        r.headers()["content-type"],
        "application/problem+json",
        "unknown studio files are problems"
    );
    // The studio is public, the API is not.
    let r = t.client.get(t.url("/v1/assets")).send().await.unwrap();
    assert_eq!(r.status(), 401);
}

fn browser_tests_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/browser")
}

/// Chromium, node and playwright-core, or why they are missing.
fn browser_setup() -> Result<PathBuf, String> {
    let chromium =
        PathBuf::from(std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into()));
    if !chromium.is_file() {
        return Err(format!(
            "{} is missing (apt-get install chromium)",
            chromium.display()
        ));
    }
    if !browser_tests_dir()
        .join("node_modules/playwright-core/package.json")
        .is_file()
    {
        return Err("tests/browser/node_modules is missing (npm ci --prefix tests/browser)".into());
    }
    match Command::new("node").arg("--version").output() {
        Ok(o) if o.status.success() => Ok(chromium),
        _ => Err("node is not installed".into()),
    }
}

fn write_json(path: &Path, v: &Value) {
    std::fs::write(path, serde_json::to_vec(v).unwrap()).unwrap();
}

/// Whether a missing tool or data set must fail the test instead of skipping it.
fn require_all() -> bool {
    vsynth_core::testing::require_all()
}

/// Chromium for a browser test, or None (with a notice) when it may be skipped.
fn chromium_or_skip() -> Option<PathBuf> {
    match browser_setup() {
        Ok(c) => Some(c),
        Err(why) if require_all() => {
            panic!("CI or VSYNTH_REQUIRE_ALL=1 is set but the browser test cannot run: {why}")
        }
        Err(why) => {
            eprintln!("notice: skipping the studio browser test: {why}");
            None
        }
    }
}

fn screenshot_dir() -> PathBuf {
    let shots = std::env::var_os("STUDIO_SCREENSHOTS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/studio-screens"));
    std::fs::create_dir_all(&shots).unwrap();
    shots
}

/// CVAT for video 1.1 XML of `vehicles` (vsynth pixel centres → CVAT corners: +0.5).
fn cvat_xml(vehicles: &[vsynth_traffic::VehicleAnnotation], frames: u64) -> String {
    let mut s = format!(
        "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<annotations>\n  <version>1.1</version>\n  \
         <meta><task><size>{frames}</size><mode>interpolation</mode></task></meta>\n"
    );
    for (i, v) in vehicles.iter().enumerate() {
        s.push_str(&format!(
            "  <track id=\"{i}\" label=\"car\" source=\"manual\">\n"
        ));
        for k in &v.keyframes {
            let pts = k
                .mask
                .iter()
                .map(|p| format!("{:.2},{:.2}", p[0] + 0.5, p[1] + 0.5))
                .collect::<Vec<_>>()
                .join(";");
            s.push_str(&format!(
                "    <polygon frame=\"{}\" keyframe=\"1\" outside=\"0\" occluded=\"0\" points=\"{pts}\" z_order=\"0\"></polygon>\n",
                k.frame
            ));
        }
        s.push_str("  </track>\n");
    }
    s.push_str("</annotations>\n");
    s
}

fn shared_clip(name: &str) -> Option<PathBuf> {
    vsynth_core::testing::shared_file(&format!("video/{name}"))
}

#[tokio::test]
async fn studio_keeps_real_work_zoomed_joints_drafts_one_asset_and_one_event_stream() {
    let Some(chromium) = chromium_or_skip() else {
        return;
    };
    let Some(clip) = shared_clip("pedestrians_vtest.avi") else {
        return;
    };
    if Command::new("ffmpeg").arg("-version").output().is_err() {
        assert!(!require_all(), "ffmpeg is missing and VSYNTH_REQUIRE_ALL=1");
        eprintln!("notice: ffmpeg is missing; skipping the studio work test");
        return;
    }
    let t = TestServer::start();
    let start = Instant::now();
    let mut child = tokio::process::Command::new("node")
        .arg(browser_tests_dir().join("studio-work.e2e.mjs"))
        .current_dir(browser_tests_dir())
        .env("STUDIO_URL", t.url(""))
        .env("STUDIO_KEY", &t.server.key)
        .env("CHROMIUM", &chromium)
        .env("PEDESTRIAN_CLIP", &clip)
        .env("SCREENSHOT_DIR", screenshot_dir())
        .kill_on_drop(true)
        .spawn()
        .expect("node runs");
    let status = tokio::time::timeout(Duration::from_secs(900), child.wait())
        .await
        .expect("the browser test finished within 15 minutes")
        .expect("node exit status");
    eprintln!(
        "studio work browser test: {:.1} s",
        start.elapsed().as_secs_f64()
    );
    assert!(status.success(), "studio-work.e2e.mjs failed: {status}");
}

#[tokio::test]
async fn studio_runs_the_traffic_and_sprites_flows_in_headless_chromium() {
    let Some(chromium) = chromium_or_skip() else {
        return;
    };
    let t = TestServer::start();
    let dir = t.dir.path();

    // A short procedural road: 320×240, two isolated vehicles, exact annotations
    // (three keyframes each) that the browser draws with the mouse.
    let clip = vsynth_bench::traffic::procedural::procedural_clip(320, 240, 2, 60, 5);
    let mut src = MemorySource::new(clip.frames.clone(), 30.0).unwrap();
    let road = dir.join("road.zip");
    write_video(&mut src, &road, OutputFormat::Zip);
    let cvat = dir.join("road-cvat.xml");
    std::fs::write(&cvat, cvat_xml(&clip.annotations, 60)).unwrap();
    let annotations = dir.join("road-annotations.json");
    write_json(
        &annotations,
        &serde_json::to_value(&clip.annotations).unwrap(),
    );

    // A puppet doing jumping jacks, with its exact first-frame joints.
    let (frames, poses) = vsynth_scenes::puppet::clip(
        vsynth_scenes::puppet::Motion::JumpingJacks,
        24,
        320,
        240,
        24.0,
    );
    let mut src = MemorySource::new(frames, 24.0).unwrap();
    let puppet = dir.join("puppet.zip");
    write_video(&mut src, &puppet, OutputFormat::Zip);
    let joints = dir.join("puppet-joints.json");
    write_json(&joints, &serde_json::to_value(poses[0].to_vec()).unwrap());

    let shots = screenshot_dir();

    let start = Instant::now();
    let script = browser_tests_dir().join("studio.e2e.mjs");
    let mut child = tokio::process::Command::new("node")
        .arg(&script)
        .current_dir(browser_tests_dir())
        .env("STUDIO_URL", t.url(""))
        .env("STUDIO_KEY", &t.server.key)
        .env("CHROMIUM", &chromium)
        .env("TRAFFIC_CLIP", &road)
        .env("TRAFFIC_ANNOTATIONS", &annotations)
        .env("TRAFFIC_CVAT", &cvat)
        .env("PUPPET_CLIP", &puppet)
        .env("PUPPET_JOINTS", &joints)
        .env("SCREENSHOT_DIR", &shots)
        .kill_on_drop(true)
        .spawn()
        .expect("node runs");
    let status = tokio::time::timeout(Duration::from_secs(600), child.wait())
        .await
        .expect("the browser test finished within 10 minutes")
        .expect("node exit status");
    eprintln!(
        "studio browser test: {:.1} s, screenshots in {}",
        start.elapsed().as_secs_f64(),
        shots.display()
    );
    assert!(status.success(), "studio.e2e.mjs failed: {status}");
}

#[tokio::test]
async fn studio_job_forms_are_rendered_from_v1_kinds_and_send_the_changed_params() {
    let Some(chromium) = chromium_or_skip() else {
        return;
    };
    let t = TestServer::start();
    let (_, asset) = t.upload_scene(96, 64, 6, OutputFormat::Y4m).await;
    let mut child = tokio::process::Command::new("node")
        .arg(browser_tests_dir().join("kindform.e2e.mjs"))
        .current_dir(browser_tests_dir())
        .env("STUDIO_URL", t.url(""))
        .env("STUDIO_KEY", &t.server.key)
        .env("CHROMIUM", &chromium)
        .env("PAN_ASSET", asset["id"].as_str().expect("an asset id"))
        .env("SCREENSHOT_DIR", screenshot_dir())
        .kill_on_drop(true)
        .spawn()
        .expect("node runs");
    let status = tokio::time::timeout(Duration::from_secs(180), child.wait())
        .await
        .expect("the kind form browser test finished within 3 minutes")
        .expect("node exit status");
    assert!(status.success(), "kindform.e2e.mjs failed: {status}");
}
