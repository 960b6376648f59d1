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
//! * [`render`]`(&CameraSceneParams) -> Result<CameraScene, CoreError>`: all
//!   frames and truth in memory (frames rendered in parallel).
//! * [`CameraWorld::new`] then [`CameraWorld::frame`], [`CameraWorld::fg_mask`],
//!   [`CameraWorld::background_frame`], … on demand; [`CameraWorld::source`]
//!   gives a `vsynth_core::video::FrameSource` that renders frames lazily (for
//!   long 720p clips that should not sit in memory).

use std::sync::Arc;

use nalgebra::{Matrix3, Rotation3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vsynth_core::geometry::BinaryMask;
use vsynth_core::video::{FrameSource, VideoInfo};
use vsynth_core::{CoreError, Frame};

/// Parameters of the camera scene. All angles are in degrees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraSceneParams {
    /// Frame width in pixels (16..=4096).
    pub width: u32,
    /// Frame height in pixels (16..=4096).
    pub height: u32,
    /// Number of frames (≥ 1).
    pub frames: usize,
    /// Frames per second (reported by the source; also sets animation speed).
    pub fps: f64,
    /// Seed of the texture, actors and noise.
    pub seed: u64,
    /// Reference frame index (its homography is the identity).
    pub reference: usize,
    /// Reference focal length as a multiple of the width (0.9 ≈ 58° field of view).
    pub focal_factor: f64,
    /// Pan amplitude (degrees, ≤ 40).
    pub pan_deg: f64,
    /// Tilt amplitude (degrees, ≤ 20).
    pub tilt_deg: f64,
    /// Roll amplitude (degrees, ≤ 10).
    pub roll_deg: f64,
    /// Relative zoom amplitude: the focal length varies in `f_ref·[1, 1+zoom]` (0..=1).
    pub zoom: f64,
    /// Number of figure-of-eight laps of the path over the clip (≥ 0; 0 = static camera).
    pub loops: f64,
    /// Number of actors (0..=16); actor 0 stands still for most of the clip.
    pub actors: usize,
    /// Add the animated pond and turning wheel (dynamic background).
    pub dynamic: bool,
    /// Near poles shift by up to this many pixels as the camera pans (0 = no poles, no parallax).
    pub parallax_px: f64,
    /// Shutter as a fraction of the frame interval (0 = no motion blur, ≤ 1).
    pub motion_blur: f64,
    /// Standard deviation of additive sensor noise in 8-bit levels (0..=50).
    pub noise_sigma: f64,
    /// Radial distortion coefficient of r² (see the module docs; |k1| ≤ 0.3).
    pub radial_k1: f64,
    /// Radial distortion coefficient of r⁴ (see the module docs; |k2| ≤ 0.3).
    pub radial_k2: f64,
}

impl Default for CameraSceneParams {
    fn default() -> Self {
        Self {
            width: 640,
            height: 360,
            frames: 300,
            fps: 25.0,
            seed: 1,
            reference: 0,
            focal_factor: 0.9,
            pan_deg: 25.0,
            tilt_deg: 6.0,
            roll_deg: 2.0,
            zoom: 0.15,
            loops: 1.0,
            actors: 4,
            dynamic: true,
            parallax_px: 0.0,
            motion_blur: 0.0,
            noise_sigma: 1.5,
            radial_k1: 0.0,
            radial_k2: 0.0,
        }
    }
}

impl CameraSceneParams {
    /// Check every field; the error names the offending one.
    pub fn validate(&self) -> Result<(), CoreError> {
        if !(16..=4096).contains(&self.width) {
            return Err(CoreError::invalid("width", "16..=4096", self.width));
        }
        if !(16..=4096).contains(&self.height) {
            return Err(CoreError::invalid("height", "16..=4096", self.height));
        }
        if self.frames == 0 || self.frames > 100_000 {
            return Err(CoreError::invalid("frames", "1..=100000", self.frames));
        }
        if self.reference >= self.frames {
            return Err(CoreError::invalid(
                "reference",
                format!("0..{}", self.frames),
                self.reference,
            ));
        }
        let ranges: [(&str, f64, f64, f64); 12] = [
            ("fps", self.fps, 1e-3, 1000.0),
            ("focal_factor", self.focal_factor, 0.2, 10.0),
            ("pan_deg", self.pan_deg, 0.0, 40.0),
            ("tilt_deg", self.tilt_deg, 0.0, 20.0),
            ("roll_deg", self.roll_deg, 0.0, 10.0),
            ("zoom", self.zoom, 0.0, 1.0),
            ("loops", self.loops, 0.0, 100.0),
            ("parallax_px", self.parallax_px, 0.0, 200.0),
            ("motion_blur", self.motion_blur, 0.0, 1.0),
            ("noise_sigma", self.noise_sigma, 0.0, 50.0),
            ("radial_k1", self.radial_k1, -0.3, 0.3),
            ("radial_k2", self.radial_k2, -0.3, 0.3),
        ];
        for (name, v, lo, hi) in ranges {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(CoreError::invalid(name, format!("{lo}..={hi}"), v));
            }
        }
        if self.actors > 16 {
            return Err(CoreError::invalid("actors", "0..=16", self.actors));
        }
        // The lens must map the frame one-to-one: r(1 + k1 r² + k2 r⁴) increasing up to the corners.
        let monotone = (0..=20).all(|k| {
            let r2 = (k as f64 / 20.0).powi(2);
            1.0 + 3.0 * self.radial_k1 * r2 + 5.0 * self.radial_k2 * r2 * r2 > 0.2
        });
        if !monotone {
            return Err(CoreError::invalid(
                "radial_k2",
                "a lens that is one-to-one over the frame (1 + 3·k1·r² + 5·k2·r⁴ > 0.2 for r ≤ 1)",
                format!("k1 = {}, k2 = {}", self.radial_k1, self.radial_k2),
            ));
        }
        // The whole footprint must stay in front of the reference camera.
        let half_fov = (0.5 * self.width as f64 / (self.focal_factor * self.width as f64))
            .atan()
            .to_degrees();
        let half_fov_y = (0.5 * self.height as f64 / (self.focal_factor * self.width as f64))
            .atan()
            .to_degrees();
        if self.pan_deg + half_fov > 75.0 || self.tilt_deg + half_fov_y > 75.0 {
            return Err(CoreError::invalid(
                "pan_deg",
                "pan/tilt amplitude + half field of view ≤ 75°",
                format!(
                    "{:.1}° / {:.1}°",
                    self.pan_deg + half_fov,
                    self.tilt_deg + half_fov_y
                ),
            ));
        }
        Ok(())
    }
}

impl CameraSceneParams {
    /// Delivered (distorted) frame pixel → undistorted pixel, on which the
    /// homographies act: `c + (x_d − c)(1 + k1 r² + k2 r⁴)` with `c` the frame
    /// centre and `r = |x_d − c| / (½·diagonal)` (the identity without a lens).
    pub fn undistort(&self, p: [f64; 2]) -> [f64; 2] {
        if self.radial_k1 == 0.0 && self.radial_k2 == 0.0 {
            return p;
        }
        let (w, h) = (self.width as f64, self.height as f64);
        let c = [(w - 1.0) / 2.0, (h - 1.0) / 2.0];
        let half_diag = 0.5 * (w * w + h * h).sqrt();
        let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
        let r2 = (dx * dx + dy * dy) / (half_diag * half_diag);
        let s = 1.0 + self.radial_k1 * r2 + self.radial_k2 * r2 * r2;
        [c[0] + dx * s, c[1] + dy * s]
    }
}

/// The clean static background in the mosaic plane.
#[derive(Debug, Clone)]
pub struct MosaicBackground {
    /// Mosaic-plane RGB (black outside `valid`).
    pub image: Frame,
    /// Mosaic pixels seen by at least one frame (centre inside a footprint).
    pub valid: BinaryMask,
    /// Mosaic pixel = reference pixel + `offset` (both coordinates ≥ 0).
    pub offset: [f64; 2],
    pub width: u32,
    pub height: u32,
}

/// Everything [`render`] produces.
#[derive(Debug, Clone)]
pub struct CameraScene {
    pub params: CameraSceneParams,
    /// The rendered frames (with actors, dynamic elements, noise, blur, distortion).
    pub frames: Vec<Frame>,
    /// Frame-`i` pixel → reference pixel (see the module docs).
    pub homographies: Vec<Matrix3<f64>>,
    /// Intrinsics `K_i` per frame.
    pub intrinsics: Vec<Matrix3<f64>>,
    /// World-to-camera rotations `R_i` per frame.
    pub rotations: Vec<Rotation3<f64>>,
    /// Per-frame foreground (actor) masks in frame coordinates.
    pub fg_masks: Vec<BinaryMask>,
    /// The clean static background in the mosaic plane (pond and wheel at time 0,
    /// poles at their reference-frame position).
    pub background: MosaicBackground,
    /// Mosaic pixels belonging to dynamic background (pond, wheel) or to the
    /// parallax poles' sweep.
    pub dynamic_mask: BinaryMask,
}

impl CameraScene {
    /// Frame `i` → mosaic pixel coordinates: `T(offset) H_i`.
    pub fn mosaic_from_frame(&self, i: usize) -> Matrix3<f64> {
        translation(self.background.offset) * self.homographies[i]
    }
}

/// Render every frame and all ground truth (frames in parallel).
pub fn render(params: &CameraSceneParams) -> Result<CameraScene, CoreError> {
    let world = CameraWorld::new(params)?;
    let n = params.frames;
    let rendered: Vec<(Frame, BinaryMask)> = (0..n)
        .into_par_iter()
        .map(|i| world.render_frame(i, true))
        .collect();
    let (frames, fg_masks) = rendered.into_iter().unzip();
    Ok(CameraScene {
        params: params.clone(),
        frames,
        homographies: world.homographies.clone(),
        intrinsics: world.cams.iter().map(|c| c.k).collect(),
        rotations: world.cams.iter().map(|c| c.r).collect(),
        fg_masks,
        background: world.background.clone(),
        dynamic_mask: world.dynamic_mask.clone(),
    })
}

/// `[[1,0,tx],[0,1,ty],[0,0,1]]`.
pub fn translation(t: [f64; 2]) -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, t[0], 0.0, 1.0, t[1], 0.0, 0.0, 1.0)
}

#[derive(Debug, Clone, Copy)]
struct Cam {
    k: Matrix3<f64>,
    r: Rotation3<f64>,
    /// Pan phase in -1..1 (drives the parallax of the near poles).
    pan_phase: f64,
}

#[derive(Debug, Clone)]
struct Actor {
    start: [f64; 2],
    /// Texels per frame.
    velocity: [f64; 2],
    radii: [f64; 2],
    colors: [[f32; 3]; 2],
    /// Frame range during which the actor stands still.
    still: Option<(f64, f64)>,
}

impl Actor {
    fn position(&self, t: f64) -> [f64; 2] {
        let moving = match self.still {
            Some((s, e)) => t - (t.min(e) - t.min(s)),
            None => t,
        };
        [
            self.start[0] + self.velocity[0] * moving,
            self.start[1] + self.velocity[1] * moving,
        ]
    }

    /// Colour if (u, v) is on the actor at position `p`.
    fn shade(&self, p: [f64; 2], u: f64, v: f64) -> Option<[f32; 3]> {
        let (dx, dy) = (u - p[0], v - p[1]);
        let [rx, ry] = self.radii;
        let body = (dx / rx).powi(2) + (dy / ry).powi(2) <= 1.0;
        let hr = 0.8 * rx;
        let hy = dy + ry + 0.7 * hr;
        let head = dx * dx + hy * hy <= hr * hr;
        if !(body || head) {
            return None;
        }
        if head {
            return Some([0.85, 0.68, 0.55]);
        }
        // Stripes and a side shade make the figure trackable.
        let stripe = ((dy / (ry / 3.0)).floor() as i64).rem_euclid(2) as usize;
        let shade = 0.75 + 0.25 * (dx / rx) as f32;
        let c = self.colors[stripe];
        Some([c[0] * shade, c[1] * shade, c[2] * shade])
    }

    fn bounds(&self, p: [f64; 2]) -> [f64; 4] {
        let [rx, ry] = self.radii;
        [p[0] - rx, p[1] - ry - 2.5 * rx, p[0] + rx, p[1] + ry]
    }
}

/// The world texture sampled in angular texel coordinates.
#[derive(Debug, Clone)]
struct Texture {
    u0: f64,
    v0: f64,
    w: usize,
    h: usize,
    data: Vec<[f32; 3]>,
}

impl Texture {
    fn sample(&self, u: f64, v: f64) -> [f32; 3] {
        let x = (u - self.u0).clamp(0.0, (self.w - 1) as f64);
        let y = (v - self.v0).clamp(0.0, (self.h - 1) as f64);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.w - 1), (y0 + 1).min(self.h - 1));
        let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        let a = self.data[y0 * self.w + x0];
        let b = self.data[y0 * self.w + x1];
        let c = self.data[y1 * self.w + x0];
        let d = self.data[y1 * self.w + x1];
        let mut out = [0.0; 3];
        for k in 0..3 {
            out[k] =
                (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy) + (c[k] * (1.0 - fx) + d[k] * fx) * fy;
        }
        out
    }
}

/// The scene, ready to render any frame on demand.
#[derive(Debug, Clone)]
pub struct CameraWorld {
    params: CameraSceneParams,
    f_ref: f64,
    cams: Vec<Cam>,
    homographies: Vec<Matrix3<f64>>,
    texture: Texture,
    actors: Vec<Actor>,
    /// Pond ellipse (centre, radii) and wheel (centre, radius), in texels.
    pond: ([f64; 2], [f64; 2]),
    wheel: ([f64; 2], f64),
    /// Pole u positions and half width.
    poles: Vec<f64>,
    pole_half_width: f64,
    background: MosaicBackground,
    dynamic_mask: BinaryMask,
}

impl CameraWorld {
    /// Build the path, texture, actors and the mosaic-plane truth.
    pub fn new(params: &CameraSceneParams) -> Result<Self, CoreError> {
        params.validate()?;
        let p = params;
        let (w, h) = (p.width as f64, p.height as f64);
        let f_ref = p.focal_factor * w;
        let n = p.frames;
        let cams: Vec<Cam> = (0..n).map(|i| camera_at(p, f_ref, i as f64)).collect();
        let rref = cams[p.reference];
        let homographies: Vec<Matrix3<f64>> = cams
            .iter()
            .map(|c| frame_to_reference(&rref, c))
            .collect::<Result<_, _>>()?;

        // Extent of the world seen by any frame, in texel (angular) coordinates
        // (corners through the lens: with k > 0 they reach further out).
        let corners = [
            [0.0, 0.0],
            [w - 1.0, 0.0],
            [0.0, h - 1.0],
            [w - 1.0, h - 1.0],
        ]
        .map(|c| p.undistort(c));
        let (mut umin, mut vmin, mut umax, mut vmax) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for c in &cams {
            let m = c.r.transpose() * c.k.try_inverse().unwrap_or_else(Matrix3::identity);
            for q in corners {
                let d = m * Vector3::new(q[0], q[1], 1.0);
                let (u, v) = angular(&d, f_ref);
                umin = umin.min(u);
                umax = umax.max(u);
                vmin = vmin.min(v);
                vmax = vmax.max(v);
            }
        }
        let margin = 8.0;
        let (u0, v0) = ((umin - margin).floor(), (vmin - margin).floor());
        let tw = ((umax + margin).ceil() - u0) as usize + 1;
        let th = ((vmax + margin).ceil() - v0) as usize + 1;
        if tw * th > 64 << 20 {
            return Err(CoreError::LimitExceeded {
                what: "world texture pixels".into(),
                limit: 64 << 20,
                got: (tw * th) as u64,
            });
        }
        let seed = (p.seed as u32) ^ ((p.seed >> 32) as u32).wrapping_mul(0x9e37_79b9);
        let cell = (h / 9.0).max(8.0);
        let mut data = vec![[0.0f32; 3]; tw * th];
        data.par_chunks_mut(tw).enumerate().for_each(|(y, row)| {
            for (x, px) in row.iter_mut().enumerate() {
                *px = world_texel(u0 + x as f64, v0 + y as f64, cell, seed);
            }
        });
        let texture = Texture {
            u0,
            v0,
            w: tw,
            h: th,
            data,
        };

        let actors = make_actors(p, f_ref, [umin, vmin, umax, vmax], seed);
        let pan_span = f_ref * p.pan_deg.to_radians();
        let pond = ([-0.6 * pan_span - 0.1 * w, 0.28 * h], [0.16 * w, 0.07 * h]);
        let wheel = ([0.6 * pan_span + 0.15 * w, -0.18 * h], 0.1 * h);
        let poles = if p.parallax_px > 0.0 {
            let mut v = Vec::new();
            let step = 0.45 * w;
            let mut u = (umin / step).floor() * step + 0.21 * w;
            while u < umax {
                v.push(u);
                u += step;
            }
            v
        } else {
            Vec::new()
        };

        let mut world = Self {
            params: p.clone(),
            f_ref,
            cams,
            homographies,
            texture,
            actors,
            pond,
            wheel,
            poles,
            pole_half_width: (0.012 * w).max(2.0),
            background: MosaicBackground {
                image: Frame::new(1, 1),
                valid: BinaryMask::new(1, 1, false),
                offset: [0.0, 0.0],
                width: 1,
                height: 1,
            },
            dynamic_mask: BinaryMask::new(1, 1, false),
        };
        world.build_mosaic_truth()?;
        Ok(world)
    }

    pub fn params(&self) -> &CameraSceneParams {
        &self.params
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.params.frames
    }

    pub fn is_empty(&self) -> bool {
        self.params.frames == 0
    }

    /// All frame → reference homographies.
    pub fn homographies(&self) -> &[Matrix3<f64>] {
        &self.homographies
    }

    /// Frame `i` → reference pixel coordinates (identity for the reference).
    pub fn homography(&self, i: usize) -> Option<Matrix3<f64>> {
        self.homographies.get(i).copied()
    }

    /// Frame `i` → frame `j`: `H_j⁻¹ H_i`.
    pub fn homography_between(&self, i: usize, j: usize) -> Option<Matrix3<f64>> {
        let hj = self.homographies.get(j)?.try_inverse()?;
        Some(hj * self.homographies.get(i)?)
    }

    /// Frame `i` → mosaic pixel coordinates: `T(offset) H_i`.
    pub fn mosaic_from_frame(&self, i: usize) -> Option<Matrix3<f64>> {
        Some(translation(self.background.offset) * self.homography(i)?)
    }

    /// Intrinsics `K_i`.
    pub fn intrinsics(&self, i: usize) -> Option<Matrix3<f64>> {
        self.cams.get(i).map(|c| c.k)
    }

    /// The clean static background in the mosaic plane.
    pub fn background(&self) -> &MosaicBackground {
        &self.background
    }

    /// Mosaic pixels of dynamic background.
    pub fn dynamic_mask(&self) -> &BinaryMask {
        &self.dynamic_mask
    }

    /// Rendered frame `i` (rows in parallel).
    pub fn frame(&self, i: usize) -> Result<Frame, CoreError> {
        self.check_index(i)?;
        Ok(self.render_frame(i, true).0)
    }

    /// Every frame, rendered in parallel.
    pub fn frames(&self) -> Vec<Frame> {
        (0..self.len())
            .into_par_iter()
            .map(|i| self.render_frame(i, true).0)
            .collect()
    }

    /// Foreground (actor) mask of frame `i`.
    pub fn fg_mask(&self, i: usize) -> Result<BinaryMask, CoreError> {
        self.check_index(i)?;
        Ok(self.render_frame(i, true).1)
    }

    /// Frame `i` and its foreground mask together (one render).
    pub fn frame_and_mask(&self, i: usize) -> Result<(Frame, BinaryMask), CoreError> {
        self.check_index(i)?;
        Ok(self.render_frame(i, true))
    }

    /// Frame `i` without actors and without noise (dynamic elements at time
    /// `i`, same lens and blur): the per-frame clean background.
    pub fn background_frame(&self, i: usize) -> Result<Frame, CoreError> {
        self.check_index(i)?;
        Ok(self.render_frame(i, false).0)
    }

    /// A lazily rendering [`FrameSource`] over this world.
    pub fn source(self: &Arc<Self>) -> CameraSource {
        CameraSource {
            world: Arc::clone(self),
            info: VideoInfo {
                width: self.params.width,
                height: self.params.height,
                frame_count: self.params.frames as u64,
                fps: self.params.fps,
                container: "camera-scene".into(),
                codec: None,
            },
        }
    }

    fn check_index(&self, i: usize) -> Result<(), CoreError> {
        if i >= self.params.frames {
            return Err(CoreError::FrameOutOfRange {
                index: i as u64,
                count: self.params.frames as u64,
            });
        }
        Ok(())
    }

    /// Colour of world direction `d` at (fractional) frame time `t`, and
    /// whether an actor covers it. `pan_phase` drives the pole parallax.
    fn shade(
        &self,
        d: &Vector3<f64>,
        t: f64,
        pan_phase: f64,
        with_actors: bool,
        actor_pos: &[[f64; 2]],
    ) -> ([f32; 3], bool) {
        let (u, v) = angular(d, self.f_ref);
        let mut c = self.texture.sample(u, v);
        if self.params.dynamic {
            if let Some(wc) = self.dynamic_shade(u, v, t) {
                c = wc;
            }
        }
        if !self.poles.is_empty() {
            let shift = self.params.parallax_px * pan_phase;
            for &pu in &self.poles {
                let dx = u - (pu + shift);
                if dx.abs() <= self.pole_half_width && v > -0.5 * self.params.height as f64 {
                    let g = 0.25 + 0.1 * (dx / self.pole_half_width) as f32;
                    c = [g, g * 0.9, g * 0.7];
                }
            }
        }
        let mut fg = false;
        if with_actors {
            for (a, &p) in self.actors.iter().zip(actor_pos) {
                let b = a.bounds(p);
                if u >= b[0] && u <= b[2] && v >= b[1] && v <= b[3] {
                    if let Some(ac) = a.shade(p, u, v) {
                        c = ac;
                        fg = true;
                    }
                }
            }
        }
        (c, fg)
    }

    /// Pond ripples and the wheel's spokes at time `t` (frames), when (u, v) is on them.
    fn dynamic_shade(&self, u: f64, v: f64, t: f64) -> Option<[f32; 3]> {
        let secs = t / self.params.fps;
        let ([pu, pv], [rx, ry]) = self.pond;
        if ((u - pu) / rx).powi(2) + ((v - pv) / ry).powi(2) <= 1.0 {
            let a = (0.11 * u + 0.05 * v + 3.1 * secs).sin()
                + 0.7 * (0.07 * u - 0.13 * v - 2.3 * secs).sin()
                + 0.4 * (0.23 * u + 0.19 * v + 5.0 * secs).sin();
            let s = 0.5 + 0.2 * a as f32 / 2.1;
            return Some([0.15 * s + 0.05, 0.35 * s + 0.1, 0.55 * s + 0.25]);
        }
        let ([wu, wv], r) = self.wheel;
        let (dx, dy) = (u - wu, v - wv);
        let rr = (dx * dx + dy * dy).sqrt();
        if rr <= r {
            if rr > 0.88 * r || rr < 0.12 * r {
                return Some([0.3, 0.2, 0.1]);
            }
            let ang = dy.atan2(dx) - 1.3 * secs;
            let spoke = (ang * 4.0).sin().abs() > 0.93;
            return Some(if spoke {
                [0.35, 0.22, 0.1]
            } else {
                [0.85, 0.8, 0.6]
            });
        }
        None
    }

    fn is_dynamic(&self, u: f64, v: f64) -> bool {
        let ([pu, pv], [rx, ry]) = self.pond;
        let ([wu, wv], r) = self.wheel;
        let dynamic = self.params.dynamic
            && (((u - pu) / rx).powi(2) + ((v - pv) / ry).powi(2) <= 1.0
                || (u - wu).powi(2) + (v - wv).powi(2) <= r * r);
        let pole = self.poles.iter().any(|&p| {
            (u - p).abs() <= self.pole_half_width + self.params.parallax_px
                && v > -0.5 * self.params.height as f64
        });
        dynamic || pole
    }

    /// Render frame `i`; returns it and the actor mask.
    fn render_frame(&self, i: usize, full: bool) -> (Frame, BinaryMask) {
        let p = &self.params;
        let (w, h) = (p.width as usize, p.height as usize);
        let times: Vec<f64> = if p.motion_blur > 0.0 {
            (0..4)
                .map(|k| i as f64 + p.motion_blur * (k as f64 / 3.0 - 0.5))
                .collect()
        } else {
            vec![i as f64]
        };
        let cams: Vec<Cam> = times.iter().map(|&t| camera_at(p, self.f_ref, t)).collect();
        let mats: Vec<Matrix3<f64>> = cams
            .iter()
            .map(|c| c.r.transpose() * c.k.try_inverse().unwrap_or_else(Matrix3::identity))
            .collect();
        let actor_pos: Vec<Vec<[f64; 2]>> = times
            .iter()
            .map(|&t| self.actors.iter().map(|a| a.position(t)).collect())
            .collect();
        let sigma = if full { p.noise_sigma as f32 } else { 0.0 };
        let seed = (p.seed as u32).wrapping_mul(0x27d4_eb2f) ^ (i as u32).wrapping_mul(0x1656_67b1);
        let mut buf = vec![0u8; w * h * 3];
        let mut mask = vec![false; w * h];
        buf.par_chunks_mut(w * 3)
            .zip(mask.par_chunks_mut(w))
            .enumerate()
            .for_each(|(y, (row, mrow))| {
                for x in 0..w {
                    let [xu, yu] = p.undistort([x as f64, y as f64]);
                    let q = Vector3::new(xu, yu, 1.0);
                    let mut acc = [0.0f32; 3];
                    let mut fg = false;
                    for (k, (m, c)) in mats.iter().zip(&cams).enumerate() {
                        let d = m * q;
                        let (col, f) = self.shade(&d, times[k], c.pan_phase, full, &actor_pos[k]);
                        for ch in 0..3 {
                            acc[ch] += col[ch];
                        }
                        // The mask is taken at the frame's central instant.
                        if k == times.len() / 2 || times.len() == 1 {
                            fg = f;
                        }
                    }
                    let inv = 1.0 / times.len() as f32;
                    for ch in 0..3 {
                        let mut val = acc[ch] * inv * 255.0;
                        if sigma > 0.0 {
                            val += sigma * gauss(hash3(x as u32, y as u32, ch as u32 ^ seed));
                        }
                        row[x * 3 + ch] = val.round().clamp(0.0, 255.0) as u8;
                    }
                    mrow[x] = fg;
                }
            });
        let frame = Frame::from_raw(w as u32, h as u32, buf)
            .unwrap_or_else(|| Frame::new(w as u32, h as u32));
        (
            frame,
            BinaryMask {
                width: w,
                height: h,
                data: mask,
            },
        )
    }

    /// Mosaic bounds, valid mask (frame footprints), clean background and dynamic mask.
    fn build_mosaic_truth(&mut self) -> Result<(), CoreError> {
        let p = &self.params;
        let (w, h) = (p.width as f64, p.height as f64);
        // With a lens the footprint's sides are slightly curved; the quad of the
        // undistorted corners stands in for it.
        let corners = [
            [0.0, 0.0],
            [w - 1.0, 0.0],
            [w - 1.0, h - 1.0],
            [0.0, h - 1.0],
        ]
        .map(|c| p.undistort(c));
        let quads: Vec<[[f64; 2]; 4]> = self
            .homographies
            .iter()
            .map(|hm| corners.map(|c| apply(hm, c)))
            .collect();
        let (mut xmin, mut ymin, mut xmax, mut ymax) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for q in &quads {
            for c in q {
                xmin = xmin.min(c[0]);
                ymin = ymin.min(c[1]);
                xmax = xmax.max(c[0]);
                ymax = ymax.max(c[1]);
            }
        }
        let offset = [-xmin.floor(), -ymin.floor()];
        let mw = (xmax.ceil() + offset[0]) as usize + 1;
        let mh = (ymax.ceil() + offset[1]) as usize + 1;
        if mw * mh > 64 << 20 {
            return Err(CoreError::LimitExceeded {
                what: "mosaic pixels".into(),
                limit: 64 << 20,
                got: (mw * mh) as u64,
            });
        }
        // Footprints: scanline-fill each convex quad.
        let mut valid = vec![false; mw * mh];
        for q in &quads {
            let q: Vec<[f64; 2]> = q
                .iter()
                .map(|c| [c[0] + offset[0], c[1] + offset[1]])
                .collect();
            let y0 = q
                .iter()
                .map(|c| c[1])
                .fold(f64::MAX, f64::min)
                .ceil()
                .max(0.0) as usize;
            let y1 = q
                .iter()
                .map(|c| c[1])
                .fold(f64::MIN, f64::max)
                .floor()
                .min((mh - 1) as f64) as usize;
            for y in y0..=y1 {
                let yf = y as f64;
                let (mut lo, mut hi) = (f64::MAX, f64::MIN);
                for e in 0..4 {
                    let (a, b) = (q[e], q[(e + 1) % 4]);
                    if (a[1] <= yf && b[1] >= yf) || (b[1] <= yf && a[1] >= yf) {
                        let x = if (b[1] - a[1]).abs() < 1e-12 {
                            lo = lo.min(a[0].min(b[0]));
                            a[0].max(b[0])
                        } else {
                            a[0] + (yf - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
                        };
                        lo = lo.min(x);
                        hi = hi.max(x);
                    }
                }
                if hi < lo {
                    continue;
                }
                let xa = lo.ceil().max(0.0) as usize;
                let xb = hi.floor().min((mw - 1) as f64);
                if xb < 0.0 {
                    continue;
                }
                for x in xa..=xb as usize {
                    valid[y * mw + x] = true;
                }
            }
        }
        let rref = self.cams[p.reference];
        let m = rref.r.transpose() * rref.k.try_inverse().unwrap_or_else(Matrix3::identity);
        let mut img = vec![0u8; mw * mh * 3];
        let mut dynamic = vec![false; mw * mh];
        img.par_chunks_mut(mw * 3)
            .zip(dynamic.par_chunks_mut(mw))
            .enumerate()
            .for_each(|(y, (row, drow))| {
                for x in 0..mw {
                    if !valid[y * mw + x] {
                        continue;
                    }
                    let d = m * Vector3::new(x as f64 - offset[0], y as f64 - offset[1], 1.0);
                    let (c, _) = self.shade(&d, 0.0, rref.pan_phase, false, &[]);
                    for ch in 0..3 {
                        row[x * 3 + ch] = (c[ch] * 255.0).round().clamp(0.0, 255.0) as u8;
                    }
                    let (u, v) = angular(&d, self.f_ref);
                    drow[x] = self.is_dynamic(u, v);
                }
            });
        self.background = MosaicBackground {
            image: Frame::from_raw(mw as u32, mh as u32, img)
                .ok_or_else(|| CoreError::Corrupt("mosaic buffer size".into()))?,
            valid: BinaryMask {
                width: mw,
                height: mh,
                data: valid,
            },
            offset,
            width: mw as u32,
            height: mh as u32,
        };
        self.dynamic_mask = BinaryMask {
            width: mw,
            height: mh,
            data: dynamic,
        };
        Ok(())
    }
}

/// A [`FrameSource`] rendering a [`CameraWorld`]'s frames on demand.
pub struct CameraSource {
    world: Arc<CameraWorld>,
    info: VideoInfo,
}

impl FrameSource for CameraSource {
    fn info(&self) -> &VideoInfo {
        &self.info
    }
    fn frame(&mut self, index: u64) -> Result<Frame, CoreError> {
        self.world.frame(index as usize)
    }
}

/// Camera at fractional frame time `t`.
fn camera_at(p: &CameraSceneParams, f_ref: f64, t: f64) -> Cam {
    let n = p.frames.max(2) as f64 - 1.0;
    let s = std::f64::consts::TAU * p.loops * t / n;
    let pan = p.pan_deg.to_radians() * s.sin();
    let tilt = p.tilt_deg.to_radians() * (2.0 * s).sin();
    let roll = p.roll_deg.to_radians() * (0.5 * s).sin();
    let f = f_ref * (1.0 + p.zoom * (0.5 - 0.5 * (2.0 * s).cos()));
    let (cx, cy) = ((p.width as f64 - 1.0) / 2.0, (p.height as f64 - 1.0) / 2.0);
    let k = Matrix3::new(f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0);
    let r = Rotation3::from_axis_angle(&Vector3::z_axis(), roll)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), tilt)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), pan);
    Cam {
        k,
        r,
        pan_phase: s.sin(),
    }
}

/// `H = K_ref R_ref R_iᵀ K_i⁻¹`, normalised so `H[(2,2)] = 1`.
fn frame_to_reference(rref: &Cam, c: &Cam) -> Result<Matrix3<f64>, CoreError> {
    let kinv =
        c.k.try_inverse()
            .ok_or_else(|| CoreError::invalid("focal length", "a positive number", c.k[(0, 0)]))?;
    let hm = rref.k * rref.r.matrix() * c.r.matrix().transpose() * kinv;
    let s = hm[(2, 2)];
    if s.abs() < 1e-12 {
        return Err(CoreError::invalid(
            "camera path",
            "frames facing the reference",
            "a frame at 90°",
        ));
    }
    Ok(hm / s)
}

/// Apply a homography to a point.
fn apply(hm: &Matrix3<f64>, p: [f64; 2]) -> [f64; 2] {
    let v = hm * Vector3::new(p[0], p[1], 1.0);
    [v.x / v.z, v.y / v.z]
}

/// Texel coordinates of a world direction (`u` right, `v` down): `f_ref`
/// times the unit direction's x and y.
/// (Cheaper than azimuth/elevation and injective on the front hemisphere.)
fn angular(d: &Vector3<f64>, f_ref: f64) -> (f64, f64) {
    let s = f_ref / d.norm();
    (s * d.x, s * d.y)
}

fn make_actors(p: &CameraSceneParams, f_ref: f64, ext: [f64; 4], seed: u32) -> Vec<Actor> {
    let h = p.height as f64;
    let n = p.frames as f64;
    let palette = [
        [[0.8, 0.15, 0.1], [0.95, 0.85, 0.2]],
        [[0.1, 0.3, 0.8], [0.9, 0.9, 0.9]],
        [[0.1, 0.6, 0.2], [0.1, 0.1, 0.1]],
        [[0.6, 0.1, 0.6], [0.95, 0.6, 0.2]],
    ];
    let span = ext[2] - ext[0];
    (0..p.actors)
        .map(|k| {
            let r = |j: u32| unit(hash3(k as u32, j, seed ^ 0xac70));
            let colors = palette[k % palette.len()];
            let radii = [0.028 * h * (0.9 + 0.2 * r(0) as f64), 0.075 * h];
            if k == 0 {
                // Stands near the reference view's centre for most of the clip.
                let still = (0.1 * n, 0.8 * n);
                let speed = 0.25 * f_ref / n.max(1.0) * 3.0;
                let stand = [0.1 * p.width as f64, 0.18 * h];
                return Actor {
                    start: [stand[0] - speed * still.0, stand[1]],
                    velocity: [speed, 0.0],
                    radii,
                    colors,
                    still: Some(still),
                };
            }
            let dir = if k % 2 == 0 { 1.0 } else { -1.0 };
            let v = 0.1 * h + 0.25 * h * r(1) as f64;
            let speed = span / n.max(1.0) * (0.6 + 0.5 * r(2) as f64);
            let u_start = if dir > 0.0 {
                ext[0] - 0.2 * span * r(3) as f64
            } else {
                ext[2] + 0.2 * span * r(3) as f64
            };
            Actor {
                start: [u_start, v],
                velocity: [dir * speed, 0.0],
                radii,
                colors,
                still: None,
            }
        })
        .collect()
}

/// The static world colour at texel (u, v): blocks with windows over value noise.
fn world_texel(u: f64, v: f64, cell: f64, seed: u32) -> [f32; 3] {
    let n = 0.55 * value_noise(u / 150.0, v / 150.0, seed)
        + 0.3 * value_noise(u / 40.0, v / 40.0, seed ^ 0x51)
        + 0.15 * value_noise(u / 9.0, v / 9.0, seed ^ 0x77);
    let mut c = [
        0.35 + 0.35 * n,
        0.4 + 0.3 * n,
        0.3 + 0.25 * value_noise(u / 90.0, v / 90.0, seed ^ 0x33),
    ];
    // Rows of cells shifted by a hashed amount avoid an exactly periodic grid.
    let row = (v / cell).floor();
    let shift = unit(hash3(row as i64 as u32, 7, seed)) as f64 * cell;
    let col = ((u + shift) / cell).floor();
    let (fu, fv) = ((u + shift) / cell - col, v / cell - row);
    let (ci, ri) = (col as i64 as u32, row as i64 as u32);
    let hc = |j: u32| unit(hash3(ci ^ 0x9e37, ri ^ (j << 20), seed)) as f64;
    if hc(0) < 0.78 {
        let (x0, x1) = (0.08 + 0.2 * hc(1), 0.7 + 0.25 * hc(2));
        let (y0, y1) = (0.1 + 0.25 * hc(3), 0.75 + 0.2 * hc(4));
        let aa = 0.6 / cell;
        let inside = edge(fu - x0, aa) * edge(x1 - fu, aa) * edge(fv - y0, aa) * edge(y1 - fv, aa);
        let base = [0.2 + 0.7 * hc(5), 0.2 + 0.6 * hc(6), 0.2 + 0.6 * hc(7)];
        // Windows: a small grid of dark/lit squares inside the block.
        let (nx, ny) = (2.0 + (hc(8) * 3.0).floor(), 2.0 + (hc(9) * 3.0).floor());
        let wx = (fu - x0) / (x1 - x0) * nx;
        let wy = (fv - y0) / (y1 - y0) * ny;
        let (gx, gy) = (wx - wx.floor(), wy - wy.floor());
        let (wax, way) = (aa * nx / (x1 - x0), aa * ny / (y1 - y0));
        let win = edge(gx - 0.25, wax)
            * edge(0.75 - gx, wax)
            * edge(gy - 0.25, way)
            * edge(0.75 - gy, way);
        let lit = unit(hash3(
            wx.floor() as i64 as u32 ^ ci,
            (wy.floor() as i64 as u32) ^ (ri << 8),
            seed ^ 0x5a,
        ));
        let wc = if lit > 0.5 {
            [0.95, 0.9, 0.6]
        } else {
            [0.08, 0.08, 0.12]
        };
        for k in 0..3 {
            let bc = base[k] * (1.0 - win) + wc[k] * win;
            c[k] = c[k] * (1.0 - inside as f32) + bc as f32 * inside as f32;
        }
    }
    c
}

/// Anti-aliased step: 0 for `d ≤ -aa`, 1 for `d ≥ aa`.
fn edge(d: f64, aa: f64) -> f64 {
    ((d + aa) / (2.0 * aa)).clamp(0.0, 1.0)
}

fn value_noise(x: f64, y: f64, seed: u32) -> f32 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let (ix, iy) = (x0 as i64 as u32, y0 as i64 as u32);
    let g = |a: u32, b: u32| unit(hash3(a, b, seed));
    let top = g(ix, iy) * (1.0 - sx) + g(ix.wrapping_add(1), iy) * sx;
    let bot =
        g(ix, iy.wrapping_add(1)) * (1.0 - sx) + g(ix.wrapping_add(1), iy.wrapping_add(1)) * sx;
    top * (1.0 - sy) + bot * sy
}

fn hash3(a: u32, b: u32, c: u32) -> u32 {
    let mut h =
        a.wrapping_mul(0x8da6_b343) ^ b.wrapping_mul(0xd816_3841) ^ c.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297a_2d39);
    h ^= h >> 15;
    h
}

fn unit(h: u32) -> f32 {
    (h >> 8) as f32 / 16_777_216.0
}

/// Approximately standard normal from a hash (sum of four uniforms).
fn gauss(h: u32) -> f32 {
    let a = unit(h)
        + unit(h.rotate_left(8) ^ 0x5bd1_e995)
        + unit(h.rotate_left(16).wrapping_mul(0x9e37_79b9))
        + unit(h.rotate_left(24) ^ 0x85eb_ca6b);
    (a - 2.0) * 1.732
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> CameraSceneParams {
        CameraSceneParams {
            width: 160,
            height: 96,
            frames: 24,
            noise_sigma: 0.0,
            ..CameraSceneParams::default()
        }
    }

    #[test]
    fn the_reference_homography_is_the_identity_and_others_match_the_pixels() {
        let scene = render(&small()).unwrap();
        assert!((scene.homographies[0] - Matrix3::identity()).norm() < 1e-12);
        // Mapping frame 5 onto frame 0 with the truth homography reproduces its pixels
        // where both show static background.
        let h = scene.homographies[0].try_inverse().unwrap() * scene.homographies[5];
        let (f0, f5) = (&scene.frames[0], &scene.frames[5]);
        let (mut err, mut n) = (0.0f64, 0);
        for y in (10..86).step_by(3) {
            for x in (10..150).step_by(3) {
                let q = apply(&h, [x as f64, y as f64]);
                let (qx, qy) = (q[0].round(), q[1].round());
                if qx < 0.0 || qy < 0.0 || qx > 159.0 || qy > 95.0 {
                    continue;
                }
                if scene.fg_masks[5].get(x, y) || scene.fg_masks[0].get(qx as usize, qy as usize) {
                    continue;
                }
                // Nearest-pixel comparison: allow the sub-pixel offset with a gradient-tolerant threshold.
                let a = f5.get_pixel(x as u32, y as u32);
                let b = f0.get_pixel(qx as u32, qy as u32);
                err += (a[1] as f64 - b[1] as f64).abs();
                n += 1;
            }
        }
        assert!(n > 200, "{n}");
        assert!(err / (n as f64) < 20.0, "mean abs diff {}", err / n as f64);
    }

    #[test]
    fn a_noiseless_frame_without_actors_equals_the_mosaic_background_warped_into_it() {
        let mut p = small();
        p.dynamic = false;
        p.actors = 0;
        let world = CameraWorld::new(&p).unwrap();
        let f = world.frame(7).unwrap();
        let bg = world.background();
        let m = world.mosaic_from_frame(7).unwrap();
        let mut worst = 0i32;
        let mut total = 0.0;
        let mut n = 0;
        for y in (4..92).step_by(5) {
            for x in (4..156).step_by(5) {
                let q = apply(&m, [x as f64, y as f64]);
                let (qx, qy) = (q[0].round() as u32, q[1].round() as u32);
                assert!(
                    bg.valid.get(qx as usize, qy as usize),
                    "footprint must be valid"
                );
                let a = f.get_pixel(x, y)[0] as i32;
                let b = bg.image.get_pixel(qx, qy)[0] as i32;
                worst = worst.max((a - b).abs());
                total += (a - b).abs() as f64;
                n += 1;
            }
        }
        assert!(
            total / (n as f64) < 12.0,
            "mean {} worst {worst}",
            total / n as f64
        );
    }

    #[test]
    fn the_standing_actor_is_in_the_foreground_mask_and_stays_put() {
        let p = CameraSceneParams {
            frames: 40,
            ..small()
        };
        let world = CameraWorld::new(&p).unwrap();
        let a = &world.actors[0];
        assert_eq!(a.position(10.0), a.position(25.0));
        assert_ne!(a.position(1.0), a.position(3.0));
        let m = world.fg_mask(0).unwrap();
        assert!(m.count() > 20, "{}", m.count());
    }

    #[test]
    fn the_path_returns_to_the_reference_view_mid_clip() {
        let p = CameraSceneParams {
            frames: 41,
            ..small()
        };
        let world = CameraWorld::new(&p).unwrap();
        let hm = world.homography(20).unwrap();
        let c = apply(&hm, [80.0, 48.0]);
        // Mid-lap the pan is back at zero (roll/zoom differ slightly).
        assert!(
            (c[0] - 80.0).abs() < 6.0 && (c[1] - 48.0).abs() < 6.0,
            "{c:?}"
        );
        let q = apply(&world.homography(10).unwrap(), [80.0, 48.0]);
        assert!((q[0] - 80.0).abs() > 30.0, "{q:?}");
    }

    #[test]
    fn the_dynamic_mask_covers_the_pond_and_the_source_renders_lazily() {
        let world = Arc::new(CameraWorld::new(&small()).unwrap());
        assert!(world.dynamic_mask().count() > 100);
        let mut src = world.source();
        assert_eq!(src.info().frame_count, 24);
        assert_eq!(src.frame(3).unwrap(), world.frame(3).unwrap());
        assert!(src.frame(24).is_err());
    }

    #[test]
    fn a_distorted_frame_matches_the_reference_through_the_undistortion() {
        // Both frames through the same lens: frame 5's pixel x_d sits at
        // reference pixel H_5·u(x_d); the reference shows it at u⁻¹ of that,
        // found here by searching the delivered pixels of frame 0.
        let p = CameraSceneParams {
            radial_k1: 0.15,
            radial_k2: -0.05,
            dynamic: false,
            actors: 0,
            ..small()
        };
        let world = CameraWorld::new(&p).unwrap();
        let (f0, f5) = (world.frame(0).unwrap(), world.frame(5).unwrap());
        let h = world.homography(5).unwrap();
        // Undistorted position of every delivered pixel of frame 0.
        let u0: Vec<[f64; 2]> = (0..96 * 160)
            .map(|k| p.undistort([(k % 160) as f64, (k / 160) as f64]))
            .collect();
        let (mut with_lens, mut without, mut n) = (0.0, 0.0, 0);
        for y in (12..84).step_by(6) {
            for x in (12..148).step_by(6) {
                let a = f5.get_pixel(x, y)[1] as f64;
                let score = |q: [f64; 2]| -> Option<f64> {
                    let k = u0
                        .iter()
                        .enumerate()
                        .min_by(|(_, s), (_, t)| {
                            let ds = (s[0] - q[0]).powi(2) + (s[1] - q[1]).powi(2);
                            let dt = (t[0] - q[0]).powi(2) + (t[1] - q[1]).powi(2);
                            ds.total_cmp(&dt)
                        })
                        .map(|(k, _)| k)?;
                    let s = u0[k];
                    ((s[0] - q[0]).hypot(s[1] - q[1]) < 1.0).then(|| {
                        (f0.get_pixel((k % 160) as u32, (k / 160) as u32)[1] as f64 - a).abs()
                    })
                };
                let lens = score(apply(&h, p.undistort([x as f64, y as f64])));
                let naive = apply(&h, [x as f64, y as f64]);
                let plain =
                    (naive[0] >= 0.0 && naive[1] >= 0.0 && naive[0] <= 159.0 && naive[1] <= 95.0)
                        .then(|| {
                            (f0.get_pixel(naive[0].round() as u32, naive[1].round() as u32)[1]
                                as f64
                                - a)
                                .abs()
                        });
                if let (Some(l), Some(q)) = (lens, plain) {
                    with_lens += l;
                    without += q;
                    n += 1;
                }
            }
        }
        assert!(n > 100, "{n}");
        let (with_lens, without) = (with_lens / n as f64, without / n as f64);
        assert!(
            with_lens < 12.0,
            "mean abs diff through the lens {with_lens}"
        );
        assert!(
            with_lens < 0.7 * without,
            "{with_lens} vs {without} ignoring the lens"
        );
        assert_eq!(p.undistort([79.5, 47.5]), [79.5, 47.5]);
        // A lens folding the frame over itself is rejected.
        let bad = CameraSceneParams {
            radial_k1: -0.3,
            radial_k2: -0.3,
            ..small()
        };
        assert!(CameraWorld::new(&bad)
            .unwrap_err()
            .to_string()
            .contains("radial_k2"));
    }

    #[test]
    fn invalid_parameters_name_the_field() {
        let p = CameraSceneParams {
            pan_deg: 70.0,
            ..small()
        };
        let e = CameraWorld::new(&p).unwrap_err().to_string();
        assert!(e.contains("pan_deg"), "{e}");
        let p = CameraSceneParams {
            reference: 99,
            ..small()
        };
        assert!(CameraWorld::new(&p)
            .unwrap_err()
            .to_string()
            .contains("reference"));
    }
}
