//! Frame resampling (placeholder).
