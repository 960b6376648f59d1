//! vsynth-pose: image-based pose synthesis (thesis §3.4, Vanaken).
//!
//! Given 2–8 photos of a person with their 21-joint skeletons
//! (`vsynth_skeleton::human21`) and a target skeleton, synthesise the
//! person in the target pose from 2D operations only:
//!
//! 1. [`segment`] — sprite cut-out by background plate, chroma key or mask;
//! 2. [`parts`] — body-part selection with the §3.3.2 skeleton cost (§3.4.1.1);
//! 3. [`mesh`] — edge-aware constrained Delaunay mesh (spade) on silhouette,
//!    bones and Sobel edges, refined by colour uniformity (§3.4.1.2);
//! 4. [`classify`] — confident / uncertain triangles (§3.4.1.3);
//! 5. [`warp`] + [`arap`] — placement by bone transforms and As-Rigid-As-Possible
//!    deformation with joints as handles (Igarashi et al. 2005);
//! 6. [`fusion`] — MRF patch fusion of the uncertain overlaps (§3.4.2,
//!    eqs. 3.4–3.8) with the shared BP solver `vsynth_core::mrf`, or the
//!    averaging baseline.
//!
//! Entry points for service adapters: [`synthesize_pose`] (inputs, topology,
//! target, optional background, [`PoseParams`] → [`PoseOutput`]) and, for the
//! `sprites.animate` fallback, [`synthesize_frame`] and [`fallback`] (which
//! target frames to synthesise, from which source frames). `vsynth_bench::pose`
//! measures quality against the procedural wardrobe scene and speed.

#![forbid(unsafe_code)]

pub mod arap;
pub mod classify;
mod error;
pub mod fallback;
pub mod fusion;
pub mod mesh;
pub mod metrics;
pub mod parts;
pub mod segment;
mod synth;
pub mod warp;

pub use error::PoseError;
pub use fusion::FusionMode;
pub use mesh::MeshParams;
pub use parts::{Part, PartChoice};
pub use segment::SpriteSource;
pub use synth::{
    synthesize_frame, synthesize_pose, PoseDebug, PoseInput, PoseOutput, PoseParams, PoseStats,
    MAX_INPUTS, MIN_INPUTS,
};

#[cfg(test)]
mod tests;
