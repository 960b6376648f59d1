//! One classification of every vsynth crate error, so a caller (the job
//! service, the CLI) maps errors of any pipeline the same way: a bad input
//! naming its field, a missing tool, a cancellation, or an internal failure.
//!
//! Every algorithm crate's error type implements [`Classify`]; each crate has
//! one cancellation variant, `Canceled`, which classifies as
//! [`ErrorKind::Canceled`].

/// What kind of failure an error is, as far as a caller must know.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ErrorKind {
    /// The input or a parameter is unusable; retrying will not help. `field`
    /// is the path of the offending field relative to the entry point's
    /// params (`options.step`, `frames[3].joints[2]`), when there is one.
    Invalid { field: Option<String> },
    /// A required external tool (ffmpeg) is missing.
    Dependency,
    /// The caller canceled the work through its [`crate::Progress`] handle.
    Canceled,
    /// An unexpected failure (I/O, a numerical breakdown that is a bug).
    Internal,
}

impl ErrorKind {
    /// [`ErrorKind::Invalid`] naming `field`.
    pub fn field(field: impl Into<String>) -> Self {
        ErrorKind::Invalid {
            field: Some(field.into()),
        }
    }

    /// [`ErrorKind::Invalid`] without a field.
    pub fn invalid() -> Self {
        ErrorKind::Invalid { field: None }
    }
}

/// Implemented by every vsynth crate error.
pub trait Classify: std::error::Error {
    /// How a caller should treat this error.
    fn kind(&self) -> ErrorKind;
}

impl Classify for crate::CoreError {
    fn kind(&self) -> ErrorKind {
        use crate::CoreError::*;
        match self {
            InvalidInput { field, .. } => ErrorKind::field(field.clone()),
            FfmpegMissing => ErrorKind::Dependency,
            Canceled => ErrorKind::Canceled,
            Io(_) => ErrorKind::Internal,
            Unsupported(_)
            | Corrupt(_)
            | LimitExceeded { .. }
            | Timeout(_)
            | NoFrames
            | FrameOutOfRange { .. } => ErrorKind::invalid(),
        }
    }
}

impl Classify for crate::mrf::MrfError {
    fn kind(&self) -> ErrorKind {
        use crate::mrf::MrfError::*;
        match self {
            Canceled => ErrorKind::Canceled,
            InvalidParam { field, .. } => ErrorKind::field(*field),
            NoLabels { .. }
            | InvalidEdge { .. }
            | InvalidLabel { .. }
            | LabelCount { .. }
            | NanPotential { .. } => ErrorKind::invalid(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::CoreError;

    #[test]
    fn core_errors_classify_as_the_job_service_has_always_mapped_them() {
        assert_eq!(
            CoreError::invalid("step", "≥ 1", 0).kind(),
            ErrorKind::field("step")
        );
        assert_eq!(CoreError::Canceled.kind(), ErrorKind::Canceled);
        assert_eq!(CoreError::FfmpegMissing.kind(), ErrorKind::Dependency);
        assert_eq!(CoreError::NoFrames.kind(), ErrorKind::invalid());
        assert_eq!(
            CoreError::Io(std::io::Error::other("disk")).kind(),
            ErrorKind::Internal
        );
        assert_eq!(crate::mrf::MrfError::Canceled.kind(), ErrorKind::Canceled);
    }
}
