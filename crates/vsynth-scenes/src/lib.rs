//! Procedural scenes with exact ground truth for tests, benches and `vsynth demo`.

pub mod camera;
pub mod puppet;
pub mod shapes;
pub mod traffic;
pub mod wardrobe;
