//! Skeleton frames and sequences, their JSON form and validation.

use serde::{Deserialize, Serialize};

use super::topology::{human21, Topology};
use crate::SkeletonError;

/// One pose: a position per joint (`None` when unknown), optionally with a
/// per-joint confidence in 0..1 (set by the tracker).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct SkeletonFrame {
    pub joints: Vec<Option<[f32; 2]>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confidence: Option<Vec<f32>>,
}

impl SkeletonFrame {
    /// A frame with every joint known.
    pub fn from_points(points: &[[f32; 2]]) -> Self {
        Self {
            joints: points.iter().map(|p| Some(*p)).collect(),
            confidence: None,
        }
    }
}

#[derive(Deserialize)]
#[serde(untagged)]
enum TopologySpec {
    Named(String),
    Custom(Topology),
}

#[derive(Deserialize)]
struct RawSequence {
    #[serde(default)]
    topology: Option<TopologySpec>,
    fps: f64,
    frames: Vec<SkeletonFrame>,
}

/// A timed sequence of skeletons sharing one topology. JSON:
/// `{"topology": "human21" | {"joints": [...]}, "fps": 30, "frames": [{"joints": [[x, y], null, ...]}]}`
/// (`topology` may be omitted for `human21`). Coordinates are image pixels, y down.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SkeletonSequence {
    pub topology: Topology,
    pub fps: f64,
    pub frames: Vec<SkeletonFrame>,
}

impl<'de> Deserialize<'de> for SkeletonSequence {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let raw = RawSequence::deserialize(d)?;
        let topology = match raw.topology {
            None => human21(),
            Some(TopologySpec::Named(n)) if n == "human21" => human21(),
            Some(TopologySpec::Named(n)) => {
                return Err(serde::de::Error::custom(format!(
                    "unknown topology {n:?} (expected \"human21\" or an object with joints)"
                )))
            }
            Some(TopologySpec::Custom(t)) => t,
        };
        Ok(SkeletonSequence {
            topology,
            fps: raw.fps,
            frames: raw.frames,
        })
    }
}

impl SkeletonSequence {
    pub fn new(topology: Topology, fps: f64, frames: Vec<SkeletonFrame>) -> Self {
        Self {
            topology,
            fps,
            frames,
        }
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Parse JSON and validate the structure (not the frame size).
    pub fn from_json(json: &str) -> Result<Self, SkeletonError> {
        let s: SkeletonSequence = serde_json::from_str(json)?;
        s.validate(None)?;
        Ok(s)
    }

    pub fn to_json(&self) -> Result<String, SkeletonError> {
        Ok(serde_json::to_string(self)?)
    }

    /// Validate the topology, fps, joint counts, that coordinates are finite
    /// and within ±[`MAX_COORDINATE`] and, when `frame_size` (width, height) is given, that joints lie inside
    /// the frame. Errors name the frame and joint.
    pub fn validate(&self, frame_size: Option<(u32, u32)>) -> Result<(), SkeletonError> {
        self.topology.validate()?;
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(SkeletonError::invalid("fps", "a positive number", self.fps));
        }
        let n = self.topology.len();
        for (f, frame) in self.frames.iter().enumerate() {
            if frame.joints.len() != n {
                return Err(SkeletonError::JointCount {
                    frame: f,
                    expected: n,
                    got: frame.joints.len(),
                });
            }
            if let Some(c) = &frame.confidence {
                if c.len() != n {
                    return Err(SkeletonError::invalid(
                        format!("frames[{f}].confidence.len()"),
                        n.to_string(),
                        c.len(),
                    ));
                }
            }
            for (j, p) in frame.joints.iter().enumerate() {
                let Some(p) = p else { continue };
                let bad = |expected: String| SkeletonError::BadJoint {
                    frame: f,
                    joint: j,
                    name: self.topology.name(j).to_string(),
                    expected,
                    got: format!("[{}, {}]", p[0], p[1]),
                };
                if !coordinate_ok(*p) {
                    return Err(bad(format!("finite coordinates within ±{MAX_COORDINATE}")));
                }
                if let Some((w, h)) = frame_size {
                    if p[0] < 0.0 || p[1] < 0.0 || p[0] > w as f32 || p[1] > h as f32 {
                        return Err(bad(format!("a point inside the {w}x{h} frame")));
                    }
                }
            }
        }
        Ok(())
    }

    /// Linear interpolation of missing joints between the nearest frames
    /// before and after that know them (held constant at the ends). Joints
    /// never known stay `None`.
    pub fn fill_gaps(&mut self) {
        let n = self.topology.len();
        for j in 0..n {
            let known: Vec<usize> = (0..self.frames.len())
                .filter(|&f| self.frames[f].joints.get(j).copied().flatten().is_some())
                .collect();
            if known.is_empty() {
                continue;
            }
            let get = |s: &Self, f: usize| s.frames[f].joints[j].unwrap_or([0.0, 0.0]);
            for f in 0..self.frames.len() {
                if self.frames[f].joints[j].is_some() {
                    continue;
                }
                let after = known.partition_point(|&k| k < f);
                let p = match (after.checked_sub(1).map(|i| known[i]), known.get(after)) {
                    (Some(a), Some(&b)) => {
                        let t = (f - a) as f32 / (b - a) as f32;
                        let (pa, pb) = (get(self, a), get(self, b));
                        [pa[0] + t * (pb[0] - pa[0]), pa[1] + t * (pb[1] - pa[1])]
                    }
                    (Some(a), None) => get(self, a),
                    (None, Some(&b)) => get(self, b),
                    (None, None) => continue,
                };
                self.frames[f].joints[j] = Some(p);
            }
        }
    }
}

/// Largest joint coordinate magnitude (pixels) any skeleton may use: far
/// outside any frame, small enough that per-pixel work along a bone stays bounded.
pub const MAX_COORDINATE: f32 = 100_000.0;

/// Whether a joint position is finite and within ±[`MAX_COORDINATE`].
pub fn coordinate_ok(p: [f32; 2]) -> bool {
    p.iter().all(|v| v.is_finite() && v.abs() <= MAX_COORDINATE)
}

/// Check that source and target share a topology (same joint names and
/// parents, in order); the error names the joints that differ.
pub fn check_compatible(source: &Topology, target: &Topology) -> Result<(), SkeletonError> {
    if source == target {
        return Ok(());
    }
    let mut differing = Vec::new();
    let n = source.len().max(target.len());
    for i in 0..n {
        let (a, b) = (source.joints.get(i), target.joints.get(i));
        if a != b {
            let name = a.or(b).map_or("?".to_string(), |j| j.name.clone());
            differing.push(name);
        }
    }
    Err(SkeletonError::TopologyMismatch {
        details: format!(
            "source has {} joints, target has {}; differing joints (name or parent): {}",
            source.len(),
            target.len(),
            differing.join(", ")
        ),
        joints: differing,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::JointDef;

    fn seq_json(frames: &str) -> String {
        format!(
            r#"{{"topology":{{"joints":[{{"name":"a","parent":null}},{{"name":"b","parent":0}}]}},"fps":25,"frames":[{frames}]}}"#
        )
    }

    #[test]
    fn sequence_json_round_trips_and_accepts_the_named_default_topology() {
        let s = SkeletonSequence::from_json(&seq_json(r#"{"joints":[[1,2],null]}"#)).unwrap();
        assert_eq!(s.frames[0].joints, vec![Some([1.0, 2.0]), None]);
        let back = SkeletonSequence::from_json(&s.to_json().unwrap()).unwrap();
        assert_eq!(back, s);
        let frame: String = format!(r#"{{"joints":[{}]}}"#, vec!["[1,1]"; 21].join(","));
        let d = SkeletonSequence::from_json(&format!(
            r#"{{"topology":"human21","fps":30,"frames":[{frame}]}}"#
        ))
        .unwrap();
        assert!(d.topology.is_human21());
    }

    #[test]
    fn validation_names_the_frame_and_joint_of_a_bad_point() {
        let mut s = SkeletonSequence::from_json(&seq_json(
            r#"{"joints":[[1,2],[3,4]]},{"joints":[[1,2],[300,4]]}"#,
        ))
        .unwrap();
        match s.validate(Some((100, 100))).unwrap_err() {
            SkeletonError::BadJoint {
                frame, joint, name, ..
            } => assert_eq!((frame, joint, name.as_str()), (1, 1, "b")),
            e => panic!("{e}"),
        }
        s.frames[0].joints[0] = Some([f32::NAN, 0.0]);
        let e = s.validate(None).unwrap_err().to_string();
        assert!(e.contains("frame 0, joint 0"), "{e}");
        let e = SkeletonSequence::from_json(&seq_json(r#"{"joints":[[1,2]]}"#)).unwrap_err();
        assert!(matches!(
            e,
            SkeletonError::JointCount {
                frame: 0,
                expected: 2,
                got: 1
            }
        ));
    }

    #[test]
    fn topology_mismatch_names_the_differing_joints() {
        let a = human21();
        let mut b = human21();
        b.joints[5] = JointDef {
            name: "lshoulder".into(),
            parent: Some(2),
        };
        match check_compatible(&a, &b).unwrap_err() {
            SkeletonError::TopologyMismatch { joints, .. } => {
                assert_eq!(joints, vec!["left_shoulder"])
            }
            e => panic!("{e}"),
        }
    }

    #[test]
    fn gaps_are_filled_by_interpolation_between_known_frames() {
        let mut s = SkeletonSequence::from_json(&seq_json(
            r#"{"joints":[[0,0],null]},{"joints":[null,[5,5]]},{"joints":[null,null]},{"joints":[[4,8],[5,5]]}"#,
        ))
        .unwrap();
        s.fill_gaps();
        assert_eq!(s.frames[1].joints[0], Some([4.0 / 3.0, 8.0 / 3.0]));
        assert_eq!(s.frames[0].joints[1], Some([5.0, 5.0]));
    }
}
