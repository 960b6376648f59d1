//! H.264 MP4 writer through ffmpeg (placeholder).

use std::path::Path;

use super::{FrameSink, MediaLimits};
use crate::{CoreError, Frame};

pub(crate) struct Mp4Writer;

impl Mp4Writer {
    pub(crate) fn create(
        _path: &Path,
        _w: u32,
        _h: u32,
        _fps: f64,
        _limits: &MediaLimits,
    ) -> Result<Self, CoreError> {
        Err(CoreError::FfmpegMissing)
    }
}

impl FrameSink for Mp4Writer {
    fn push(&mut self, _frame: &Frame) -> Result<(), CoreError> {
        Err(CoreError::FfmpegMissing)
    }
    fn finish(self: Box<Self>) -> Result<(), CoreError> {
        Err(CoreError::FfmpegMissing)
    }
}
