//! The built-in job kinds.

mod background;
mod media;
pub mod panorama;
mod pose;
mod sprites;
pub mod traffic;
mod typed;

pub use typed::TypedKind;

use std::sync::Arc;

use vsynth_core::background::MedianParams;
use vsynth_core::progress::SubProgress;
use vsynth_core::video::checks::{self, InputCheckParams};
use vsynth_core::video::FrameSource;

use super::{InputKind, InputSpec, JobContext, JobFailure, JobKind};

/// The input checks of a static-camera pipeline as job warnings: scene cuts, a
/// moving camera and (given the median's settings) too few frames for the median.
pub(crate) fn warn_static_camera(
    ctx: &JobContext,
    src: &mut dyn FrameSource,
    median: Option<&MedianParams>,
) -> Result<(), JobFailure> {
    let p = InputCheckParams::default();
    // The checks run before the work: their progress stays at 0 %.
    let quiet = SubProgress::new(ctx.progress, 0.0, 0.0);
    for w in checks::static_camera_warnings(src, &p, &quiet)? {
        ctx.progress.warn(&w);
    }
    if let Some(m) = median {
        if let Some(w) = checks::median_frames_warning(src.info().frame_count, m, &p) {
            ctx.progress.warn(&w);
        }
    }
    Ok(())
}

/// The input check of a pipeline that needs camera motion, as a job warning.
pub(crate) fn warn_no_camera_motion(
    ctx: &JobContext,
    src: &mut dyn FrameSource,
) -> Result<(), JobFailure> {
    let quiet = SubProgress::new(ctx.progress, 0.0, 0.0);
    if let Some(w) = checks::moving_camera_warning(src, &InputCheckParams::default(), &quiet)? {
        ctx.progress.warn(&w);
    }
    Ok(())
}

/// The required `video` input most kinds take.
pub(crate) const VIDEO: InputSpec = InputSpec {
    name: "video",
    kind: InputKind::Video,
    required: true,
};

/// Inputs of a kind that takes only a video.
pub(crate) const VIDEO_ONLY: &[InputSpec] = &[VIDEO];

pub fn all() -> Vec<Arc<dyn JobKind>> {
    vec![
        Arc::new(media::Probe),
        Arc::new(media::Transcode),
        Arc::new(background::Median),
        Arc::new(sprites::Import),
        Arc::new(sprites::Track),
        Arc::new(sprites::Animate),
        Arc::new(pose::Synthesize),
        Arc::new(panorama::Register),
        Arc::new(panorama::Background),
        Arc::new(panorama::Segment),
        Arc::new(panorama::Augment),
        Arc::new(traffic::Propose),
        Arc::new(traffic::Analyze),
        Arc::new(traffic::Synthesize),
    ]
}
