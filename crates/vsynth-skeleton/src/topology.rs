//! Skeleton topologies: named joints with parent links.

use serde::{Deserialize, Serialize};

use crate::SkeletonError;

/// Most joints a topology may have (hardening against hostile input).
pub const MAX_JOINTS: usize = 4096;
/// Deepest parent chain a topology may have.
pub const MAX_DEPTH: usize = 256;

/// Indices of the 21 joints of [`human21`].
pub mod joints {
    pub const PELVIS: usize = 0;
    pub const SPINE: usize = 1;
    pub const NECK: usize = 2;
    pub const HEAD: usize = 3;
    pub const HEAD_TOP: usize = 4;
    pub const LEFT_SHOULDER: usize = 5;
    pub const LEFT_ELBOW: usize = 6;
    pub const LEFT_WRIST: usize = 7;
    pub const LEFT_HAND: usize = 8;
    pub const RIGHT_SHOULDER: usize = 9;
    pub const RIGHT_ELBOW: usize = 10;
    pub const RIGHT_WRIST: usize = 11;
    pub const RIGHT_HAND: usize = 12;
    pub const LEFT_HIP: usize = 13;
    pub const LEFT_KNEE: usize = 14;
    pub const LEFT_ANKLE: usize = 15;
    pub const LEFT_FOOT: usize = 16;
    pub const RIGHT_HIP: usize = 17;
    pub const RIGHT_KNEE: usize = 18;
    pub const RIGHT_ANKLE: usize = 19;
    pub const RIGHT_FOOT: usize = 20;
}

/// Names of the [`human21`] joints, in index order.
pub const HUMAN21_NAMES: [&str; 21] = [
    "pelvis",
    "spine",
    "neck",
    "head",
    "head_top",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "left_hand",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "right_hand",
    "left_hip",
    "left_knee",
    "left_ankle",
    "left_foot",
    "right_hip",
    "right_knee",
    "right_ankle",
    "right_foot",
];

/// Parents of the [`human21`] joints (`None` for the root, the pelvis).
pub const HUMAN21_PARENTS: [Option<usize>; 21] = [
    None,
    Some(0),
    Some(1),
    Some(2),
    Some(3),
    Some(2),
    Some(5),
    Some(6),
    Some(7),
    Some(2),
    Some(9),
    Some(10),
    Some(11),
    Some(0),
    Some(13),
    Some(14),
    Some(15),
    Some(0),
    Some(17),
    Some(18),
    Some(19),
];

/// One joint: its name and the index of its parent (`None` for a root).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct JointDef {
    pub name: String,
    pub parent: Option<usize>,
}

/// A skeleton structure. JSON: `{"joints": [{"name": "pelvis", "parent": null}, ...]}`
/// where `parent` is the index of an earlier or later joint, or null.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Topology {
    pub joints: Vec<JointDef>,
}

/// The default 21-joint human skeleton (the subject's left/right, image
/// coordinates with y down). Joint indices are in [`joints`]:
///
/// ```text
///                     4 head_top
///                     |
///                     3 head
///                     |
///   9 r_shoulder ---- 2 neck ---- 5 l_shoulder
///   |                 |                     |
///   10 r_elbow        |                     6 l_elbow
///   |                 1 spine               |
///   11 r_wrist        |                     7 l_wrist
///   |                 |                     |
///   12 r_hand         0 pelvis (root)       8 l_hand
///                   /   \
///         17 r_hip        13 l_hip
///           |               |
///        18 r_knee       14 l_knee
///           |               |
///        19 r_ankle      15 l_ankle
///           |               |
///        20 r_foot       16 l_foot
/// ```
///
/// Limbs (bones) run from each joint to its parent: 20 limbs.
pub fn human21() -> Topology {
    Topology {
        joints: HUMAN21_NAMES
            .iter()
            .zip(HUMAN21_PARENTS)
            .map(|(n, p)| JointDef {
                name: (*n).to_string(),
                parent: p,
            })
            .collect(),
    }
}

impl Topology {
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    pub fn name(&self, joint: usize) -> &str {
        self.joints.get(joint).map_or("?", |j| j.name.as_str())
    }

    pub fn parent(&self, joint: usize) -> Option<usize> {
        self.joints.get(joint).and_then(|j| j.parent)
    }

    /// Index of the joint called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// True for the default human topology.
    pub fn is_human21(&self) -> bool {
        *self == human21()
    }

    /// Parse and validate a topology from JSON.
    pub fn from_json(json: &str) -> Result<Self, SkeletonError> {
        let t: Topology = serde_json::from_str(json)?;
        t.validate()?;
        Ok(t)
    }

    /// Check sizes, unique non-empty names, parent indices in range and an
    /// acyclic hierarchy no deeper than [`MAX_DEPTH`] (no recursion).
    pub fn validate(&self) -> Result<(), SkeletonError> {
        let n = self.joints.len();
        if n == 0 {
            return Err(SkeletonError::invalid(
                "topology.joints",
                "at least one joint",
                0,
            ));
        }
        if n > MAX_JOINTS {
            return Err(SkeletonError::LimitExceeded {
                what: "topology joints".into(),
                limit: MAX_JOINTS as u64,
                got: n as u64,
            });
        }
        let mut seen = std::collections::HashSet::new();
        for (i, j) in self.joints.iter().enumerate() {
            if j.name.is_empty() || !seen.insert(j.name.as_str()) {
                return Err(SkeletonError::invalid(
                    format!("topology.joints[{i}].name"),
                    "a non-empty unique name",
                    format!("{:?}", j.name),
                ));
            }
            if let Some(p) = j.parent {
                if p >= n || p == i {
                    return Err(SkeletonError::invalid(
                        format!("topology.joints[{i}].parent"),
                        format!("an index in 0..{n} other than {i}"),
                        p,
                    ));
                }
            }
        }
        for i in 0..n {
            let mut cur = i;
            let mut depth = 0;
            while let Some(p) = self.joints[cur].parent {
                depth += 1;
                if depth > MAX_DEPTH.min(n) {
                    let what = if depth > n { "cyclic" } else { "too deep" };
                    return Err(SkeletonError::invalid(
                        format!("topology.joints[{i}] (`{}`)", self.joints[i].name),
                        format!("an acyclic hierarchy at most {MAX_DEPTH} deep"),
                        what,
                    ));
                }
                cur = p;
            }
        }
        Ok(())
    }

    /// Children of every joint.
    pub fn children(&self) -> Vec<Vec<usize>> {
        let mut c = vec![Vec::new(); self.len()];
        for (i, j) in self.joints.iter().enumerate() {
            if let Some(p) = j.parent {
                if p < c.len() {
                    c[p].push(i);
                }
            }
        }
        c
    }

    /// Pairs of adjacent limbs used by the matching cost (eqs. 3.1–3.2). A
    /// limb is named by its child joint (limb `j` runs parent(j) → j). Pairs
    /// are (limb j, limb parent(j)) along chains, plus consecutive sibling
    /// limbs that share a joint with no limb above it (e.g. the limbs leaving
    /// the pelvis), so every limb takes part.
    pub fn adjacent_limb_pairs(&self) -> Vec<(usize, usize)> {
        let mut pairs = Vec::new();
        for (i, j) in self.joints.iter().enumerate() {
            if let Some(p) = j.parent {
                if self.parent(p).is_some() {
                    pairs.push((i, p));
                }
            }
        }
        for (p, kids) in self.children().iter().enumerate() {
            if self.parent(p).is_none() {
                for w in kids.windows(2) {
                    pairs.push((w[0], w[1]));
                }
            }
        }
        pairs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn human21_is_valid_with_twenty_limbs_and_a_pelvis_root() {
        let t = human21();
        t.validate().unwrap();
        assert_eq!(t.len(), 21);
        assert_eq!(t.joints.iter().filter(|j| j.parent.is_none()).count(), 1);
        assert_eq!(t.parent(joints::LEFT_HAND), Some(joints::LEFT_WRIST));
        assert_eq!(t.index_of("right_foot"), Some(joints::RIGHT_FOOT));
        // 17 chain pairs (joints whose parent is not the root) + 2 root sibling pairs.
        assert_eq!(t.adjacent_limb_pairs().len(), 19);
    }

    #[test]
    fn cyclic_and_out_of_range_parents_are_errors() {
        let cyc = Topology {
            joints: vec![
                JointDef {
                    name: "a".into(),
                    parent: Some(1),
                },
                JointDef {
                    name: "b".into(),
                    parent: Some(0),
                },
            ],
        };
        let e = cyc.validate().unwrap_err().to_string();
        assert!(e.contains("cyclic"), "{e}");
        let bad = Topology::from_json(r#"{"joints":[{"name":"a","parent":7}]}"#).unwrap_err();
        assert!(bad.to_string().contains("parent"), "{bad}");
        let dup = Topology::from_json(
            r#"{"joints":[{"name":"a","parent":null},{"name":"a","parent":0}]}"#,
        );
        assert!(dup.is_err());
    }

    #[test]
    fn a_million_joint_chain_is_rejected_without_recursion() {
        let joints = (0..1_000_000usize)
            .map(|i| JointDef {
                name: format!("j{i}"),
                parent: i.checked_sub(1),
            })
            .collect();
        let e = Topology { joints }.validate().unwrap_err();
        assert!(matches!(e, SkeletonError::LimitExceeded { .. }));
        let deep = Topology {
            joints: (0..1000usize)
                .map(|i| JointDef {
                    name: format!("j{i}"),
                    parent: i.checked_sub(1),
                })
                .collect(),
        };
        assert!(deep
            .validate()
            .unwrap_err()
            .to_string()
            .contains("too deep"));
    }
}
