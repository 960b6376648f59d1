//! Foreground segmentation (thesis §4.3.4).
