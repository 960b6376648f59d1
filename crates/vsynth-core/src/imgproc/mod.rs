//! Image processing kernels: float planes, filters, gradients, pyramids, resampling.
//!
//! [`Plane`] is the single-channel `f32` image every float kernel works on;
//! colour images are handled as three planes (see [`planes_from_rgb`]).

pub mod filter;
pub mod gradient;
mod plane;
pub mod pyramid;

pub use plane::{planes_from_rgb, rgb_from_planes, Plane};
