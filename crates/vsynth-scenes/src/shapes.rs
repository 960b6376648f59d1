//! A static camera over a textured background with moving shapes: the
//! clean background is known exactly, so background estimators can be scored.
