//! Articulated video sprites through the API: track a skeleton, import motion
//! capture, animate by skeleton matching.

mod common;

use std::time::Duration;

use common::*;
use serde_json::{json, Value};
use vsynth_core::video::{MemorySource, OutputFormat};
use vsynth_scenes::puppet::{clip, Motion};

fn sequence(poses: &[[[f32; 2]; 21]], fps: f64) -> Value {
    let frames: Vec<Value> = poses
        .iter()
        .map(|p| json!({"joints": p.to_vec()}))
        .collect();
    json!({"topology": "human21", "fps": fps, "frames": frames})
}

#[tokio::test]
async fn a_puppet_is_tracked_and_animated_into_a_new_motion() {
    let t = TestServer::start();
    let (frames, poses) = clip(Motion::JumpingJacks, 48, 320, 240, 24.0);
    let mut src = MemorySource::new(frames, 24.0).unwrap();
    let zip = t.dir.path().join("puppet.zip");
    write_video(&mut src, &zip, OutputFormat::Zip);
    let asset = t.upload_ok(&zip, "application/zip").await;
    let aid = asset["id"].as_str().unwrap();

    // Tracking from the exact first-frame joints stays close to the truth.
    let job = t.run_ok(json!({"kind": "sprites.track", "inputs": {"video": aid}, "params": {"initial": poses[0].to_vec()}}), Duration::from_secs(600)).await;
    let tracked: Value = t.output(&job, "skeletons").await.json().await.unwrap();
    let tf = tracked["frames"].as_array().unwrap();
    assert_eq!(tf.len(), 48);
    let mut err = 0.0;
    let mut n = 0.0;
    for (f, pose) in tf.iter().zip(&poses) {
        for (j, truth) in pose.iter().enumerate() {
            if let Some(p) = f["joints"][j].as_array() {
                let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
                err += ((x - truth[0] as f64).powi(2) + (y - truth[1] as f64).powi(2)).sqrt();
                n += 1.0;
            }
        }
    }
    let epe = err / n;
    eprintln!("puppet tracking EPE through the API: {epe:.2} px");
    assert!(epe < 4.0, "mean end-point error {epe}");
    let preview = output_entry(&job, "preview");
    assert_eq!(preview["video"]["frame_count"], 48);

    // Animate: the jumping-jack source performs a waving target.
    let (_, target) = clip(Motion::Wave, 30, 320, 240, 24.0);
    let body = json!({"kind": "sprites.animate", "inputs": {"video": aid},
        "params": {"source_skeletons": sequence(&poses, 24.0), "target_skeletons": sequence(&target, 24.0)}});
    let job = t.run_ok(body, Duration::from_secs(600)).await;
    let order: Value = t.output(&job, "frame_order").await.json().await.unwrap();
    let chosen = order["frames"].as_array().unwrap();
    assert_eq!(chosen.len(), 30);
    assert!(chosen.iter().all(|f| f["source"].as_u64().unwrap() < 48));
    let plot = t.output(&job, "plot").await;
    assert_eq!(plot.headers()["content-type"], "image/png");
    let video = output_entry(&job, "video");
    assert_eq!(video["video"]["frame_count"], 30);

    // The §3.4 fallback: the worst-matched target frames are synthesised from
    // source frames instead of copied; the video keeps its length.
    let body = json!({"kind": "sprites.animate", "inputs": {"video": aid},
        "params": {"source_skeletons": sequence(&poses, 24.0), "target_skeletons": sequence(&target, 24.0),
                   "synthesize_above": 0.0, "synthesize_max_frames": 2}});
    let job = t.run_ok(body, Duration::from_secs(600)).await;
    let synth: Value = t.output(&job, "synthesized").await.json().await.unwrap();
    let done = synth["frames"].as_array().unwrap();
    eprintln!(
        "animate fallback synthesised target frames {done:?}, failed {}",
        synth["failed"]
    );
    assert_eq!(
        done.len() + synth["failed"].as_array().unwrap().len(),
        2,
        "{synth}"
    );
    assert!(!done.is_empty(), "{synth}");
    let video = output_entry(&job, "video");
    assert_eq!(video["video"]["frame_count"], 30);

    // Bad skeletons: a wrong joint count and out-of-frame joints are 422s naming the frame.
    let mut bad = sequence(&poses, 24.0);
    bad["frames"][3]["joints"].as_array_mut().unwrap().pop();
    let (s, b) = t
        .submit(json!({"kind": "sprites.animate", "inputs": {"video": aid},
            "params": {"source_skeletons": bad, "target_skeletons": sequence(&target, 24.0)}}))
        .await;
    assert_eq!(s, 422, "{b}");
    assert!(b["detail"].as_str().unwrap().contains("frame 3"), "{b}");
    let mut far = sequence(&poses, 24.0);
    far["frames"][5]["joints"][7] = json!([5000.0, 10.0]);
    let (s, b) = t
        .submit(json!({"kind": "sprites.animate", "inputs": {"video": aid},
            "params": {"source_skeletons": far, "target_skeletons": sequence(&target, 24.0)}}))
        .await;
    assert_eq!(s, 422, "{b}");
    assert!(
        b["field"].as_str().unwrap().contains("frames[5].joints[7]"),
        "{b}"
    );
    let (s, b) = t
        .submit(json!({"kind": "sprites.animate", "inputs": {"video": aid},
            "params": {"source_skeletons": sequence(&poses, 24.0), "target_skeletons": {"topology": "human21", "fps": 24.0, "frames": []}}}))
        .await;
    assert_eq!(s, 422, "{b}");
    let (s, b) = t.submit(json!({"kind": "sprites.track", "inputs": {"video": aid}, "params": {"initial": [[1.0, 2.0]]}})).await;
    assert_eq!(s, 422, "{b}");
}

#[tokio::test]
async fn real_motion_capture_imports_through_the_api() {
    let Some(data) = vsynth_core::testing::shared_data_dir().filter(|d| d.join("mocap").is_dir())
    else {
        let _ = vsynth_core::testing::shared_file("mocap");
        return;
    };
    let t = TestServer::start();
    let bvh = t
        .upload_ok(&data.join("mocap/cmu_131_01_walk.bvh"), "text/plain")
        .await;
    assert_eq!(bvh["kind"], "document");
    let job = t.run_ok(json!({"kind": "skeleton.import", "inputs": {"file": bvh["id"]}, "params": {"format": "bvh"}}), Duration::from_secs(600)).await;
    let seq: Value = t.output(&job, "skeletons").await.json().await.unwrap();
    assert_eq!(seq["frames"].as_array().unwrap().len(), 994);
    assert_eq!(seq["frames"][0]["joints"].as_array().unwrap().len(), 21);

    let amc = t
        .upload_ok(&data.join("mocap/cmu_02_01_walk.amc"), "text/plain")
        .await;
    let asf = t
        .upload_ok(&data.join("mocap/cmu_12.asf"), "text/plain")
        .await;
    let (s, b) = t.submit(json!({"kind": "skeleton.import", "inputs": {"file": amc["id"]}, "params": {"format": "amc"}})).await;
    assert_eq!((s, b["field"].as_str()), (422, Some("inputs.asf")), "{b}");
    let job = t.run_ok(json!({"kind": "skeleton.import", "inputs": {"file": amc["id"], "asf": asf["id"]}, "params": {"format": "amc"}}), Duration::from_secs(600)).await;
    let seq: Value = t.output(&job, "skeletons").await.json().await.unwrap();
    assert_eq!(seq["frames"].as_array().unwrap().len(), 343);

    // A BVH parsed as AMC... or garbage: the job fails with a clear reason.
    let junk = t.dir.path().join("junk.bvh");
    std::fs::write(&junk, "HIERARCHY\nROOT Hips\n{\n").unwrap();
    let junk = t.upload_ok(&junk, "text/plain").await;
    let (_, job) = t.submit(json!({"kind": "skeleton.import", "inputs": {"file": junk["id"]}, "params": {"format": "bvh"}})).await;
    let job = t
        .wait_done(job["id"].as_str().unwrap(), Duration::from_secs(60))
        .await;
    assert_eq!(job["status"], "failed");
    assert!(
        job["error"]["detail"]
            .as_str()
            .unwrap()
            .to_lowercase()
            .contains("bvh"),
        "{job}"
    );
}

#[tokio::test]
async fn a_correction_re_tracks_from_its_frame_only_continuing_the_previous_job() {
    let t = TestServer::start();
    let (frames, poses) = clip(Motion::Ymca, 30, 240, 200, 25.0);
    let n = frames.len();
    let mut src = MemorySource::new(frames, 25.0).unwrap();
    let zip = t.dir.path().join("ymca.zip");
    write_video(&mut src, &zip, OutputFormat::Zip);
    let asset = t.upload_ok(&zip, "application/zip").await;
    let aid = asset["id"].as_str().unwrap();
    let initial = poses[0].to_vec();

    let first = t.run_ok(json!({"kind": "sprites.track", "inputs": {"video": aid}, "params": {"initial": initial}}), Duration::from_secs(600)).await;
    let run1: Value = t.output(&first, "skeletons").await.json().await.unwrap();
    assert_eq!(run1["tracking"]["tracked_frames"], n);

    // Drag the right wrist at frame k and resume from there.
    let k = 14;
    let was = run1["frames"][k]["joints"][11].clone();
    let moved = [
        was[0].as_f64().unwrap() + 3.0,
        was[1].as_f64().unwrap() - 2.0,
    ];
    let corrections = json!([{"frame": k, "joint": 11, "position": moved}]);
    let body = json!({"kind": "sprites.track", "inputs": {"video": aid, "previous": first["id"]},
        "params": {"initial": initial, "options": {"corrections": corrections, "resume_from": k}}});
    let resumed = t.run_ok(body, Duration::from_secs(600)).await;
    let run2: Value = t.output(&resumed, "skeletons").await.json().await.unwrap();
    let summary: Value = t.output(&resumed, "summary").await.json().await.unwrap();
    eprintln!("resume summary: {summary}");
    assert_eq!(run2["frames"].as_array().unwrap().len(), n);
    for f in 0..k {
        assert_eq!(
            run2["frames"][f], run1["frames"][f],
            "frame {f} is the first job's"
        );
        assert_eq!(run2["sources"][f], run1["sources"][f], "frame {f}");
    }
    assert_eq!(run2["sources"][k][11], "corrected");
    assert_ne!(run2["frames"][k + 1], run1["frames"][k + 1]);
    // Only frames k.. were tracked; before k only the tracker's state frames were read.
    assert_eq!(summary["resumed_from"], k);
    assert_eq!(summary["tracked_frames"], n - k);
    assert_eq!(summary["copied_frames"], k);
    let before: Vec<u64> = summary["decoded_before_resume"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_u64().unwrap())
        .collect();
    assert!(
        before.iter().all(|&f| f < k as u64) && before.len() <= 6,
        "{before:?}"
    );
    assert_eq!(summary["decoded_frames"], (n - k + before.len()) as u64);
    assert_eq!(
        run2["tracking"]["tracked_frames"],
        summary["tracked_frames"]
    );
    let preview = output_entry(&resumed, "preview");
    assert_eq!(
        preview["video"]["frame_count"],
        n - k,
        "the preview shows the re-tracked frames"
    );

    // The frames from k on are what a whole-clip track with the same correction gives.
    let full = t
        .run_ok(
            json!({"kind": "sprites.track", "inputs": {"video": aid},
        "params": {"initial": initial, "options": {"corrections": corrections}}}),
            Duration::from_secs(600),
        )
        .await;
    let run3: Value = t.output(&full, "skeletons").await.json().await.unwrap();
    for f in k..n {
        assert_eq!(run2["frames"][f], run3["frames"][f], "frame {f}");
    }

    // Refused at submission, naming the field.
    let bad = |options: Value, inputs: Value| json!({"kind": "sprites.track", "inputs": inputs, "params": {"initial": initial, "options": options}});
    let with_prev = json!({"video": aid, "previous": first["id"]});
    for (options, inputs, field) in [
        (
            json!({"corrections": corrections, "resume_from": k + 1}),
            with_prev.clone(),
            "params.options.resume_from",
        ),
        (
            json!({"corrections": corrections, "resume_from": k}),
            json!({"video": aid}),
            "inputs.previous",
        ),
        (
            json!({"corrections": corrections, "resume_from": k, "max_frames": 20}),
            with_prev.clone(),
            "inputs.previous.frames",
        ),
        (
            json!({"corrections": corrections}),
            with_prev.clone(),
            "params.options.resume_from",
        ),
        (
            json!({"corrections": [{"frame": 3, "joint": 2, "position": [50.0, 50.0]}, corrections[0]], "resume_from": k}),
            with_prev.clone(),
            "params.options.corrections[0]",
        ),
        (
            json!({"corrections": corrections, "resume_from": k, "drift_correction": false}),
            with_prev.clone(),
            "params.options.drift_correction",
        ),
    ] {
        let (s, b) = t.submit(bad(options.clone(), inputs)).await;
        assert_eq!(
            (s, b["field"].as_str()),
            (422, Some(field)),
            "{options}: {b}"
        );
    }
    let (s, b) = t
        .submit(bad(
            json!({"corrections": corrections, "resume_from": k}),
            json!({"video": aid, "previous": asset["id"]}),
        ))
        .await;
    assert_eq!(
        (s, b["field"].as_str()),
        (422, Some("inputs.previous")),
        "{b}"
    );
}
