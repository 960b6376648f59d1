//! vsynth-sprites: articulated video sprites (thesis §3.3, Vanaken).
//!
//! Animate a filmed person by reordering its own frames so that it performs a
//! new motion given as a sequence of 2D skeletons:
//!
//! 1. [`skeleton`] — the 21-joint topology (§3.3.1, Figure 3.10), sequences and
//!    validation (the `vsynth-skeleton` crate, re-exported).
//! 2. [`import`] — BVH, CMU ASF/AMC, COCO-17 and OpenPose BODY_25 → skeleton sequences.
//! 3. [`track`] — semi-automatic joint tracking with pyramidal Lucas–Kanade (§3.3.1).
//! 4. [`matching`] — the skeleton matching cost (eqs. 3.1–3.3, `vsynth_skeleton::cost`), the dynamic
//!    program of Table 3.1 and the block refinement of §3.3.2.1.
//! 5. [`render`] — the animation by frame reordering, plots and sprite cut-out.
//!
//! `vsynth_bench::sprites` measures tracking accuracy, matching quality and DP speed.
//!
//! The default skeleton ([`skeleton::human21`], indices in [`skeleton::joints`]):
//!
//! ```text
//!                     4 head_top
//!                     |
//!                     3 head
//!                     |
//!   9 r_shoulder ---- 2 neck ---- 5 l_shoulder
//!   |                 |                     |
//!   10 r_elbow        1 spine               6 l_elbow
//!   |                 |                     |
//!   11 r_wrist        |                     7 l_wrist
//!   |                 |                     |
//!   12 r_hand         0 pelvis (root)       8 l_hand
//!                   /   \
//!         17 r_hip        13 l_hip
//!           |               |
//!        18 r_knee       14 l_knee
//!           |               |
//!        19 r_ankle      15 l_ankle
//!           |               |
//!        20 r_foot       16 l_foot
//! ```
//!
//! Entry points for service adapters: [`import::import`] (`skeleton.import`),
//! [`track::track`] (or [`track::resume()`] from a corrected frame) +
//! [`track::render_preview`] (`sprites.track`), and
//! [`matching::match_skeletons`] + [`matching::plot::plot_matching`] +
//! [`render::render_animation`] (`sprites.animate`).

mod error;
pub mod import;
pub mod matching;
pub mod render;
pub mod track;

/// The skeletons (topologies, sequences, `human21`) live in `vsynth-skeleton`.
pub use vsynth_skeleton as skeleton;

pub(crate) use error::checkpoint;
pub use error::SpritesError;
