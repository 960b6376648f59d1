//! The crate's one error type.

use vsynth_core::{Classify, CoreError, ErrorKind};

/// Errors from skeleton handling, importers, tracking and matching.
#[derive(Debug, thiserror::Error)]
pub enum SpritesError {
    /// A parameter or input is outside what the algorithm accepts.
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
    /// The target sequence has no frames.
    #[error("the target skeleton sequence is empty")]
    EmptyTarget,
    /// The source sequence has no frames.
    #[error("the source skeleton sequence is empty")]
    EmptySource,
    /// Tracking needs every joint in the first frame.
    #[error("first frame is missing joints needed for tracking: {joints:?}")]
    MissingFirstFrameJoints { joints: Vec<String> },
    /// A mocap or keypoint file could not be parsed.
    #[error("{format} parse error at line {line}: {message}")]
    Parse {
        format: &'static str,
        line: usize,
        message: String,
    },
    /// A safety limit was exceeded.
    #[error("{what} exceeds the limit: limit {limit}, got {got}")]
    LimitExceeded { what: String, limit: u64, got: u64 },
    /// Tracking kept fewer joint-frames than [`crate::track::TrackParams::min_tracked_fraction`].
    #[error("tracking lost too much: {tracked:.1} % of joint-frames tracked, below the required {required:.1} % (first failures: {first})")]
    TrackingLost {
        tracked: f64,
        required: f64,
        first: String,
    },
    /// The caller canceled the work.
    #[error("canceled")]
    Canceled,
    /// An error from vsynth-core (video I/O, tracking kernels).
    #[error(transparent)]
    Core(CoreError),
    #[error("json: {0}")]
    Json(#[from] serde_json::Error),
    #[error("image encoding: {0}")]
    Image(String),
}

impl SpritesError {
    /// Shorthand for [`SpritesError::InvalidInput`].
    pub fn invalid(
        field: impl Into<String>,
        expected: impl Into<String>,
        got: impl ToString,
    ) -> Self {
        SpritesError::InvalidInput {
            field: field.into(),
            expected: expected.into(),
            got: got.to_string(),
        }
    }

    pub(crate) fn parse(format: &'static str, line: usize, message: impl Into<String>) -> Self {
        SpritesError::Parse {
            format,
            line,
            message: message.into(),
        }
    }
}

impl From<CoreError> for SpritesError {
    fn from(e: CoreError) -> Self {
        match e {
            CoreError::Canceled => SpritesError::Canceled,
            other => SpritesError::Core(other),
        }
    }
}

impl From<vsynth_skeleton::SkeletonError> for SpritesError {
    /// Each skeleton error becomes the sprites variant of the same name and message.
    fn from(e: vsynth_skeleton::SkeletonError) -> Self {
        use vsynth_skeleton::SkeletonError as S;
        match e {
            S::InvalidInput {
                field,
                expected,
                got,
            } => SpritesError::InvalidInput {
                field,
                expected,
                got,
            },
            S::BadJoint {
                frame,
                joint,
                name,
                expected,
                got,
            } => SpritesError::BadJoint {
                frame,
                joint,
                name,
                expected,
                got,
            },
            S::JointCount {
                frame,
                expected,
                got,
            } => SpritesError::JointCount {
                frame,
                expected,
                got,
            },
            S::TopologyMismatch { details, joints } => {
                SpritesError::TopologyMismatch { details, joints }
            }
            S::LimitExceeded { what, limit, got } => {
                SpritesError::LimitExceeded { what, limit, got }
            }
            S::Json(e) => SpritesError::Json(e),
        }
    }
}

impl Classify for SpritesError {
    fn kind(&self) -> ErrorKind {
        use SpritesError::*;
        match self {
            InvalidInput { field, .. } => ErrorKind::field(field.clone()),
            BadJoint { frame, joint, .. } => {
                ErrorKind::field(format!("frames[{frame}].joints[{joint}]"))
            }
            JointCount { frame, .. } => ErrorKind::field(format!("frames[{frame}].joints")),
            TopologyMismatch { joints, .. } => {
                ErrorKind::field(format!("topology ({})", joints.join(", ")))
            }
            Canceled => ErrorKind::Canceled,
            Core(c) => c.kind(),
            EmptyTarget
            | EmptySource
            | MissingFirstFrameJoints { .. }
            | Parse { .. }
            | LimitExceeded { .. }
            | TrackingLost { .. }
            | Json(_)
            | Image(_) => ErrorKind::invalid(),
        }
    }
}

/// Return `Err(Canceled)` once the caller canceled.
pub(crate) fn checkpoint(progress: &dyn vsynth_core::Progress) -> Result<(), SpritesError> {
    vsynth_core::progress::checkpoint(progress).map_err(SpritesError::from)
}
