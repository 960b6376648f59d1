//! Static background estimation (thesis §2.3.1.1): the per-pixel temporal median.
//!
//! The median is exact (the lower median for an even count). The image is
//! processed in horizontal bands: for each band the rows of every selected
//! frame are gathered (via [`crate::video::FrameSource::frame_rows`]), then
//! each run of 256 pixel-channels is solved in parallel by a branchless
//! bitwise radix selection (see [`select`]) that the compiler vectorises.
//!
//! Band height: when the source reads partial frames cheaply (memory,
//! Y4M, procedural scenes) bands are thin (about
//! 16 MiB for all frames), so memory stays small and hot in cache; other
//! sources (PNG/JPEG archives, which decode whole frames) use the tallest
//! band the memory budget allows, which is the whole image, read once,
//! whenever all selected frames fit. Decoded video (MP4 and friends, which
//! [`crate::video::FrameSource::sequential_reads_preferred`]) is read in one
//! pass: when the selected frames do not all fit the budget, as many as fit
//! are taken, spread evenly over the clip (about 170 frames of 1080p per GiB;
//! clips that fit, such as 1 700 frames of 320×240, use every frame). 200 frames of 1080p take about 1 s on
//! two cores (`examples/median_bench.rs`).

use serde::{Deserialize, Serialize};

use crate::video::FrameSource;
use crate::{CoreError, Frame, Progress};

mod bands;
mod select;

/// Parameters of [`temporal_median`].
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MedianParams {
    /// Use every `step`-th frame (default 1 = all frames; at most 100 000).
    #[cfg_attr(feature = "schema", schema(minimum = 1, maximum = 100000))]
    pub step: u64,
    /// Use at most this many frames (after subsampling); None = all (default).
    #[cfg_attr(feature = "schema", schema(minimum = 1))]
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

/// Largest frame step of [`MedianParams`].
pub const MAX_MEDIAN_STEP: u64 = 100_000;

impl MedianParams {
    /// The bounds of the settings (`step` in 1..=[`MAX_MEDIAN_STEP`],
    /// `max_frames` ≥ 1), checked by [`temporal_median`] and by callers at
    /// submission: the only check of them.
    pub fn validate(&self) -> Result<(), CoreError> {
        if !(1..=MAX_MEDIAN_STEP).contains(&self.step) {
            return Err(CoreError::invalid(
                "step",
                format!("1..={MAX_MEDIAN_STEP}"),
                self.step,
            ));
        }
        if self.max_frames == Some(0) {
            return Err(CoreError::invalid("max_frames", "at least 1 (or none)", 0));
        }
        Ok(())
    }
}

/// Exact per-pixel, per-channel temporal median of the selected frames
/// (the lower median for an even count), streaming frames from `src`.
pub fn temporal_median(
    src: &mut dyn FrameSource,
    params: &MedianParams,
    progress: &dyn Progress,
) -> Result<Frame, CoreError> {
    bands::temporal_median(src, params, progress)
}
