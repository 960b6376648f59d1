//! vsynth-sprites: articulated video sprites (thesis §3.3, Vanaken).
//!
//! Animate a filmed person by reordering its own frames so that it performs a
//! new motion given as a sequence of 2D skeletons:
//!
//! 1. [`skeleton`] — the 21-joint topology (§3.3.1, Figure 3.10), sequences and validation.
//! 2. [`import`] — BVH, CMU ASF/AMC, COCO-17 and OpenPose BODY_25 → skeleton sequences.
//! 3. [`track`] — semi-automatic joint tracking with pyramidal Lucas–Kanade (§3.3.1).
//! 4. [`matching`] — the skeleton matching cost (eqs. 3.1–3.3), the dynamic
//!    program of Table 3.1 and the block refinement of §3.3.2.1.
//! 5. [`render`] — the animation by frame reordering, plots and sprite cut-out.
//!
//! [`bench_metrics`] measures tracking accuracy, matching quality and DP speed.

pub mod bench;
mod error;
pub mod import;
pub mod matching;
pub mod render;
pub mod skeleton;
pub mod track;

pub use bench::bench_metrics;
pub(crate) use error::checkpoint;
pub use error::SpritesError;
