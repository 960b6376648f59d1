//! Decoded-frame cache for ffmpeg media (placeholder).

use std::path::Path;

use super::{FrameSource, MediaLimits, VideoInfo};
use crate::{CoreError, Frame};

pub(crate) struct CachedSource {
    info: VideoInfo,
}

impl FrameSource for CachedSource {
    fn info(&self) -> &VideoInfo {
        &self.info
    }
    fn frame(&mut self, index: u64) -> Result<Frame, CoreError> {
        Err(CoreError::FrameOutOfRange { index, count: 0 })
    }
}

pub(crate) fn open_cached(
    _path: &Path,
    _limits: &MediaLimits,
    _cache_dir: &Path,
) -> Result<CachedSource, CoreError> {
    Err(CoreError::FfmpegMissing)
}
