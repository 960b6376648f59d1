//! Image-based pose synthesis through the API (thesis §3.4): photos, masks and
//! skeletons in, a new pose out; bad inputs are 422 problems naming the input.

mod common;

use std::time::Duration;

use common::*;
use serde_json::{json, Value};
use vsynth_scenes::wardrobe;

/// Upload every photo and mask of a wardrobe scene; returns (inputs, skeletons).
async fn upload_shots(t: &TestServer, scene: &wardrobe::WardrobeScene) -> (Value, Vec<Value>) {
    let mut inputs = serde_json::Map::new();
    let mut skeletons = Vec::new();
    for (i, shot) in scene.inputs.iter().enumerate() {
        let photo = t.dir.path().join(format!("photo{}.png", i + 1));
        let mask = t.dir.path().join(format!("mask{}.png", i + 1));
        shot.image.save(&photo).unwrap();
        shot.mask.save(&mask).unwrap();
        for (name, path) in [("photo", photo), ("mask", mask)] {
            let a = t.upload_ok(&path, "image/png").await;
            inputs.insert(format!("{name}{}", i + 1), a["id"].clone());
        }
        skeletons.push(json!(shot.pose.to_vec()));
    }
    (Value::Object(inputs), skeletons)
}

fn psnr_inside(a: &image::RgbImage, b: &image::RgbImage, mask: &image::GrayImage) -> f64 {
    let (mut se, mut n) = (0.0f64, 0.0f64);
    for ((pa, pb), m) in a.pixels().zip(b.pixels()).zip(mask.pixels()) {
        if m[0] > 127 {
            for c in 0..3 {
                se += (pa[c] as f64 - pb[c] as f64).powi(2);
                n += 1.0;
            }
        }
    }
    vsynth_core::metrics::psnr((se / n.max(1.0)).max(1e-9), 255.0)
}

#[tokio::test]
async fn three_photos_give_the_figure_in_the_target_pose() {
    let t = TestServer::start();
    let scene = wardrobe::scene(160, 200, 3);
    let (mut inputs, skeletons) = upload_shots(&t, &scene).await;
    let bg = t.dir.path().join("bg.png");
    scene.background.save(&bg).unwrap();
    inputs["background"] = t.upload_ok(&bg, "image/png").await["id"].clone();
    let job = t
        .run_ok(
            json!({"kind": "pose.synthesize", "inputs": inputs,
                   "params": {"skeletons": skeletons, "target": scene.target.pose.to_vec()}}),
            Duration::from_secs(600),
        )
        .await;
    let bytes = t.output(&job, "composite").await.bytes().await.unwrap();
    let composite = image::load_from_memory(&bytes).unwrap().to_rgb8();
    assert_eq!(composite.dimensions(), scene.target.image.dimensions());
    let psnr = psnr_inside(&composite, &scene.target.image, &scene.target.mask);
    // Pasting the best single photo unchanged would score far lower: the pose differs.
    let naive = psnr_inside(
        &scene.inputs[0].image,
        &scene.target.image,
        &scene.target.mask,
    );
    eprintln!("pose.synthesize through the API: {psnr:.1} dB inside the silhouette (first photo as is: {naive:.1} dB)");
    assert!(psnr > naive + 3.0, "{psnr} vs {naive}");
    let sprite = t.output(&job, "sprite").await.bytes().await.unwrap();
    let sprite = image::load_from_memory(&sprite).unwrap().to_rgba8();
    assert!(sprite.pixels().any(|p| p[3] == 255) && sprite.pixels().any(|p| p[3] == 0));
    let result: Value = t.output(&job, "result").await.json().await.unwrap();
    assert!(!result["parts"].as_array().unwrap().is_empty());
    for name in ["parts", "fusion_labels", "mesh1"] {
        assert_eq!(t.output(&job, name).await.status(), 200, "{name}");
    }
}

#[tokio::test]
async fn bad_pose_inputs_are_problems_naming_the_input() {
    let t = TestServer::start();
    let scene = wardrobe::scene(96, 120, 2);
    let (inputs, skeletons) = upload_shots(&t, &scene).await;
    let target = scene.target.pose.to_vec();
    let check = |body: Value, field: &'static str| {
        let t = &t;
        async move {
            let (status, problem) = t.submit(body).await;
            assert_eq!(status, 422, "{problem}");
            let got = problem["errors"][0]["field"]
                .as_str()
                .or(problem["field"].as_str())
                .unwrap_or_default()
                .to_string();
            assert!(got.starts_with(field), "expected {field}, got {problem}");
        }
    };
    // One photo only.
    let one = json!({"photo1": inputs["photo1"], "mask1": inputs["mask1"]});
    check(
        json!({"kind": "pose.synthesize", "inputs": one, "params": {"skeletons": [skeletons[0]], "target": target}}),
        "inputs.photo2",
    )
    .await;
    // A skeleton with a NaN-like (null is allowed, strings are not) and one joint short.
    let mut short = skeletons[1].as_array().unwrap().clone();
    short.pop();
    check(
        json!({"kind": "pose.synthesize", "inputs": inputs, "params": {"skeletons": [skeletons[0], short], "target": target}}),
        "params.skeletons[1]",
    )
    .await;
    // A target with a missing joint.
    let mut partial = target.iter().map(|p| json!(p)).collect::<Vec<_>>();
    partial[3] = Value::Null;
    check(
        json!({"kind": "pose.synthesize", "inputs": inputs, "params": {"skeletons": skeletons, "target": partial}}),
        "params.target[3]",
    )
    .await;
    // A mask of another size.
    let small = t.dir.path().join("small.png");
    image::GrayImage::new(10, 10).save(&small).unwrap();
    let mut wrong = inputs.clone();
    wrong["mask2"] = t.upload_ok(&small, "image/png").await["id"].clone();
    check(
        json!({"kind": "pose.synthesize", "inputs": wrong, "params": {"skeletons": skeletons, "target": target}}),
        "inputs.mask2",
    )
    .await;
}
