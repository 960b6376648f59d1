//! The crate's one error type.

use vsynth_core::{Classify, ErrorKind};

/// Errors from parsing and validating topologies, skeleton sequences and
/// cost parameters. `vsynth_sprites::SpritesError` carries them unchanged
/// (`SpritesError::Skeleton`), with the same message and classification.
#[derive(Debug, thiserror::Error)]
pub enum SkeletonError {
    /// A parameter or input is outside what is accepted.
    #[error("invalid `{field}`: expected {expected}, got {got}")]
    InvalidInput {
        field: String,
        expected: String,
        got: String,
    },
    /// One joint of one frame is unusable (NaN/inf, outside the frame, ...).
    #[error("frame {frame}, joint {joint} (`{name}`): expected {expected}, got {got}")]
    BadJoint {
        frame: usize,
        joint: usize,
        name: String,
        expected: String,
        got: String,
    },
    /// A frame has the wrong number of joints for its topology.
    #[error("frame {frame}: expected {expected} joints, got {got}")]
    JointCount {
        frame: usize,
        expected: usize,
        got: usize,
    },
    /// Source and target skeletons do not share one structure.
    #[error("topology mismatch between source and target: {details}")]
    TopologyMismatch {
        details: String,
        /// Names of the joints that differ (name or parent).
        joints: Vec<String>,
    },
    /// A safety limit was exceeded.
    #[error("{what} exceeds the limit: limit {limit}, got {got}")]
    LimitExceeded { what: String, limit: u64, got: u64 },
    #[error("json: {0}")]
    Json(#[from] serde_json::Error),
}

impl SkeletonError {
    /// Shorthand for [`SkeletonError::InvalidInput`].
    pub fn invalid(
        field: impl Into<String>,
        expected: impl Into<String>,
        got: impl ToString,
    ) -> Self {
        SkeletonError::InvalidInput {
            field: field.into(),
            expected: expected.into(),
            got: got.to_string(),
        }
    }
}

impl Classify for SkeletonError {
    fn kind(&self) -> ErrorKind {
        use SkeletonError::*;
        match self {
            InvalidInput { field, .. } => ErrorKind::field(field.clone()),
            BadJoint { frame, joint, .. } => {
                ErrorKind::field(format!("frames[{frame}].joints[{joint}]"))
            }
            JointCount { frame, .. } => ErrorKind::field(format!("frames[{frame}].joints")),
            TopologyMismatch { joints, .. } => {
                ErrorKind::field(format!("topology ({})", joints.join(", ")))
            }
            LimitExceeded { .. } | Json(_) => ErrorKind::invalid(),
        }
    }
}
