//! Homographies: normalised DLT, RANSAC, refinement and warping (thesis
//! §4.2, §4.3.2.1).
//!
//! * [`fit_dlt`] — Hartley-normalised direct linear transform from 4 or more
//!   correspondences (the minimal 4-point case is used inside RANSAC).
//! * [`symmetric_transfer_error`] — `d(x', Hx)² + d(x, H⁻¹x')²`, the residual
//!   used for inlier classification and refinement.
//! * [`ransac`] — a generic RANSAC over any [`Estimator`] (minimal samples,
//!   adaptive iteration count, seeded RNG, least-squares re-fit on inliers);
//!   [`HomographyEstimator`] plugs homographies into it.
//! * [`refine_homography`] — Levenberg–Marquardt on the symmetric transfer
//!   error over the inliers (the "statistically optimal" step of §4.3.2.1;
//!   we use LM instead of Kanatani renormalisation).
//! * [`estimate_homography`] — the whole §4.3.2.1 chain: RANSAC, then
//!   alternate refinement and inlier re-classification until the inlier set is
//!   stable.
//! * [`warp_frame`] / [`warp_plane`] — resample an image into a given output
//!   canvas through a homography with bilinear sampling and a valid mask.
//! * [`frame_overlap`] — the share of one frame another sees.
//!
//! Points are `[x, y]` pixel coordinates (pixel centres at integers).
//! A homography `H` maps `x` to `π(H·[x, y, 1]ᵀ)`.

mod dlt;
mod estimate;
mod overlap;
mod ransac;
mod refine;
mod warp;

/// RANSAC's seeded generator is [`crate::rng::SplitMix64`].
pub use crate::rng::SplitMix64;
pub use dlt::{apply, fit_dlt, symmetric_transfer_error, transfer_error};
pub use estimate::{
    estimate_homography, Correspondence, HomographyEstimator, HomographyFit, HomographyModel,
    HomographyParams,
};
pub use overlap::frame_overlap;
pub use ransac::{ransac, Estimator, RansacParams, RansacResult};
pub use refine::refine_homography;
pub use warp::{warp_frame, warp_plane, Warped, WarpedPlane};
