//! Static background estimation (thesis §2.3.1.1): the per-pixel temporal median.

use serde::{Deserialize, Serialize};

use crate::video::FrameSource;
use crate::{CoreError, Frame, Progress};

/// Parameters of [`temporal_median`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MedianParams {
    /// Use every `step`-th frame (1 = all frames).
    pub step: u64,
    /// Use at most this many frames (after subsampling); None = all.
    pub max_frames: Option<u64>,
    /// Upper bound on the memory the estimator may hold, in bytes.
    pub memory_budget_bytes: u64,
}

impl Default for MedianParams {
    fn default() -> Self {
        Self {
            step: 1,
            max_frames: None,
            memory_budget_bytes: 1 << 30,
        }
    }
}

/// Exact per-pixel, per-channel temporal median of the selected frames
/// (the lower median for an even count), streaming frames from `src`.
pub fn temporal_median(
    src: &mut dyn FrameSource,
    params: &MedianParams,
    progress: &dyn Progress,
) -> Result<Frame, CoreError> {
    let _ = (src, params, progress);
    todo!()
}
