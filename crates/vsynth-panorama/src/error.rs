//! The crate's one error type.

use vsynth_core::{Classify, CoreError, ErrorKind};

/// Errors from the panorama pipeline.
#[derive(Debug, thiserror::Error)]
pub enum PanoramaError {
    /// A parameter or input is outside what the algorithm accepts.
    #[error("invalid `{field}`: expected {expected}, got {got}")]
    InvalidInput {
        field: String,
        expected: String,
        got: String,
    },
    /// The pipeline needs more registered frames than it was given.
    #[error("too few registered frames: expected at least {expected}, got {got}")]
    TooFewFrames { expected: usize, got: usize },
    /// The virtual camera could not be placed so that no output pixel is empty.
    #[error("virtual camera: {0}")]
    Camera(String),
    /// A stored registration document is not one, is of a newer version, or
    /// does not fit the video it is used with.
    #[error("{0}")]
    Registration(String),
    /// The caller canceled the work.
    #[error("canceled")]
    Canceled,
    /// A core algorithm (video I/O, MRF, Poisson) failed.
    #[error(transparent)]
    Core(CoreError),
}

impl From<CoreError> for PanoramaError {
    fn from(e: CoreError) -> Self {
        match e {
            CoreError::Canceled => PanoramaError::Canceled,
            other => PanoramaError::Core(other),
        }
    }
}

impl Classify for PanoramaError {
    fn kind(&self) -> ErrorKind {
        match self {
            PanoramaError::InvalidInput { field, .. } => ErrorKind::field(field.clone()),
            PanoramaError::TooFewFrames { .. }
            | PanoramaError::Camera(_)
            | PanoramaError::Registration(_) => ErrorKind::invalid(),
            PanoramaError::Canceled => ErrorKind::Canceled,
            PanoramaError::Core(c) => c.kind(),
        }
    }
}

impl PanoramaError {
    /// Shorthand for [`PanoramaError::InvalidInput`].
    pub fn invalid(
        field: impl Into<String>,
        expected: impl Into<String>,
        got: impl ToString,
    ) -> Self {
        PanoramaError::InvalidInput {
            field: field.into(),
            expected: expected.into(),
            got: got.to_string(),
        }
    }
}
