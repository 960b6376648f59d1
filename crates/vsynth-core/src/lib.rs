//! vsynth-core: the building blocks shared by every vsynth pipeline.
//!
//! Frames are `image::RgbImage` (8-bit interleaved RGB). The crate provides
//! video I/O behind one random-access [`video::FrameSource`], the temporal
//! median background (thesis §2.3.1.1), image processing kernels, the shared
//! point tracker and geometry helpers, and the [`progress::Progress`] handle
//! through which long algorithms report progress and notice cancellation.
//! It knows nothing of HTTP, async runtimes or databases.

pub mod background;
pub mod classify;
pub mod draw;
pub mod error;
pub mod geometry;
pub mod homography;
pub mod imgproc;
pub mod lanes;
pub mod metrics;
pub mod mrf;
pub mod optim;
pub mod png;
pub mod poisson;
pub mod progress;
pub mod rng;
pub mod testing;
pub mod track;
pub mod video;

pub use classify::{Classify, ErrorKind};
pub use error::CoreError;
pub use progress::{NoProgress, Progress};

/// The frame type used throughout vsynth: 8-bit interleaved RGB.
pub type Frame = image::RgbImage;
