//! The crate's error type.

use vsynth_core::mrf::MrfError;
use vsynth_core::{Classify, CoreError, ErrorKind};

/// Errors from pose synthesis; input errors name the offending input by index.
#[derive(Debug, thiserror::Error)]
pub enum PoseError {
    /// Fewer input images than the method needs (or more than it accepts).
    #[error("`inputs`: expected {expected} images, got {got}")]
    InputCount { expected: String, got: usize },
    /// An input image came without a skeleton.
    #[error("input {input} has no skeleton")]
    MissingSkeleton { input: usize },
    /// An input's mask, plate or skeleton does not fit its image.
    #[error("input {input}: `{field}` expected {expected}, got {got}")]
    InputMismatch {
        input: usize,
        field: &'static str,
        expected: String,
        got: String,
    },
    /// Segmentation left no foreground pixels in an input.
    #[error("input {input}: the sprite is empty after segmentation ({method})")]
    EmptySprite { input: usize, method: &'static str },
    /// A parameter or the target skeleton is invalid.
    #[error("invalid `{field}`: expected {expected}, got {got}")]
    InvalidInput {
        field: String,
        expected: String,
        got: String,
    },
    /// The ARAP linear system could not be factorised (degenerate mesh).
    #[error("ARAP deformation failed for input {input}: {reason}")]
    Arap { input: usize, reason: String },
    /// The fusion MRF failed (its cancellation is [`PoseError::Canceled`]).
    #[error("fusion MRF: {0}")]
    Mrf(MrfError),
    /// The caller canceled the work.
    #[error("canceled")]
    Canceled,
    /// A core algorithm failed.
    #[error(transparent)]
    Core(CoreError),
}

impl From<CoreError> for PoseError {
    fn from(e: CoreError) -> Self {
        match e {
            CoreError::Canceled => PoseError::Canceled,
            other => PoseError::Core(other),
        }
    }
}

impl From<MrfError> for PoseError {
    fn from(e: MrfError) -> Self {
        match e {
            MrfError::Canceled => PoseError::Canceled,
            other => PoseError::Mrf(other),
        }
    }
}

impl PoseError {
    pub(crate) fn invalid(
        field: impl Into<String>,
        expected: impl Into<String>,
        got: impl ToString,
    ) -> Self {
        PoseError::InvalidInput {
            field: field.into(),
            expected: expected.into(),
            got: got.to_string(),
        }
    }
}

impl Classify for PoseError {
    /// Errors about one input (its count, mask, plate or sprite) name no
    /// params field: the caller knows what it calls its inputs.
    fn kind(&self) -> ErrorKind {
        use PoseError::*;
        match self {
            MissingSkeleton { input } => ErrorKind::field(format!("skeletons[{input}]")),
            InvalidInput { field, .. } => ErrorKind::field(field.clone()),
            InputCount { .. } | InputMismatch { .. } | EmptySprite { .. } => ErrorKind::invalid(),
            Arap { .. } | Mrf(_) => ErrorKind::Internal,
            Canceled => ErrorKind::Canceled,
            Core(c) => c.kind(),
        }
    }
}

/// Return `Err(PoseError::Canceled)` when the caller asked to stop.
pub(crate) fn checkpoint(progress: &dyn vsynth_core::Progress) -> Result<(), PoseError> {
    vsynth_core::progress::checkpoint(progress).map_err(PoseError::from)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_canceled_core_or_mrf_step_is_the_one_canceled_variant() {
        for e in [
            PoseError::from(CoreError::Canceled),
            PoseError::from(MrfError::Canceled),
        ] {
            assert!(matches!(e, PoseError::Canceled), "{e}");
            assert_eq!(e.kind(), ErrorKind::Canceled);
        }
        let other = PoseError::from(MrfError::NoLabels { node: 3 });
        assert!(matches!(other, PoseError::Mrf(_)), "{other}");
        assert_eq!(other.kind(), ErrorKind::Internal);
    }
}
