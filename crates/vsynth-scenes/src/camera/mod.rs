//! A rotating/zooming pinhole camera over a textured world, with exact
//! homographies, foreground masks and the clean background — ground truth for
//! the panorama pipeline (thesis ch. 4, registration §4.3.2, background
//! §4.3.3, segmentation §4.3.4, dynamic background §4.3.5).
//!
//! # Model
//! The camera turns about its optical centre (pan about the vertical axis,
//! tilt, roll) and zooms (focal length). The world is painted on the sphere of
//! directions, so every frame is related to every other by a homography.
//! Frame `i` has intrinsics `K_i = [[f_i,0,cx],[0,f_i,cy],[0,0,1]]` with
//! `cx = (w-1)/2`, `cy = (h-1)/2` (pixel centres at integers, as in
//! `vsynth_core::imgproc::Plane::sample`) and a world-to-camera rotation
//! `R_i = R_z(roll) R_x(tilt) R_y(pan)`. A pixel `x_i` (homogeneous) of frame
//! `i` sees the world direction `d = R_iᵀ K_i⁻¹ x_i`.
//!
//! # Conventions (stable API)
//! * `homographies[i]` (= [`CameraWorld::homography`]) maps **frame-`i` pixel
//!   coordinates to reference-frame pixel coordinates**:
//!   `x_ref ~ H_i x_i` with `H_i = K_ref R_ref R_iᵀ K_i⁻¹`. The reference is
//!   frame [`CameraSceneParams::reference`] (0 by default), so
//!   `H_ref = I`. Frame `i` → frame `j` is `H_j⁻¹ H_i`
//!   ([`CameraWorld::homography_between`]).
//! * The **mosaic plane** is the reference frame's pixel plane translated by
//!   [`MosaicBackground::offset`]: mosaic pixel `(mx, my)` is reference pixel
//!   `(mx - offset[0], my - offset[1])`. So frame `i` → mosaic is
//!   `T(offset) H_i` ([`CameraWorld::mosaic_from_frame`]). The mosaic is
//!   `width × height` pixels and contains every frame's footprint.
//! * Masks are `vsynth_core::geometry::BinaryMask` (a pixel is set when its
//!   centre is covered).
//! * With `radial_k1 ≠ 0` or `radial_k2 ≠ 0` the frames are rendered through
//!   a radial lens: the homographies act on *undistorted* coordinates
//!   `x_u = c + (x_d - c)(1 + k1 r² + k2 r⁴)`, `r = |x_d - c| / (½·diagonal)`,
//!   where `x_d` is the pixel in the delivered frame and `c` the frame centre
//!   ([`CameraSceneParams::undistort`]). Masks are in delivered-frame pixels.
//!
//! # Content
//! The world is a seeded procedural texture with many corners (blocks with
//! windows over multi-octave value noise), precomputed once on the sphere of
//! directions (`(u, v) = f_ref·(d_x, d_y)/‖d‖`, so texture detail is never
//! finer than about one texel per frame pixel). Actors (textured figures:
//! an ellipse body and a head) walk across the world; actor 0 stands still
//! between 10 % and 80 % of the clip. Dynamic background: a water-like
//! animated pond and a turning wheel (their mosaic pixels are
//! [`CameraScene::dynamic_mask`]; they are *not* foreground). Optional: near
//! poles with parallax (they shift by up to `parallax_px` as the camera pans,
//! i.e. they violate the homographies), motion blur, sensor noise, lens
//! distortion.
//!
//! The path is a figure of eight in pan/tilt (`loops` laps) that returns to
//! the reference view at the middle and end of every lap, with slow roll and
//! zoom, so loops in the frame topology exist (§4.3.2.3).
//!
//! # API
//! * [`render()`]`(&CameraSceneParams) -> Result<CameraScene, CoreError>`: all
//!   frames and truth in memory (frames rendered in parallel).
//! * [`CameraWorld::new`] then [`CameraWorld::frame`], [`CameraWorld::fg_mask`],
//!   [`CameraWorld::background_frame`], … on demand; [`CameraWorld::source`]
//!   gives a `vsynth_core::video::FrameSource` that renders frames lazily (for
//!   long 720p clips that should not sit in memory).
//!
//! # Files
//! * `params.rs`: [`CameraSceneParams`], its bounds and the lens;
//! * `model.rs`: the camera path, texture, actors, dynamic elements and
//!   [`CameraWorld`] with its exact homographies;
//! * `render.rs`: frames, masks and mosaic truth, [`render()`] and
//!   [`CameraSource`].

mod model;
mod params;
mod render;

pub use model::{translation, CameraWorld};
pub use params::CameraSceneParams;
pub use render::{render, CameraScene, CameraSource, MosaicBackground};
