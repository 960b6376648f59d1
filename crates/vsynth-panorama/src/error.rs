//! The crate's one error type.

use vsynth_core::CoreError;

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
    /// A core algorithm (video I/O, MRF, Poisson, cancellation) failed.
    #[error(transparent)]
    Core(#[from] CoreError),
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
