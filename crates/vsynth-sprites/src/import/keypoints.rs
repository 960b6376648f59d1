//! COCO-17 and OpenPose BODY_25 keypoint JSON → 21-joint sequences.
//!
//! Mapping (21-joint ← keypoint; "mid(a,b)" = midpoint when both are known):
//!
//! | 21-joint     | COCO-17                 | BODY_25                  |
//! |--------------|-------------------------|--------------------------|
//! | pelvis       | mid(l_hip, r_hip)       | MidHip (8)               |
//! | spine        | mid(pelvis, neck)       | mid(MidHip, Neck)        |
//! | neck         | mid(l_sho, r_sho)       | Neck (1)                 |
//! | head         | nose (0)                | Nose (0)                 |
//! | head_top     | null                    | null                     |
//! | shoulders    | 5 / 6                   | LShoulder 5 / RShoulder 2|
//! | elbows       | 7 / 8                   | 6 / 3                    |
//! | wrists       | 9 / 10                  | 7 / 4                    |
//! | hands        | null                    | null                     |
//! | hips         | 11 / 12                 | 12 / 9                   |
//! | knees        | 13 / 14                 | 13 / 10                  |
//! | ankles       | 15 / 16                 | 14 / 11                  |
//! | feet         | null                    | LBigToe 19 / RBigToe 22  |
//!
//! Input: a JSON array with one entry per frame. COCO entries are either a flat
//! array of 51 numbers (`x, y, v` ×17) or an object with `"keypoints"`;
//! OpenPose entries are OpenPose frame documents `{"people": [{"pose_keypoints_2d": [75 numbers]}]}`
//! (the most confident person is used; no people → all joints null).
//! A single frame object (not in an array) is accepted too.

use serde_json::Value;

use crate::skeleton::{human21, joints as J, SkeletonFrame, SkeletonSequence};
use crate::SpritesError;

/// Most keypoint frames accepted.
pub const MAX_KEYPOINT_FRAMES: usize = 1_000_000;

fn frames_of(v: &Value) -> Vec<&Value> {
    match v {
        Value::Array(a) if a.first().is_some_and(|x| !x.is_number()) => a.iter().collect(),
        other => vec![other],
    }
}

fn flat_numbers(v: &Value, frame: usize, expected: usize) -> Result<Vec<f32>, SpritesError> {
    let a = v.as_array().ok_or_else(|| {
        SpritesError::invalid(
            format!("frames[{frame}].keypoints"),
            "an array of numbers",
            v.to_string().chars().take(40).collect::<String>(),
        )
    })?;
    if a.len() != expected {
        return Err(SpritesError::invalid(
            format!("frames[{frame}].keypoints.len()"),
            expected.to_string(),
            a.len(),
        ));
    }
    a.iter()
        .enumerate()
        .map(|(i, x)| {
            x.as_f64().map(|f| f as f32).ok_or_else(|| {
                SpritesError::invalid(format!("frames[{frame}].keypoints[{i}]"), "a number", x)
            })
        })
        .collect()
}

fn point(kp: &[f32], i: usize, min_conf: f32) -> Option<[f32; 2]> {
    let (x, y, c) = (kp[3 * i], kp[3 * i + 1], kp[3 * i + 2]);
    (c > min_conf && x.is_finite() && y.is_finite()).then_some([x, y])
}

fn mid(a: Option<[f32; 2]>, b: Option<[f32; 2]>) -> Option<[f32; 2]> {
    Some([(a?[0] + b?[0]) / 2.0, (a?[1] + b?[1]) / 2.0])
}

fn check_count(n: usize) -> Result<(), SpritesError> {
    if n > MAX_KEYPOINT_FRAMES {
        return Err(SpritesError::LimitExceeded {
            what: "keypoint frames".into(),
            limit: MAX_KEYPOINT_FRAMES as u64,
            got: n as u64,
        });
    }
    Ok(())
}

/// COCO-17 keypoints → 21 joints. COCO visibility 0 (or confidence ≤ `min_confidence`) → null.
pub fn import_coco17(
    json: &str,
    fps: f64,
    min_confidence: f32,
) -> Result<SkeletonSequence, SpritesError> {
    let v: Value = serde_json::from_str(json)?;
    let frames = frames_of(&v);
    check_count(frames.len())?;
    let mut out = Vec::with_capacity(frames.len());
    for (f, fr) in frames.iter().enumerate() {
        let kv = fr.get("keypoints").unwrap_or(fr);
        let kp = flat_numbers(kv, f, 51)?;
        let p = |i| point(&kp, i, min_confidence);
        let mut j = vec![None; 21];
        j[J::HEAD] = p(0);
        j[J::LEFT_SHOULDER] = p(5);
        j[J::RIGHT_SHOULDER] = p(6);
        j[J::LEFT_ELBOW] = p(7);
        j[J::RIGHT_ELBOW] = p(8);
        j[J::LEFT_WRIST] = p(9);
        j[J::RIGHT_WRIST] = p(10);
        j[J::LEFT_HIP] = p(11);
        j[J::RIGHT_HIP] = p(12);
        j[J::LEFT_KNEE] = p(13);
        j[J::RIGHT_KNEE] = p(14);
        j[J::LEFT_ANKLE] = p(15);
        j[J::RIGHT_ANKLE] = p(16);
        j[J::NECK] = mid(j[J::LEFT_SHOULDER], j[J::RIGHT_SHOULDER]);
        j[J::PELVIS] = mid(j[J::LEFT_HIP], j[J::RIGHT_HIP]);
        j[J::SPINE] = mid(j[J::PELVIS], j[J::NECK]);
        out.push(SkeletonFrame {
            joints: j,
            confidence: None,
        });
    }
    let s = SkeletonSequence::new(human21(), fps, out);
    s.validate(None)?;
    Ok(s)
}

/// OpenPose BODY_25 frames → 21 joints.
pub fn import_openpose25(
    json: &str,
    fps: f64,
    min_confidence: f32,
) -> Result<SkeletonSequence, SpritesError> {
    let v: Value = serde_json::from_str(json)?;
    let frames = frames_of(&v);
    check_count(frames.len())?;
    let mut out = Vec::with_capacity(frames.len());
    for (f, fr) in frames.iter().enumerate() {
        let people = fr.get("people").and_then(|p| p.as_array()).ok_or_else(|| {
            SpritesError::invalid(
                format!("frames[{f}].people"),
                "an array of people",
                "missing",
            )
        })?;
        let mut best: Option<(f32, Vec<f32>)> = None;
        for person in people {
            let kv = person.get("pose_keypoints_2d").ok_or_else(|| {
                SpritesError::invalid(
                    format!("frames[{f}].people[].pose_keypoints_2d"),
                    "75 numbers",
                    "missing",
                )
            })?;
            let kp = flat_numbers(kv, f, 75)?;
            let score: f32 = kp.iter().skip(2).step_by(3).sum();
            if best.as_ref().is_none_or(|b| score > b.0) {
                best = Some((score, kp));
            }
        }
        let mut j = vec![None; 21];
        if let Some((_, kp)) = best {
            let p = |i| point(&kp, i, min_confidence);
            j[J::HEAD] = p(0);
            j[J::NECK] = p(1);
            j[J::RIGHT_SHOULDER] = p(2);
            j[J::RIGHT_ELBOW] = p(3);
            j[J::RIGHT_WRIST] = p(4);
            j[J::LEFT_SHOULDER] = p(5);
            j[J::LEFT_ELBOW] = p(6);
            j[J::LEFT_WRIST] = p(7);
            j[J::PELVIS] = p(8);
            j[J::RIGHT_HIP] = p(9);
            j[J::RIGHT_KNEE] = p(10);
            j[J::RIGHT_ANKLE] = p(11);
            j[J::LEFT_HIP] = p(12);
            j[J::LEFT_KNEE] = p(13);
            j[J::LEFT_ANKLE] = p(14);
            j[J::LEFT_FOOT] = p(19);
            j[J::RIGHT_FOOT] = p(22);
            if j[J::NECK].is_none() {
                j[J::NECK] = mid(j[J::LEFT_SHOULDER], j[J::RIGHT_SHOULDER]);
            }
            if j[J::PELVIS].is_none() {
                j[J::PELVIS] = mid(j[J::LEFT_HIP], j[J::RIGHT_HIP]);
            }
            j[J::SPINE] = mid(j[J::PELVIS], j[J::NECK]);
        }
        out.push(SkeletonFrame {
            joints: j,
            confidence: None,
        });
    }
    let s = SkeletonSequence::new(human21(), fps, out);
    s.validate(None)?;
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coco_keypoints_map_onto_the_21_joints_with_derived_neck_and_pelvis() {
        let mut kp = vec![0.0f32; 51];
        for i in 0..17 {
            kp[3 * i] = 10.0 * i as f32;
            kp[3 * i + 1] = 5.0 * i as f32;
            kp[3 * i + 2] = 2.0;
        }
        kp[3 * 16 + 2] = 0.0; // right ankle not labelled
        let json = serde_json::to_string(&vec![
            serde_json::json!({ "keypoints": kp }),
            serde_json::json!(kp),
        ])
        .unwrap();
        let s = import_coco17(&json, 25.0, 0.05).unwrap();
        assert_eq!(s.len(), 2);
        let f = &s.frames[1];
        assert_eq!(f.joints[J::LEFT_SHOULDER], Some([50.0, 25.0]));
        assert_eq!(f.joints[J::NECK], Some([55.0, 27.5]));
        assert_eq!(f.joints[J::PELVIS], Some([115.0, 57.5]));
        assert_eq!(f.joints[J::RIGHT_ANKLE], None);
        assert_eq!(f.joints[J::LEFT_HAND], None);
        assert!(import_coco17("[[1,2,3]]", 25.0, 0.05).is_err());
    }

    #[test]
    fn openpose_uses_the_most_confident_person_and_empty_frames_are_null() {
        let person = |c: f32, x: f32| {
            let mut kp = vec![0.0f32; 75];
            for i in 0..25 {
                kp[3 * i] = x + i as f32;
                kp[3 * i + 1] = i as f32;
                kp[3 * i + 2] = c;
            }
            serde_json::json!({ "pose_keypoints_2d": kp })
        };
        let json = serde_json::json!([
            { "people": [person(0.3, 0.0), person(0.9, 100.0)] },
            { "people": [] }
        ])
        .to_string();
        let s = import_openpose25(&json, 30.0, 0.05).unwrap();
        assert_eq!(s.frames[0].joints[J::NECK], Some([101.0, 1.0]));
        assert_eq!(s.frames[0].joints[J::RIGHT_FOOT], Some([122.0, 22.0]));
        assert!(s.frames[1].joints.iter().all(|j| j.is_none()));
    }
}
