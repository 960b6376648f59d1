//! 2D skeletons (thesis §3.3.1, Figure 3.10): topologies, poses and sequences.
//!
//! The default topology is the 21-joint human skeleton of the thesis; see
//! [`human21`] for the picture and [`joints`] for the indices. Custom
//! topologies are JSON lists of joint names with parent links.

mod sequence;
mod topology;

pub use sequence::{
    check_compatible, coordinate_ok, SkeletonFrame, SkeletonSequence, MAX_COORDINATE,
};
pub use topology::{
    human21, joints, JointDef, Topology, HUMAN21_NAMES, HUMAN21_PARENTS, MAX_DEPTH, MAX_JOINTS,
};
