//! vsynth-pose: image-based pose synthesis (thesis §3.4, Vanaken).
