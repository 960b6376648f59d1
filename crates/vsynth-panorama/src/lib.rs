//! vsynth-panorama: augmented panoramic video (thesis ch. 4, Vanaken).
//!
//! 1. [`register`] — frame-to-reference homographies (§4.3.2).
//! 2. [`background`] — mosaic of warped frames ([`background::build_mosaic`],
//!    [`background::build_mosaic_from_source`]) and the static background by a
//!    two-step patch MRF ([`background::estimate_background`], §4.3.3).
//! 3. [`segment`] — foreground masks by the X84 rule and static/dynamic
//!    background labels ([`segment::segment`], §4.3.4).
//! 4. [`augment`] — dynamic background (3D MRF), flicker-free gradient-domain
//!    compositing ([`augment::augment_panorama`]) and the virtual camera
//!    ([`augment::augment`], §4.3.5–4.3.7); [`augment::pipeline::run_pipeline`]
//!    chains stages 2–4 for a `FrameSource` plus homographies.
//! 5. [`accuracy`] — registration error and foreground F1 against exact
//!    truth (the measured goals live in `vsynth-bench`).
//!
//! [`lens::RadialDistortion`]: optional radial lens distortion estimated by
//! the registration (`RegisterParams::radial_distortion`); homographies act
//! on undistorted pixels and the mosaic warp ([`background::MosaicParams::lens`])
//! undoes the lens for every later stage.
//!
//! All entry points take a `&dyn vsynth_core::Progress` and return
//! [`PanoramaError`] on bad input; none panics.

#![forbid(unsafe_code)]

pub mod accuracy;
pub mod augment;
pub mod background;
pub mod error;
pub mod lens;
pub mod register;
pub mod segment;

pub use error::PanoramaError;
