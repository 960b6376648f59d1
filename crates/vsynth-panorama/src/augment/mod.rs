//! Dynamic background, compositing and virtual camera (thesis §4.3.5–4.3.7).
