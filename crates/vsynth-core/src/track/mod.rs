//! Point tracking shared by the sprites and panorama pipelines.
//!
//! [`lucas_kanade`] is a generic pyramidal Lucas–Kanade point tracker
//! (coarse-to-fine, iterative, sub-pixel, bilinear sampling) with failure
//! detection by eigenvalue, residual and forward–backward error. The sprites
//! pipeline (thesis §3.3.1) tracks skeleton joints with it; the panorama
//! pipeline tracks Shi–Tomasi corners.

pub mod corners;
#[cfg(target_arch = "x86_64")]
mod lk_avx2;
pub mod lucas_kanade;

pub use corners::{shi_tomasi, Corner, CornerParams};
pub use lucas_kanade::{track_points, LkParams, LkPyramid, PointStatus, TrackedPoint};
