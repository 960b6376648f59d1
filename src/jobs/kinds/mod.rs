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

use super::{InputKind, InputSpec, JobKind};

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
