//! vsynth-skeleton: 2D skeletons (thesis §3.3.1, Figure 3.10) shared by the
//! sprites (§3.3), pose (§3.4) and scene crates: topologies, poses and
//! sequences, and the skeleton matching cost of §3.3.2 ([`cost`]: pose
//! features and eqs. 3.1–3.3).
//!
//! The default topology is the 21-joint human skeleton of the thesis; see
//! [`human21`] for the picture and [`joints`] for the indices. Custom
//! topologies are JSON lists of joint names with parent links.

#![forbid(unsafe_code)]

pub mod cost;
mod error;
mod sequence;
mod topology;

pub use error::SkeletonError;
pub use sequence::{
    check_compatible, coordinate_ok, SkeletonFrame, SkeletonSequence, MAX_COORDINATE,
};
pub use topology::{
    human21, joints, JointDef, Topology, HUMAN21_NAMES, HUMAN21_PARENTS, MAX_DEPTH, MAX_JOINTS,
};
