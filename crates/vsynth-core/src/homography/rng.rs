//! RANSAC's seeded generator lives in [`crate::rng`]; re-exported here.

pub use crate::rng::SplitMix64;
