//! Augmented panoramic video (thesis ch. 4) on the procedural camera and
//! dynamic-background scenes.

pub mod bench;
pub mod bench_augment;
pub mod bench_segment;
pub mod register_bench;
