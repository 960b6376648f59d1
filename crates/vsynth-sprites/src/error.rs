//! The crate's one error type.

use vsynth_core::{Classify, CoreError, ErrorKind};
use vsynth_skeleton::SkeletonError;

/// Errors from importers, tracking and matching. Errors about a skeleton
/// (its topology, its frames' joints, a skeleton document) are
/// [`SpritesError::Skeleton`], classified as `vsynth-skeleton` classifies
/// them.
#[derive(Debug, thiserror::Error)]
pub enum SpritesError {
    /// A parameter of this crate's entry points, or an imported file's
    /// content, is outside what the algorithm accepts.
    #[error("invalid `{field}`: expected {expected}, got {got}")]
    InvalidInput {
        field: String,
        expected: String,
        got: String,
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
    /// A safety limit of an importer or of matching was exceeded.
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
    /// A skeleton (topology, sequence, frame or cost weights) is invalid.
    #[error(transparent)]
    Skeleton(#[from] SkeletonError),
    /// A keypoint document is not JSON.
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

impl Classify for SpritesError {
    fn kind(&self) -> ErrorKind {
        use SpritesError::*;
        match self {
            InvalidInput { field, .. } => ErrorKind::field(field.clone()),
            Canceled => ErrorKind::Canceled,
            Core(c) => c.kind(),
            Skeleton(s) => s.kind(),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_skeleton_error_keeps_its_message_and_its_field_inside_a_sprites_error() {
        let cases = [
            (
                SkeletonError::invalid("cost.max_ratio", "a positive number", 0),
                Some("cost.max_ratio".to_string()),
            ),
            (
                SkeletonError::BadJoint {
                    frame: 2,
                    joint: 4,
                    name: "head_top".into(),
                    expected: "a point inside the frame".into(),
                    got: "[-1, 0]".into(),
                },
                Some("frames[2].joints[4]".to_string()),
            ),
            (
                SkeletonError::JointCount {
                    frame: 1,
                    expected: 21,
                    got: 20,
                },
                Some("frames[1].joints".to_string()),
            ),
            (
                SkeletonError::TopologyMismatch {
                    details: "joint 3".into(),
                    joints: vec!["head".into(), "skull".into()],
                },
                Some("topology (head, skull)".to_string()),
            ),
            (
                SkeletonError::LimitExceeded {
                    what: "frames".into(),
                    limit: 1,
                    got: 2,
                },
                None,
            ),
        ];
        for (e, field) in cases {
            let message = e.to_string();
            let wrapped = SpritesError::from(e);
            assert_eq!(wrapped.to_string(), message);
            assert_eq!(wrapped.kind(), ErrorKind::Invalid { field });
        }
    }

    #[test]
    fn a_core_cancellation_is_the_one_canceled_variant() {
        assert!(matches!(
            SpritesError::from(CoreError::Canceled),
            SpritesError::Canceled
        ));
        assert_eq!(SpritesError::Canceled.kind(), ErrorKind::Canceled);
    }
}
