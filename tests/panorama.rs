//! Augmented panoramic video through the API (thesis ch. 4): a simulated
//! panning camera with exact homographies is registered; bad inputs are problems.

mod common;

use std::time::Duration;

use common::*;
use nalgebra::{Matrix3, Vector3};
use serde_json::{json, Value};
use vsynth_scenes::camera::{render, CameraScene, CameraSceneParams};
use vsynth_scenes::dynamic_bg::{self, DynamicBgParams};

fn scene(frames: usize) -> CameraScene {
    render(&CameraSceneParams {
        width: 320,
        height: 180,
        frames,
        pan_deg: 15.0,
        tilt_deg: 4.0,
        loops: 0.5,
        actors: 2,
        ..CameraSceneParams::default()
    })
    .unwrap()
}

async fn upload(t: &TestServer, scene: &CameraScene, name: &str) -> String {
    t.upload_frames(&scene.frames, 25.0, name).await
}

fn matrix(v: &Value) -> Matrix3<f64> {
    let r: [[f64; 3]; 3] = serde_json::from_value(v.clone()).unwrap();
    Matrix3::new(
        r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
    )
}

/// Largest distance between where `a` and `b` send the frame corners.
fn corner_error(a: &Matrix3<f64>, b: &Matrix3<f64>, w: f64, h: f64) -> f64 {
    [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]
        .iter()
        .map(|&(x, y)| {
            let p = a * Vector3::new(x, y, 1.0);
            let q = b * Vector3::new(x, y, 1.0);
            ((p.x / p.z - q.x / q.z).powi(2) + (p.y / p.z - q.y / q.z).powi(2)).sqrt()
        })
        .fold(0.0, f64::max)
}

#[tokio::test]
async fn a_panning_video_registers_to_the_true_homographies() {
    let t = TestServer::start();
    let s = scene(40);
    let video = upload(&t, &s, "pan").await;
    let job = t
        .run_ok(
            json!({"kind": "panorama.register", "inputs": {"video": video}, "params": {"preview_width": 400}}),
            Duration::from_secs(600),
        )
        .await;
    let reg: Value = t.output(&job, "registration").await.json().await.unwrap();
    // A clean pan: none of the input warnings (parallax, low overlap, no motion).
    let warnings = job["warnings"].to_string();
    for w in ["parallax", "low overlap", "no camera motion"] {
        assert!(!warnings.contains(w), "{warnings}");
    }
    let hs = reg["homographies"].as_array().unwrap();
    assert_eq!(hs.len(), 40);
    assert!(reg["unlinked"].as_array().unwrap().is_empty(), "{reg}");
    let worst = hs
        .iter()
        .zip(&s.homographies)
        .map(|(h, truth)| corner_error(&matrix(h), truth, 320.0, 180.0))
        .fold(0.0, f64::max);
    eprintln!("panorama.register through the API: worst corner error {worst:.2} px over 40 frames");
    assert!(worst < 2.0, "worst corner error {worst} px");
    for name in ["mosaic", "topology"] {
        let png = t.output(&job, name).await.bytes().await.unwrap();
        let img = image::load_from_memory(&png).unwrap();
        assert!(
            img.width() > 320,
            "{name} is {}x{}",
            img.width(),
            img.height()
        );
    }
    let reg_id = job["id"].as_str().unwrap().to_string();

    // Later stages take the registration job as input.
    let stage = |kind: &str, params: Value| json!({"kind": kind, "inputs": {"video": video, "registration": reg_id}, "params": params});
    let bg = t
        .run_ok(
            stage("panorama.background", json!({"projection": "cylindrical"})),
            Duration::from_secs(600),
        )
        .await;
    let pano = t.output(&bg, "background").await.bytes().await.unwrap();
    assert!(image::load_from_memory(&pano).unwrap().width() > 320);
    // The cylindrical panorama: columns linear in yaw at the reference resolution.
    let cyl = t.output(&bg, "projected").await.bytes().await.unwrap();
    let cyl = image::load_from_memory(&cyl).unwrap();
    let bg_summary: Value = t.output(&bg, "summary").await.json().await.unwrap();
    let pr = &bg_summary["projected"];
    assert_eq!(pr["projection"], "cylindrical", "{bg_summary}");
    assert_eq!(pr["width"].as_u64().unwrap(), cyl.width() as u64);
    let focal = 0.9 * 320.0; // CameraSceneParams::focal_factor × width
    let ppr = pr["pixels_per_radian"].as_f64().unwrap();
    assert!((ppr / focal - 1.0).abs() < 0.05, "{pr}");
    // The pan spans ±15° plus the field of view: the width covers that yaw range.
    let yaw_span = cyl.width() as f64 / ppr;
    assert!(yaw_span > 2.0 * (160.0f64 / focal).atan(), "{pr}");

    let seg = t
        .run_ok(
            stage("panorama.segment", json!({})),
            Duration::from_secs(600),
        )
        .await;
    let (mut tp, mut fp, mut fne) = (0.0f64, 0.0f64, 0.0f64);
    for n in [5usize, 20, 35] {
        let url = format!("{}/frames/{n}", output_url(&seg, "masks"));
        let png = t.get(&url).send().await.unwrap().bytes().await.unwrap();
        let mask = image::load_from_memory(&png).unwrap().to_luma8();
        for (p, &truth) in mask.pixels().zip(&s.fg_masks[n].data) {
            match (p[0] > 127, truth) {
                (true, true) => tp += 1.0,
                (true, false) => fp += 1.0,
                (false, true) => fne += 1.0,
                _ => {}
            }
        }
    }
    let f1 = 2.0 * tp / (2.0 * tp + fp + fne).max(1.0);
    eprintln!("panorama.segment through the API: foreground F1 {f1:.3} on frames 5, 20, 35");
    assert!(f1 > 0.5, "F1 {f1}");

    let aug = t
        .run_ok(
            stage(
                "panorama.augment",
                json!({"zoom": 0.8, "motion_blur": 0.5, "keyframes": [{"frame": 0, "pan_deg": 0.0, "tilt_deg": 0.0, "roll_deg": 0.0},
                                                  {"frame": 39, "pan_deg": 8.0, "tilt_deg": 0.0, "roll_deg": 0.0}]}),
            ),
            Duration::from_secs(900),
        )
        .await;
    let v = output_entry(&aug, "video");
    assert_eq!(v["video"]["frame_count"], 40);
    let summary: Value = t.output(&aug, "summary").await.json().await.unwrap();
    // K and R per frame from the self-calibration; the scene's focal is 0.9·w
    // (zoom up to +15 %) with the principal point at the centre.
    let cal = &summary["calibration"];
    let per_frame = cal["frames"].as_array().unwrap();
    assert_eq!(per_frame.len(), 40, "{cal}");
    let k0 = matrix(&per_frame[0]["k"]);
    let r0 = matrix(&per_frame[0]["r"]);
    assert!((k0[(0, 0)] / 288.0 - 1.0).abs() < 0.05, "{cal}");
    assert!(
        (r0.transpose() * r0 - Matrix3::identity()).norm() < 1e-6,
        "{cal}"
    );
    if cal["warning"].is_null() {
        assert!(
            (k0[(0, 2)] - 159.5).hypot(k0[(1, 2)] - 89.5) < 10.0,
            "{cal}"
        );
    }
    eprintln!("panorama.augment calibration: {}", cal["warning"]);
    eprintln!(
        "panorama.augment summary: gaps in {} frames",
        summary["frames_with_gaps"]
    );

    // A registration of another video does not fit this one.
    let other = upload(&t, &scene(12), "other").await;
    let (status, p) = t
        .submit(
            json!({"kind": "panorama.segment", "inputs": {"video": other, "registration": reg_id}}),
        )
        .await;
    assert_eq!(status, 422, "{p}");
    assert_eq!(p["field"], "inputs.registration");
    // Keyframes out of order are rejected at submission.
    let (status, p) = t
        .submit(stage(
            "panorama.augment",
            json!({"keyframes": [{"frame": 9, "pan_deg": 0.0, "tilt_deg": 0.0, "roll_deg": 0.0},
                                 {"frame": 3, "pan_deg": 1.0, "tilt_deg": 0.0, "roll_deg": 0.0}]}),
        ))
        .await;
    assert_eq!(status, 422, "{p}");
    assert_eq!(p["field"], "params.keyframes[1]");
    let (status, p) = t
        .submit(stage("panorama.augment", json!({"motion_blur": 2.0})))
        .await;
    assert_eq!(status, 422, "{p}");
    assert_eq!(p["field"], "params.motion_blur");
    let (status, p) = t
        .submit(stage(
            "panorama.segment",
            json!({"background": {"projection": "spherical"}}),
        ))
        .await;
    assert_eq!(status, 422, "{p}");
    assert_eq!(p["field"], "params.background.projection");
}

#[tokio::test]
async fn a_video_through_a_lens_registers_with_its_radial_distortion_estimated() {
    let t = TestServer::start();
    let s = render(&CameraSceneParams {
        width: 320,
        height: 180,
        frames: 24,
        pan_deg: 15.0,
        tilt_deg: 4.0,
        loops: 0.5,
        actors: 1,
        radial_k1: 0.1,
        ..CameraSceneParams::default()
    })
    .unwrap();
    let video = upload(&t, &s, "lens").await;
    let (status, p) = t
        .submit(json!({"kind": "panorama.register", "inputs": {"video": video}, "params": {"radial_distortion": 3}}))
        .await;
    assert_eq!(status, 422, "{p}");
    assert_eq!(p["field"], "params.radial_distortion");
    let job = t
        .run_ok(
            json!({"kind": "panorama.register", "inputs": {"video": video}, "params": {"radial_distortion": 1, "preview_width": 400}}),
            Duration::from_secs(600),
        )
        .await;
    let reg: Value = t.output(&job, "registration").await.json().await.unwrap();
    let k1 = reg["lens"]["k1"].as_f64().unwrap();
    eprintln!("panorama.register with radial_distortion 1: k1 {k1:.4} (truth 0.1)");
    assert!((k1 - 0.1).abs() < 0.02, "{}", reg["lens"]);
    assert_eq!(reg["lens"]["k2"].as_f64(), Some(0.0));
    assert!((reg["lens"]["radius"].as_f64().unwrap() - 0.5 * 320f64.hypot(180.0)).abs() < 1e-9);
    // A later stage reads the lens with the homographies.
    let bg = t
        .run_ok(
            json!({"kind": "panorama.background", "inputs": {"video": video, "registration": job["id"]}, "params": {"patch_size": 32}}),
            Duration::from_secs(600),
        )
        .await;
    let pano = t.output(&bg, "background").await.bytes().await.unwrap();
    assert!(image::load_from_memory(&pano).unwrap().width() > 320);
}

#[tokio::test]
async fn a_single_frame_or_a_bad_reference_is_a_problem() {
    let t = TestServer::start();
    let s = scene(3);
    let video = upload(&t, &s, "short").await;
    let (status, p) = t
        .submit(json!({"kind": "panorama.register", "inputs": {"video": video}, "params": {"reference": 7}}))
        .await;
    assert_eq!(status, 422, "{p}");
    assert_eq!(p["field"], "params.reference");
    let still = t.dir.path().join("still.png");
    s.frames[0].save(&still).unwrap();
    let still = t.upload_ok(&still, "image/png").await["id"].clone();
    let (status, p) = t
        .submit(json!({"kind": "panorama.register", "inputs": {"video": still}}))
        .await;
    assert_eq!(status, 422, "{p}");
    assert_eq!(p["field"], "inputs.video");
}

/// Foreground F1 of the `masks` output of `job` on `frames` against `truth`.
async fn masks_f1(
    t: &TestServer,
    job: &Value,
    frames: &[usize],
    truth: &[vsynth_core::geometry::BinaryMask],
) -> f64 {
    let (mut tp, mut fp, mut fne) = (0.0f64, 0.0f64, 0.0f64);
    for &n in frames {
        let url = format!("{}/frames/{n}", output_url(job, "masks"));
        let png = t.get(&url).send().await.unwrap().bytes().await.unwrap();
        let mask = image::load_from_memory(&png).unwrap().to_luma8();
        for (p, &truth) in mask.pixels().zip(&truth[n].data) {
            match (p[0] > 127, truth) {
                (true, true) => tp += 1.0,
                (true, false) => fp += 1.0,
                (false, true) => fne += 1.0,
                _ => {}
            }
        }
    }
    2.0 * tp / (2.0 * tp + fp + fne).max(1.0)
}

#[tokio::test]
async fn a_static_camera_on_waving_foliage_is_segmented_without_a_registration() {
    let t = TestServer::start();
    let s = dynamic_bg::render(&DynamicBgParams {
        width: 160,
        height: 90,
        frames: 40,
        ..DynamicBgParams::default()
    })
    .unwrap();
    let video = t.upload_frames(&s.frames, 25.0, "foliage").await;
    // The default (moving) camera needs a registration; a static one takes
    // no background settings.
    let (status, p) = t
        .submit(json!({"kind": "panorama.segment", "inputs": {"video": video}}))
        .await;
    assert_eq!(status, 422, "{p}");
    assert_eq!(p["field"], "inputs.registration");
    let (status, p) = t
        .submit(
            json!({"kind": "panorama.segment", "inputs": {"video": video},
                       "params": {"camera": "static", "background": {"patch_size": 16}}}),
        )
        .await;
    assert_eq!(status, 422, "{p}");
    assert_eq!(p["field"], "params.background");
    let (status, p) = t
        .submit(
            json!({"kind": "panorama.segment", "inputs": {"video": video},
                       "params": {"camera": "static", "confidence": 1.5}}),
        )
        .await;
    assert_eq!(status, 422, "{p}");
    assert_eq!(p["field"], "params.confidence");

    let job = t
        .run_ok(
            json!({"kind": "panorama.segment", "inputs": {"video": video}, "params": {"camera": "static"}}),
            Duration::from_secs(600),
        )
        .await;
    let f1 = masks_f1(&t, &job, &[5, 20, 35], &s.fg_masks).await;
    eprintln!("panorama.segment camera=static through the API: foreground F1 {f1:.3}");
    assert!(f1 > 0.93, "F1 {f1}");
    let summary: Value = t.output(&job, "summary").await.json().await.unwrap();
    assert_eq!(summary["camera"], "static");
    assert!(
        summary["dynamic_fraction"].as_f64().unwrap() > 0.2,
        "{summary}"
    );
    // A static camera is what this path expects: no moving-camera warning.
    assert!(
        !job["warnings"].to_string().contains("camera seems to move"),
        "{job}"
    );

    // panorama.register on the same static clip warns that nothing moves.
    let reg = t
        .run_ok(
            json!({"kind": "panorama.register", "inputs": {"video": video}, "params": {"preview_width": 200}}),
            Duration::from_secs(600),
        )
        .await;
    assert!(
        reg["warnings"].to_string().contains("no camera motion"),
        "{reg}"
    );
}
