//! vsynth-panorama: augmented panoramic video (thesis ch. 4, Vanaken).
//!
//! 1. [`register`] — frame-to-reference homographies (§4.3.2).
//! 2. [`background`] — mosaic of warped frames and the static background by a
//!    two-step patch MRF (§4.3.3).
//! 3. [`segment`] — foreground masks by the X84 rule and static/dynamic
//!    background labels (§4.3.4).
//! 4. [`augment`] — dynamic background (3D MRF), gradient-domain compositing
//!    and the virtual camera (§4.3.5–4.3.7).
//!
//! All entry points take a `&dyn vsynth_core::Progress` and return
//! [`PanoramaError`] on bad input; none panics.

pub mod augment;
pub mod background;
pub mod bench;
pub mod error;
pub mod register;
pub mod segment;

pub use error::PanoramaError;
