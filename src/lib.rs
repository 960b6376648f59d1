//! vsynth service library.
