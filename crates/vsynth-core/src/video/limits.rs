//! Checks of untrusted sizes and counts against [`MediaLimits`].

use super::MediaLimits;
use crate::CoreError;

/// Reject frame sizes beyond the configured maximum (or zero).
pub(crate) fn check_size(width: u32, height: u32, limits: &MediaLimits) -> Result<(), CoreError> {
    if width == 0 || height == 0 {
        return Err(CoreError::Corrupt(format!(
            "frame size {width}x{height} is empty"
        )));
    }
    if width > limits.max_width {
        return Err(CoreError::LimitExceeded {
            what: "frame width".into(),
            limit: limits.max_width.into(),
            got: width.into(),
        });
    }
    if height > limits.max_height {
        return Err(CoreError::LimitExceeded {
            what: "frame height".into(),
            limit: limits.max_height.into(),
            got: height.into(),
        });
    }
    Ok(())
}

/// Reject frame counts beyond the configured maximum.
pub(crate) fn check_frames(count: u64, limits: &MediaLimits) -> Result<(), CoreError> {
    if count > limits.max_frames {
        return Err(CoreError::LimitExceeded {
            what: "frame count".into(),
            limit: limits.max_frames,
            got: count,
        });
    }
    Ok(())
}

/// Bytes of one RGB8 frame, with overflow reported as a limit error.
pub(crate) fn rgb_frame_bytes(width: u32, height: u32) -> Result<u64, CoreError> {
    u64::from(width)
        .checked_mul(u64::from(height))
        .and_then(|p| p.checked_mul(3))
        .ok_or_else(|| CoreError::LimitExceeded {
            what: "frame size in bytes".into(),
            limit: u64::MAX,
            got: u64::MAX,
        })
}

/// Convert a u64 byte count to usize for allocation.
pub(crate) fn to_usize(n: u64, what: &str) -> Result<usize, CoreError> {
    usize::try_from(n).map_err(|_| CoreError::LimitExceeded {
        what: what.into(),
        limit: usize::MAX as u64,
        got: n,
    })
}
