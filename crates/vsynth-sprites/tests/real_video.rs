//! Tracking one pedestrian in real footage (OpenCV's vtest.avi, 768×576, 10 fps).
//!
//! The 21 joints of the man walking toward the camera in the middle of the
//! frame were marked by hand on frame 0. There is no ground truth, so drift is
//! measured as the round-trip error: track forward over the clip, then track
//! the reversed clip back from the last tracked skeleton and compare with the
//! hand marks. Skipped (with a notice) without the shared data or ffmpeg.

use std::process::Command;

use vsynth_core::video::MemorySource;
use vsynth_core::{Frame, NoProgress};
use vsynth_sprites::skeleton::{human21, joints as J, SkeletonFrame};
use vsynth_sprites::track::{track, TrackParams};

const CROP: (u32, u32, u32, u32) = (200, 160, 400, 120); // w, h, x, y
const FRAMES: usize = 15;

/// Hand-marked joints on frame 0 (full-frame pixel coordinates), in human21 order.
const MARKS: [[f32; 2]; 21] = [
    [514.5, 195.0],   // pelvis
    [513.75, 182.5],  // spine
    [513.0, 168.75],  // neck
    [512.5, 163.75],  // head
    [512.5, 158.0],   // head_top
    [522.5, 171.25],  // left_shoulder (image right: he faces the camera)
    [525.0, 183.75],  // left_elbow
    [527.5, 195.0],   // left_wrist
    [528.0, 198.0],   // left_hand
    [504.5, 171.25],  // right_shoulder
    [502.5, 183.75],  // right_elbow
    [502.0, 193.0],   // right_wrist
    [501.5, 195.5],   // right_hand
    [518.75, 196.25], // left_hip
    [518.0, 211.25],  // left_knee
    [519.5, 226.25],  // left_ankle
    [518.0, 230.5],   // left_foot
    [510.0, 196.25],  // right_hip
    [512.0, 211.25],  // right_knee
    [514.5, 225.0],   // right_ankle
    [513.0, 229.5],   // right_foot
];

fn decode(path: &std::path::Path) -> Option<Vec<Frame>> {
    let (w, h, x, y) = CROP;
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(path)
        .args([
            "-frames:v",
            &FRAMES.to_string(),
            "-vf",
            &format!("crop={w}:{h}:{x}:{y}"),
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "pipe:1",
        ])
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let size = (w * h * 3) as usize;
    Some(
        out.stdout
            .chunks_exact(size)
            .map(|c| Frame::from_raw(w, h, c.to_vec()).unwrap())
            .collect(),
    )
}

#[test]
fn a_pedestrian_is_tracked_with_bounded_round_trip_drift() {
    let Some(path) = vsynth_core::testing::shared_file("video/pedestrians_vtest.avi") else {
        return;
    };
    // A decode failure with ffmpeg present is a failure, not a skip.
    let frames = decode(&path).filter(|f| f.len() == FRAMES);
    if frames.is_none() && !vsynth_core::testing::require("ffmpeg", which_ffmpeg()) {
        return;
    }
    let frames =
        frames.unwrap_or_else(|| panic!("{} did not decode to {FRAMES} frames", path.display()));
    let (ox, oy) = (CROP.2 as f32, CROP.3 as f32);
    let marks: Vec<[f32; 2]> = MARKS.iter().map(|p| [p[0] - ox, p[1] - oy]).collect();
    let params = TrackParams::default();
    let mut fwd_src = MemorySource::new(frames.clone(), 10.0).unwrap();
    let fwd = track(
        &mut fwd_src,
        &human21(),
        &SkeletonFrame::from_points(&marks),
        &params,
        &NoProgress,
    )
    .unwrap();
    let last = fwd.sequence.frames.last().unwrap().clone();
    let mut rev = frames.clone();
    rev.reverse();
    let mut back_src = MemorySource::new(rev, 10.0).unwrap();
    let back = track(
        &mut back_src,
        &human21(),
        &SkeletonFrame {
            joints: last.joints.clone(),
            confidence: None,
        },
        &params,
        &NoProgress,
    )
    .unwrap();
    let end = back.sequence.frames.last().unwrap();
    let mut errs = Vec::new();
    for (j, m) in marks.iter().enumerate() {
        let p = end.joints[j].unwrap();
        errs.push(((p[0] - m[0]).powi(2) + (p[1] - m[1]).powi(2)).sqrt());
    }
    let mean = errs.iter().sum::<f32>() / errs.len() as f32;
    let torso_mean = [J::PELVIS, J::SPINE, J::NECK, J::HEAD, J::HEAD_TOP]
        .iter()
        .map(|&j| errs[j])
        .sum::<f32>()
        / 5.0;
    let moved = {
        let (a, b) = (marks[J::PELVIS], last.joints[J::PELVIS].unwrap());
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
    };
    println!(
        "vtest.avi pedestrian, {FRAMES} frames: pelvis moved {moved:.1} px; round-trip drift mean {mean:.2} px, torso/head {torso_mean:.2} px, max {:.2} px; failures fwd {} back {}",
        errs.iter().cloned().fold(0.0, f32::max),
        fwd.failures,
        back.failures
    );
    for (j, e) in errs.iter().enumerate() {
        println!("  {:>15}: {e:6.2} px", human21().name(j));
    }
    // The person really moved, and the tracked skeleton stays upright and body-sized.
    assert!(moved > 5.0, "pelvis moved only {moved}");
    for f in &fwd.sequence.frames {
        let (h, a) = (
            f.joints[J::HEAD_TOP].unwrap(),
            f.joints[J::LEFT_ANKLE].unwrap(),
        );
        assert!(
            a[1] - h[1] > 40.0 && a[1] - h[1] < 110.0,
            "height {}",
            a[1] - h[1]
        );
    }
    assert!(torso_mean < 8.0, "torso round-trip drift {torso_mean}");
    assert!(mean < 15.0, "round-trip drift {mean}");
    if let Ok(out) = std::env::var("VSYNTH_DUMP_PREVIEW") {
        let mut img = frames[FRAMES - 1].clone();
        vsynth_sprites::track::draw_skeleton(&mut img, &human21(), &last);
        img.save(out).unwrap();
    }
}

fn which_ffmpeg() -> bool {
    std::process::Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok()
}
