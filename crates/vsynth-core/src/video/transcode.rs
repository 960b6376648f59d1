//! Re-encoding with frame-rate and size changes (placeholder).

use std::path::Path;

use super::{FrameSource, MediaLimits, OutputFormat, TranscodeParams, VideoInfo};
use crate::{CoreError, Progress};

pub(crate) fn run(
    _src: &mut dyn FrameSource,
    _dst: &Path,
    _format: OutputFormat,
    _params: &TranscodeParams,
    _limits: &MediaLimits,
    _progress: &dyn Progress,
) -> Result<VideoInfo, CoreError> {
    Err(CoreError::Unsupported(
        "transcode is not implemented yet".into(),
    ))
}
