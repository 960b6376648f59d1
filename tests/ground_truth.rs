//! Ground truth in the formats evaluation tools read, through the real server:
//! a procedural clip annotated in CVAT for video 1.1 XML is analysed, a
//! scenario is synthesised, and its MOT / TrackEval / COCO / KITTI / mask
//! outputs are read back by pycocotools and motmetrics
//! (scripts/check_ground_truth.py). Bad CVAT files are 422s naming the field.

mod common;

use std::process::Command;
use std::time::Duration;

use common::*;
use serde_json::{json, Value};
use vsynth_traffic::VehicleAnnotation;

/// CVAT for video 1.1 XML of `vehicles` (vsynth pixel centres → CVAT corners: +0.5),
/// with an interpolated (non-key) polygon and an `outside` end marker per track.
fn cvat_xml(vehicles: &[VehicleAnnotation], frames: u64) -> String {
    let mut s = format!(
        "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<annotations>\n  <version>1.1</version>\n  \
         <meta><task><size>{frames}</size><mode>interpolation</mode></task></meta>\n"
    );
    for (i, v) in vehicles.iter().enumerate() {
        s.push_str(&format!(
            "  <track id=\"{i}\" label=\"car\" source=\"manual\">\n"
        ));
        let pts = |k: &vsynth_traffic::Keyframe| {
            k.mask
                .iter()
                .map(|p| format!("{:.2},{:.2}", p[0] + 0.5, p[1] + 0.5))
                .collect::<Vec<_>>()
                .join(";")
        };
        for k in &v.keyframes {
            s.push_str(&format!(
                "    <polygon frame=\"{}\" keyframe=\"1\" outside=\"0\" occluded=\"0\" points=\"{}\" z_order=\"0\"></polygon>\n",
                k.frame,
                pts(k)
            ));
            s.push_str(&format!(
                "    <polygon frame=\"{}\" keyframe=\"0\" outside=\"0\" occluded=\"0\" points=\"{}\" z_order=\"0\"></polygon>\n",
                k.frame + 1,
                pts(k)
            ));
        }
        let last = v.keyframes.last().expect("keyframes");
        s.push_str(&format!(
            "    <polygon frame=\"{}\" keyframe=\"1\" outside=\"1\" occluded=\"0\" points=\"{}\" z_order=\"0\"></polygon>\n  </track>\n",
            last.frame + 2,
            pts(last)
        ));
    }
    s.push_str("</annotations>\n");
    s
}

fn python_has_the_parsers() -> bool {
    Command::new("python3")
        .args(["-c", "import pycocotools, motmetrics, PIL"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

#[tokio::test]
async fn cvat_tracks_analyse_and_the_ground_truth_reads_back_in_pycocotools_and_motmetrics() {
    let t = TestServer::start();
    let clip = vsynth_bench::traffic::procedural::procedural_clip(320, 240, 3, 90, 5);
    let aid = &t.upload_frames(&clip.frames, 30.0, "road").await;
    let upload_xml = |name: &str, xml: String| {
        let path = t.dir.path().join(name);
        std::fs::write(&path, xml).unwrap();
        path
    };

    // Bad CVAT files: a track of two keyframes, a polygon outside the frame.
    let mut short = clip.annotations.clone();
    short[1].keyframes.truncate(2);
    let p = upload_xml("short.xml", cvat_xml(&short, 90));
    let bad = t.upload_ok(&p, "application/xml").await["id"].clone();
    let (s, b) = t
        .submit(json!({"kind": "traffic.analyze", "inputs": {"video": aid, "cvat": bad}}))
        .await;
    assert_eq!(s, 422, "{b}");
    assert_eq!(b["field"], "inputs.cvat.track[1].keyframes", "{b}");

    let mut outside = clip.annotations.clone();
    let k = &mut outside[2].keyframes[1];
    k.mask[0] = [400.0, k.mask[0][1]];
    let frame = k.frame;
    let p = upload_xml("outside.xml", cvat_xml(&outside, 90));
    let bad = t.upload_ok(&p, "application/xml").await["id"].clone();
    let (s, b) = t
        .submit(json!({"kind": "traffic.analyze", "inputs": {"video": aid, "cvat": bad}}))
        .await;
    assert_eq!(s, 422, "{b}");
    assert_eq!(
        b["field"],
        format!("inputs.cvat.track[2].polygon[frame={frame}].points"),
        "{b}"
    );

    // Both inline vehicles and a CVAT file: which one is meant?
    let p = upload_xml("good.xml", cvat_xml(&clip.annotations, 90));
    let cvat = t.upload_ok(&p, "text/xml").await["id"].clone();
    let vehicles = serde_json::to_value(&clip.annotations).unwrap();
    let (s, b) = t
        .submit(
            json!({"kind": "traffic.analyze", "inputs": {"video": aid, "cvat": cvat},
            "params": {"vehicles": vehicles}}),
        )
        .await;
    assert_eq!(s, 422, "{b}");
    assert_eq!(b["field"], "params.vehicles", "{b}");

    // The CVAT tracks become the scene's vehicles.
    let analysis = t
        .run_ok(
            json!({"kind": "traffic.analyze", "inputs": {"video": aid, "cvat": cvat},
                "params": {"cvat": {"label": "car"}}}),
            Duration::from_secs(600),
        )
        .await;
    let sid = analysis["id"].as_str().unwrap();
    let scene: Value = t.get_json(&format!("/v1/traffic/scenes/{sid}")).await;
    let ids: Vec<&str> = scene["vehicles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, ["car-0", "car-1", "car-2"], "{scene}");

    let job = t
        .run_ok(
            json!({"kind": "traffic.synthesize", "inputs": {"scene": sid},
                "params": {"preset": "jam", "preset_options": {"duration_s": 3.0, "fps": 25.0, "seed": 7}}}),
            Duration::from_secs(600),
        )
        .await;
    let dir = t.dir.path().join("gt");
    std::fs::create_dir_all(&dir).unwrap();
    for (name, file) in [
        ("ground_truth", "ground_truth.json"),
        ("ground_truth_coco", "ground_truth_coco.json"),
        ("ground_truth_mot", "ground_truth_mot.csv"),
        (
            "ground_truth_mot_trackeval",
            "ground_truth_mot_trackeval.zip",
        ),
        ("ground_truth_kitti", "ground_truth_kitti.txt"),
        ("instance_masks", "instance_masks.zip"),
    ] {
        let r = t.output(&job, name).await;
        assert_eq!(r.status(), 200, "{name}");
        std::fs::write(dir.join(file), r.bytes().await.unwrap()).unwrap();
    }
    let mot = std::fs::read_to_string(dir.join("ground_truth_mot.csv")).unwrap();
    assert!(mot.lines().count() > 10, "{mot}");
    assert!(
        mot.lines().all(|l| l.split(',').nth(7) == Some("3")),
        "every MOT row is a car (class 3): {mot}"
    );

    if !vsynth_core::testing::require(
        "pycocotools/motmetrics/pillow (pip install pycocotools motmetrics pillow)",
        python_has_the_parsers(),
    ) {
        return;
    }
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/check_ground_truth.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(&dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: Value = serde_json::from_str(stdout.lines().last().unwrap_or("")).unwrap();
    eprintln!("read-back: {summary}");
    assert_eq!(summary["frames"], 75, "{summary}");
    assert!(summary["annotations"].as_u64().unwrap() > 10, "{summary}");
    assert_eq!(summary["mota"], 1.0, "{summary}");
}
