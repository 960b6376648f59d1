//! vsynth-bench: the measured goals of the algorithm crates on procedural
//! scenes with exact ground truth (`vsynth-scenes`), one module per pipeline:
//!
//! - [`traffic`] — thesis ch. 2: analysis, proposals and synthesis on
//!   procedural road clips ([`traffic::procedural`], [`traffic::long_clip`])
//!   and the input checks ([`traffic::checks_bench`]).
//! - [`sprites`] — §3.3: tracking accuracy, matching quality and DP speed on
//!   the procedural puppet.
//! - [`pose`] — §3.4: MRF fusion against the averaging baseline on the
//!   wardrobe scene.
//! - [`panorama`] — ch. 4: registration, background, segmentation and
//!   augmentation on the camera scene.
//!
//! The server's `vsynth bench <suite>` and `vsynth demo` call these; the
//! algorithm crates only take `vsynth-scenes` as a dev-dependency.

#![forbid(unsafe_code)]

pub mod panorama;
pub mod pose;
pub mod sprites;
pub mod traffic;
