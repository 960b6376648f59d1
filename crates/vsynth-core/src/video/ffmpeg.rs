//! ffmpeg/ffprobe subprocesses (placeholder).

use std::path::Path;

use super::{MediaLimits, VideoInfo};
use crate::CoreError;

pub(crate) fn available(_limits: &MediaLimits) -> bool {
    false
}

pub(crate) fn probe(_path: &Path, _limits: &MediaLimits) -> Result<VideoInfo, CoreError> {
    Err(CoreError::FfmpegMissing)
}
