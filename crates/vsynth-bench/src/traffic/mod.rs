//! Traffic (thesis ch. 2) on procedural road clips with exact annotations.

pub mod bench;
pub mod checks_bench;
pub mod long_clip;
pub mod procedural;

pub use bench::bench_metrics;
