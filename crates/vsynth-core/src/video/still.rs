//! A single PNG or JPEG file as a one-frame video.

use std::fs::File;
use std::path::Path;

use super::image_check::{
    decode_checked, header_dimensions, max_encoded_bytes, prefix, read_bounded,
};
use super::{FrameSource, MediaLimits, VideoInfo};
use crate::{CoreError, Frame};

/// Frame rate reported for stills, which have none.
const STILL_FPS: f64 = 25.0;

/// One image, decoded lazily on the first `frame(0)` and kept.
pub(crate) struct StillSource {
    path: std::path::PathBuf,
    info: VideoInfo,
    frame: Option<Frame>,
}

impl StillSource {
    pub(crate) fn open(path: &Path, limits: &MediaLimits) -> Result<Self, CoreError> {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let (fmt, w, h) = header_dimensions(&name, |n| prefix(File::open(path)?, n), limits)?;
        Ok(Self {
            path: path.to_path_buf(),
            info: VideoInfo {
                width: w,
                height: h,
                frame_count: 1,
                fps: STILL_FPS,
                container: if fmt == image::ImageFormat::Png {
                    "png"
                } else {
                    "jpeg"
                }
                .into(),
                codec: None,
            },
            frame: None,
        })
    }
}

impl FrameSource for StillSource {
    fn info(&self) -> &VideoInfo {
        &self.info
    }

    fn frame(&mut self, index: u64) -> Result<Frame, CoreError> {
        if index != 0 {
            return Err(CoreError::FrameOutOfRange { index, count: 1 });
        }
        if let Some(f) = &self.frame {
            return Ok(f.clone());
        }
        let (w, h) = (self.info.width, self.info.height);
        let name = self.path.display().to_string();
        let bytes = read_bounded(&name, File::open(&self.path)?, max_encoded_bytes(w, h))?;
        let f = decode_checked(&name, &bytes, w, h)?;
        self.frame = Some(f.clone());
        Ok(f)
    }
}
