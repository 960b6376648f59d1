//! Image processing kernels: float planes, gradients, pyramids, resampling
//! ([`sample_rgb`], [`sample_rgb_grid`]). The blurs live with their one user, `vsynth-traffic`'s `blur`.
//!
//! [`Plane`] is the single-channel `f32` image every float kernel works on;
//! colour images are handled as three planes (see [`planes_from_rgb`]).

pub mod gradient;
mod plane;
pub mod pyramid;
mod sample;

pub use plane::{planes_from_rgb, rgb_from_planes, Plane};
pub use sample::{sample_rgb, sample_rgb_grid};
