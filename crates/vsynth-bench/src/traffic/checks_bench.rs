//! Bench of the shared input checks (`vsynth_core::video::checks`, issue #16) on
//! procedural cases with known truth: `cut_detection_f1` (two-shot videos made of
//! different camera scenes or traffic clips, and one-shot videos) and
//! `camera_motion_detection_f1` (panning, tilting and zooming cameras against static
//! ones with moving actors, a rippling pond and traffic).

use std::collections::BTreeMap;
use std::sync::Arc;

use vsynth_core::video::checks::{camera_motion, scene_cuts, InputCheckParams};
use vsynth_core::video::{FrameSource, MemorySource};
use vsynth_core::{CoreError, Frame, NoProgress};
use vsynth_scenes::camera::{CameraSceneParams, CameraWorld};

use super::procedural::procedural_clip;
use vsynth_traffic::TrafficError;

/// Shots per seed: five camera scenes and a traffic clip.
const PER_SEED: usize = 6;

/// One procedural shot and whether its camera moves.
struct Shot {
    frames: Vec<Frame>,
    moving: bool,
}

fn camera_shot(seed: u64, frames: usize, moving: &str) -> Result<Shot, CoreError> {
    let still = CameraSceneParams {
        width: 192,
        height: 108,
        frames,
        seed,
        pan_deg: 0.0,
        tilt_deg: 0.0,
        roll_deg: 0.0,
        zoom: 0.0,
        loops: 0.0,
        ..CameraSceneParams::default()
    };
    let p = match moving {
        "pan" => CameraSceneParams {
            pan_deg: 25.0,
            loops: 0.5,
            ..still
        },
        "tilt" => CameraSceneParams {
            tilt_deg: 12.0,
            loops: 0.5,
            ..still
        },
        "zoom" => CameraSceneParams {
            zoom: 0.5,
            loops: 0.5,
            ..still
        },
        "all" => CameraSceneParams {
            pan_deg: 20.0,
            tilt_deg: 6.0,
            roll_deg: 2.0,
            zoom: 0.15,
            loops: 0.5,
            ..still
        },
        _ => still,
    };
    let world = Arc::new(CameraWorld::new(&p)?);
    let mut src = world.source();
    let frames = (0..frames as u64)
        .map(|i| src.frame(i))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Shot {
        frames,
        moving: moving != "static",
    })
}

fn traffic_shot(seed: u64, frames: usize) -> Shot {
    let clip = procedural_clip(192, 108, 3, frames, seed);
    Shot {
        frames: clip.frames,
        moving: false,
    }
}

/// (true positives, false positives, false negatives) → F1 (1 when nothing was to find
/// and nothing was found).
fn f1(tp: usize, fp: usize, fn_: usize) -> f64 {
    if tp + fp + fn_ == 0 {
        1.0
    } else {
        2.0 * tp as f64 / (2 * tp + fp + fn_) as f64
    }
}

/// `cut_detection_f1`, `camera_motion_detection_f1` and the case counts.
pub fn input_check_metrics(quick: bool) -> Result<BTreeMap<String, f64>, TrafficError> {
    let frames = 40;
    let seeds: Vec<u64> = if quick { vec![1, 2] } else { vec![1, 2, 3, 4] };
    let mut shots = Vec::new();
    for &s in &seeds {
        for kind in ["static", "pan", "tilt", "zoom", "all"] {
            shots.push(camera_shot(s, frames, kind)?);
        }
        shots.push(traffic_shot(s + 10, frames));
    }
    let p = InputCheckParams::default();
    // Camera motion on every shot.
    let (mut tp, mut fp, mut fn_) = (0, 0, 0);
    for s in &shots {
        let mut src = MemorySource::new(s.frames.clone(), 25.0)?;
        let moving = camera_motion(&mut src, &p, &NoProgress)?.is_moving();
        match (moving, s.moving) {
            (true, true) => tp += 1,
            (true, false) => fp += 1,
            (false, true) => fn_ += 1,
            _ => {}
        }
    }
    let mut out = BTreeMap::new();
    out.insert("camera_motion_detection_f1".into(), f1(tp, fp, fn_));
    out.insert("camera_motion_cases".into(), shots.len() as f64);
    // Cuts: every shot alone (no cut), and each shot followed by the second half of a
    // shot of another world (seed) and kind.
    let (mut tp, mut fp, mut fn_) = (0, 0, 0);
    let mut cases = 0;
    for (i, s) in shots.iter().enumerate() {
        let next = &shots[(i + PER_SEED + 1) % shots.len()];
        let at = frames / 2 + i % 5;
        let mut two: Vec<Frame> = s.frames[..at].to_vec();
        two.extend(next.frames[frames / 2..].iter().cloned());
        for (video, truth) in [(s.frames.clone(), None), (two, Some(at as u64))] {
            cases += 1;
            let mut src = MemorySource::new(video, 25.0)?;
            let found = scene_cuts(&mut src, &p, &NoProgress)?;
            let hit = truth.is_some_and(|t| found.iter().any(|f| f.abs_diff(t) <= 1));
            tp += usize::from(hit);
            fn_ += usize::from(truth.is_some() && !hit);
            fp += found.len() - usize::from(hit);
        }
    }
    out.insert("cut_detection_f1".into(), f1(tp, fp, fn_));
    out.insert("cut_cases".into(), cases as f64);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_input_checks_find_the_procedural_cuts_and_camera_motion() {
        let m = input_check_metrics(true).unwrap();
        println!("{m:?}");
        assert!(m["cut_detection_f1"] >= 0.95, "{m:?}");
        assert!(m["camera_motion_detection_f1"] >= 0.95, "{m:?}");
    }
}
