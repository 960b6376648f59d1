//! Traffic synthesis through the API: propose → analyze → synthesize, on the
//! procedural scene (exact truth) and on real footage from ../shared/data.

mod common;

use std::time::Duration;

use common::*;
use serde_json::{json, Value};

#[tokio::test]
async fn procedural_traffic_goes_from_upload_to_rendered_scenarios_with_ground_truth() {
    let t = TestServer::start();
    let clip = vsynth_bench::traffic::procedural::procedural_clip(320, 240, 3, 90, 5);
    let aid = &t.upload_frames(&clip.frames, 30.0, "road").await;

    // Proposals find vehicles on their own.
    let job = t
        .run_ok(
            json!({"kind": "traffic.propose", "inputs": {"video": aid}}),
            Duration::from_secs(300),
        )
        .await;
    let props: Value = t.get_json(&output_url(&job, "proposals")).await;
    let n = props["vehicles"].as_array().unwrap().len();
    assert!(n >= 1, "no proposals: {props}");

    // Bad annotations are a 422 naming the vehicle and field; nothing is queued.
    let mut bad = serde_json::to_value(&clip.annotations).unwrap();
    bad[0]["keyframes"][1]["frame"] = bad[0]["keyframes"][0]["frame"].clone();
    let (s, b) = t.submit(json!({"kind": "traffic.analyze", "inputs": {"video": aid}, "params": {"vehicles": bad}})).await;
    assert_eq!(s, 422, "{b}");
    assert!(
        b["field"].as_str().unwrap().starts_with("params.vehicles"),
        "{b}"
    );

    // Analysis with the exact annotations.
    let vehicles = serde_json::to_value(&clip.annotations).unwrap();
    let analysis = t.run_ok(json!({"kind": "traffic.analyze", "inputs": {"video": aid}, "params": {"vehicles": vehicles}}), Duration::from_secs(600))
    .await;
    let sid = analysis["id"].as_str().unwrap();
    let scene: Value = t.get_json(&format!("/v1/traffic/scenes/{sid}")).await;
    assert_eq!(scene["vehicles"].as_array().unwrap().len(), 3, "{scene}");
    for v in scene["vehicles"].as_array().unwrap() {
        assert!(v["recon_psnr_db"].as_f64().unwrap() > 30.0, "{v}");
    }
    let r = t
        .get(&format!("/v1/traffic/scenes/{sid}/vehicles/0/preview?t=40"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "image/png");
    let r = t
        .get(&format!("/v1/traffic/scenes/{sid}/vehicles/99"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);

    // A scenario naming an unknown vehicle is refused at submission.
    let (s, b) = t
        .submit(json!({"kind": "traffic.synthesize", "inputs": {"scene": sid}, "params": {"scenario": {
            "duration_s": 2.0, "fps": 30.0, "instances": [{"vehicle": "no-such-car", "entry_s": 0.0}]}}}))
        .await;
    assert_eq!(s, 422, "{b}");
    let (s, _) = t.submit(json!({"kind": "traffic.synthesize", "inputs": {"scene": sid}, "params": {"preset": "crash"}})).await;
    assert_eq!(s, 422);

    for preset in ["sudden_stop", "jam", "reverse"] {
        let job = t
            .run_ok(
                json!({"kind": "traffic.synthesize", "inputs": {"scene": sid},
                   "params": {"preset": preset, "preset_options": {"duration_s": 3.0, "seed": 7}}}),
                Duration::from_secs(600),
            )
            .await;
        let video = output_entry(&job, "video");
        assert_eq!(video["video"]["width"], 320);
        assert!(
            video["video"]["frame_count"].as_u64().unwrap() >= 60,
            "{video}"
        );
        let f = t
            .get(&format!("{}/frames/10", video["url"].as_str().unwrap()))
            .send()
            .await
            .unwrap();
        assert_eq!(f.status(), 200);
        let mot = t
            .get(&output_url(&job, "ground_truth_mot"))
            .send()
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
        assert!(mot.lines().count() > 10, "{preset}: {mot}");
        let coco: Value = t.get_json(&output_url(&job, "ground_truth_coco")).await;
        assert!(
            !coco["annotations"].as_array().unwrap().is_empty(),
            "{preset}"
        );
    }
}

#[tokio::test]
async fn real_traffic_footage_runs_propose_analyze_and_all_presets() {
    let Some(avi) = vsynth_core::testing::shared_file("video/traffic_overpass.avi") else {
        return;
    };
    if !vsynth_core::testing::require("ffmpeg", ffmpeg_available()) {
        return;
    }
    let t = TestServer::start();
    let asset = t.upload_ok(&avi, "video/x-msvideo").await;
    assert_eq!(asset["video"]["width"], 320);
    let aid = asset["id"].as_str().unwrap();
    let job = t
        .run_ok(
            json!({"kind": "traffic.propose", "inputs": {"video": aid}}),
            Duration::from_secs(900),
        )
        .await;
    let props: Value = t.get_json(&output_url(&job, "proposals")).await;
    let vehicles: Vec<Value> = props["vehicles"]
        .as_array()
        .unwrap()
        .iter()
        .take(4)
        .cloned()
        .collect();
    eprintln!(
        "real footage: {} proposals",
        props["vehicles"].as_array().unwrap().len()
    );
    assert!(!vehicles.is_empty(), "no proposals on real footage");
    let analysis = t.run_ok(json!({"kind": "traffic.analyze", "inputs": {"video": aid}, "params": {"vehicles": vehicles}}), Duration::from_secs(900))
    .await;
    let sid = analysis["id"].as_str().unwrap();
    let scene: Value = t.get_json(&format!("/v1/traffic/scenes/{sid}")).await;
    eprintln!("real footage scene: {}", scene["stats"]);
    for preset in ["jam", "sudden_stop", "reverse"] {
        let job = t
            .run_ok(
                json!({"kind": "traffic.synthesize", "inputs": {"scene": sid},
                   "params": {"preset": preset, "preset_options": {"duration_s": 2.0}}}),
                Duration::from_secs(900),
            )
            .await;
        let mot = t
            .get(&output_url(&job, "ground_truth_mot"))
            .send()
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
        assert!(!mot.is_empty(), "{preset}");
    }
}

#[tokio::test]
async fn one_unfittable_vehicle_does_not_fail_the_analysis_and_a_scene_cut_is_warned_about() {
    let t = TestServer::start();
    let clip = vsynth_bench::traffic::procedural::procedural_clip(240, 180, 3, 90, 5);
    let aid = &t.upload_frames(&clip.frames, 25.0, "road").await;
    // A zig-zag vehicle no trajectory of eq. 2.1 follows (middle keyframe right, last left).
    let mut vehicles = serde_json::to_value(&clip.annotations).unwrap();
    let mut zz = vehicles[0].clone();
    zz["id"] = json!("zigzag");
    let kf = zz["keyframes"].as_array_mut().unwrap();
    let n = kf.len();
    for (i, dx) in [(n / 2, 50.0f64), (n - 1, -40.0)] {
        let x0 = kf[i]["window"]["x0"].as_f64().unwrap();
        let x1 = kf[i]["window"]["x1"].as_f64().unwrap();
        let dx: f64 = if dx > 0.0 {
            dx.min(238.0 - x1)
        } else {
            dx.max(-x0)
        };
        kf[i]["window"]["x0"] = json!(x0 + dx);
        kf[i]["window"]["x1"] = json!(x1 + dx);
        for p in kf[i]["mask"].as_array_mut().unwrap() {
            p[0] = json!(p[0].as_f64().unwrap() + dx);
        }
    }
    vehicles.as_array_mut().unwrap().push(zz);
    let job = t
        .run_ok(
            json!({"kind": "traffic.analyze", "inputs": {"video": aid}, "params": {"vehicles": vehicles}}),
            Duration::from_secs(600),
        )
        .await;
    let warnings = job["warnings"].as_array().unwrap();
    assert_eq!(warnings.len(), 1, "{job}");
    assert!(warnings[0].as_str().unwrap().contains("zigzag"), "{job}");
    let sid = job["id"].as_str().unwrap();
    let scene: Value = t.get_json(&format!("/v1/traffic/scenes/{sid}")).await;
    assert_eq!(scene["vehicles"].as_array().unwrap().len(), 4, "{scene}");
    // strict: the same vehicles fail the job, naming the vehicle.
    let (s, b) = t
        .submit(json!({"kind": "traffic.analyze", "inputs": {"video": aid},
            "params": {"vehicles": vehicles, "options": {"strict": true}}}))
        .await;
    assert_eq!(s, 202, "{b}");
    let done = t
        .wait_done(b["id"].as_str().unwrap(), Duration::from_secs(600))
        .await;
    assert_eq!(done["status"], "failed", "{done}");
    assert!(done.to_string().contains("zigzag"), "{done}");

    // Two shots in one video (the second another road, seen upside down so that it
    // certainly differs): the proposals job says so.
    let other = vsynth_bench::traffic::procedural::procedural_clip(240, 180, 2, 40, 9);
    let mut frames = clip.frames.clone();
    frames.extend(other.frames.iter().map(image::imageops::flip_vertical));
    let cut = &t.upload_frames(&frames, 25.0, "two-shots").await;
    let job = t
        .run_ok(
            json!({"kind": "traffic.propose", "inputs": {"video": cut}}),
            Duration::from_secs(300),
        )
        .await;
    assert!(
        job["warnings"].as_array().unwrap().iter().any(|w| w
            .as_str()
            .unwrap()
            .contains("scene cut")
            && w.as_str().unwrap().contains("frame 90")),
        "{job}"
    );
    let job = t
        .run_ok(
            json!({"kind": "traffic.propose", "inputs": {"video": aid}}),
            Duration::from_secs(300),
        )
        .await;
    assert!(
        !job["warnings"].to_string().contains("scene cut")
            && !job["warnings"].to_string().contains("camera"),
        "{job}"
    );
}
