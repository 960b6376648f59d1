//! Procedural scenes with exact ground truth for tests, benches and `vsynth demo`.

#![forbid(unsafe_code)]

pub mod camera;
pub mod dynamic_bg;
pub mod dynamic_pan;
pub mod fast_pan;
pub mod puppet;
pub mod shapes;
pub mod traffic;
pub mod wardrobe;
