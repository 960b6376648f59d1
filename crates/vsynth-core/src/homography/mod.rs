//! Homographies: normalised DLT, RANSAC, refinement (thesis §4.2, §4.3.2.1).
