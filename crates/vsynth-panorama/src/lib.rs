//! vsynth-panorama: augmented panoramic video (thesis ch. 4, Vanaken).
//!
//! 1. [`register`] — frame-to-reference homographies (§4.3.2).
//! 2. [`background`] — static background by a two-step patch MRF (§4.3.3).
//! 3. [`segment`] — foreground masks by the X84 rule (§4.3.4).
//! 4. [`augment`] — dynamic background, gradient-domain compositing and the virtual camera (§4.3.5–4.3.7).

pub mod augment;
pub mod background;
pub mod register;
pub mod segment;
