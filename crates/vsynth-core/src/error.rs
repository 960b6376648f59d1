//! The crate's one error type.

use std::time::Duration;

/// Errors from core algorithms and media I/O.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// A parameter or input is outside what the algorithm accepts.
    #[error("invalid `{field}`: expected {expected}, got {got}")]
    InvalidInput {
        field: String,
        expected: String,
        got: String,
    },
    /// The file is of a kind we cannot read.
    #[error("unsupported media: {0}")]
    Unsupported(String),
    /// The file claims to be a known format but is damaged or truncated.
    #[error("corrupt media: {0}")]
    Corrupt(String),
    /// A configured safety limit (dimensions, frames, bytes) was exceeded.
    #[error("{what} exceeds the limit: limit {limit}, got {got}")]
    LimitExceeded { what: String, limit: u64, got: u64 },
    /// ffmpeg is required for this container/codec but is not installed.
    #[error("ffmpeg is required for this media but was not found; install it (Debian: apt-get install ffmpeg) or upload Y4M, a ZIP/TAR of PNG/JPEG frames, or a single image")]
    FfmpegMissing,
    /// ffmpeg ran longer than the configured wall-clock timeout.
    #[error("ffmpeg timed out after {0:?}")]
    Timeout(Duration),
    /// The media decoded to zero frames.
    #[error("media has no frames")]
    NoFrames,
    /// A frame index past the end was requested.
    #[error("frame {index} is out of range (the video has {count} frames)")]
    FrameOutOfRange { index: u64, count: u64 },
    /// The caller canceled the work through its [`crate::Progress`] handle.
    #[error("canceled")]
    Canceled,
    #[error("i/o error: {0}")]
    Io(#[from] std::io::Error),
}

impl CoreError {
    /// Shorthand for [`CoreError::InvalidInput`].
    pub fn invalid(
        field: impl Into<String>,
        expected: impl Into<String>,
        got: impl ToString,
    ) -> Self {
        CoreError::InvalidInput {
            field: field.into(),
            expected: expected.into(),
            got: got.to_string(),
        }
    }
}
