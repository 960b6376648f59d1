//! Augmented panoramic video through the API (thesis ch. 4): a simulated
//! panning camera with exact homographies is registered; bad inputs are problems.

mod common;

use std::time::Duration;

use common::*;
use nalgebra::{Matrix3, Vector3};
use serde_json::{json, Value};
use vsynth_core::video::{MemorySource, OutputFormat};
use vsynth_scenes::camera::{render, CameraScene, CameraSceneParams};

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
    let mut src = MemorySource::new(scene.frames.clone(), 25.0).unwrap();
    let zip = t.dir.path().join(format!("{name}.zip"));
    write_video(&mut src, &zip, OutputFormat::Zip);
    t.upload_ok(&zip, "application/zip").await["id"]
        .as_str()
        .unwrap()
        .to_string()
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
