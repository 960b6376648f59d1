//! Non-linear least squares: Levenberg–Marquardt, dense and sparse (thesis §4.3.2.4).
//!
//! * [`levenberg_marquardt`] minimises `½‖r(x)‖²` for small dense problems
//!   ([`LeastSquares`]: residuals plus an analytic or forward-difference
//!   Jacobian), e.g. refining one homography on its inliers.
//! * [`sparse_levenberg_marquardt`] handles problems whose residuals come in
//!   small blocks that each touch a few parameter blocks ([`BlockProblem`]),
//!   such as the bundle adjustment of N homographies over grid points of
//!   overlapping frame pairs (thesis eqs. 4.10–4.11). The normal equations are
//!   assembled block-sparse and solved by conjugate gradients with a
//!   block-Jacobi preconditioner, so memory and time grow with the number of
//!   overlapping pairs, not with N².
//! * [`standardize`] is Hartley's data standardisation (centroid at the
//!   origin, mean distance √2) used to condition both.

mod dense;
mod sparse;
mod standardize;

pub use dense::{levenberg_marquardt, LeastSquares, LmParams, LmReport};
pub use sparse::{sparse_levenberg_marquardt, BlockProblem, ResidualBlock, SparseLmReport};
pub use standardize::{standardize, Standardization};
