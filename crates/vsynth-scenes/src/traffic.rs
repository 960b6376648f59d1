//! A procedural static-camera traffic scene with exact ground truth, for
//! validating the rigid-object pipeline of thesis chapter 2 (§2.3–2.4).
//!
//! A pinhole camera at height `camera_height_m` looks down a straight road
//! with several lanes; vehicles are textured boxes of different sizes and
//! colours that drive toward the camera (so their image speed grows with
//! perspective), cast soft shadows sideways on the road, and pass under a
//! bridge and behind a lamp post. Sensor noise is seeded per frame and pixel.
//!
//! Sensor model: each pixel integrates the scene over its area with
//! `supersampling`² stratified samples (an n-rooks pattern: every sample has its
//! own sub-pixel column and row, so an edge moving across the pixel changes its
//! value in `supersampling`² steps instead of `supersampling`), then a Gaussian
//! optical point-spread of `psf_sigma_px` (lens + demosaicing) blurs the whole
//! image — road, shadows, vehicles and occluders alike — before the sensor noise
//! is added and the values are quantised to 8 bits.
//!
//! The scene renders any arrangement of vehicles ([`PlacedVehicle`]: kind,
//! lane, distance) exactly, returning per vehicle its silhouette polygon,
//! visible box, visible fraction and instance mask. It has no dependency on
//! the traffic crate: scenarios are described with plain per-frame
//! distances ([`ScriptTrack`]).

use image::Rgb;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vsynth_core::geometry::{convex_hull, point_in_polygon, polygon_area, polygon_bounds, Point};
use vsynth_core::Frame;

/// A static screen-space occluder drawn over the vehicles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Occluder {
    /// A bridge deck across the whole image between rows `y0..y1` (fractions of the height).
    Bridge { y0: f64, y1: f64 },
    /// A vertical lamp post at column `x` (fraction of the width), `width` pixels wide,
    /// from the bottom of the image up to row `top` (fraction of the height).
    LampPost { x: f64, width: f64, top: f64 },
}

/// Camera, road and rendering settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrafficSceneConfig {
    pub width: u32,
    pub height: u32,
    /// Focal length in pixels.
    pub focal_px: f64,
    /// Camera height above the road in metres.
    pub camera_height_m: f64,
    /// Image row of the horizon (fraction of the height).
    pub horizon: f64,
    /// Number of lanes, all driving toward the camera.
    pub lanes: usize,
    pub lane_width_m: f64,
    /// Lateral camera position relative to the left road edge, metres.
    pub camera_lateral_m: f64,
    /// Shadow offset on the road per metre of height: (lateral, along the road).
    pub sun: [f64; 2],
    /// Fraction of light removed inside the umbra (0..1).
    pub shadow_strength: f64,
    /// Std-dev of the additive Gaussian sensor noise, in 8-bit levels.
    pub noise_sigma: f64,
    pub occluders: Vec<Occluder>,
    pub seed: u64,
    /// Samples per pixel axis (n×n stratified samples per pixel, n ≥ 1).
    #[serde(default = "default_supersampling")]
    pub supersampling: u32,
    /// Std-dev in pixels of the Gaussian optical point-spread (0 = none).
    #[serde(default = "default_psf_sigma")]
    pub psf_sigma_px: f64,
}

fn default_supersampling() -> u32 {
    4
}

fn default_psf_sigma() -> f64 {
    0.5
}

impl Default for TrafficSceneConfig {
    fn default() -> Self {
        Self::with_size(320, 240)
    }
}

impl TrafficSceneConfig {
    /// The default road scaled to `width`×`height`.
    pub fn with_size(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            focal_px: width as f64,
            camera_height_m: 6.0,
            horizon: 0.22,
            lanes: 3,
            lane_width_m: 3.5,
            camera_lateral_m: 5.25,
            sun: [0.55, 0.15],
            shadow_strength: 0.45,
            noise_sigma: 2.0,
            occluders: vec![
                Occluder::Bridge { y0: 0.26, y1: 0.34 },
                Occluder::LampPost {
                    x: 0.93,
                    width: 0.012 * width as f64 + 1.0,
                    top: 0.3,
                },
            ],
            seed: 1,
            supersampling: default_supersampling(),
            psf_sigma_px: default_psf_sigma(),
        }
    }
}

/// The shape and paint of one vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleKind {
    pub length_m: f64,
    pub width_m: f64,
    pub height_m: f64,
    pub color: [u8; 3],
    /// Varies stripes and window layout.
    pub style: u64,
}

impl VehicleKind {
    /// A palette of `n` distinct vehicles (cars, a van, a small truck, ...).
    pub fn palette(n: usize) -> Vec<VehicleKind> {
        const BASE: [(f64, f64, f64, [u8; 3]); 8] = [
            (4.2, 1.8, 1.45, [190, 30, 35]),
            (4.6, 1.85, 1.5, [40, 70, 170]),
            (5.2, 2.0, 2.1, [225, 225, 215]),
            (3.8, 1.7, 1.5, [40, 140, 60]),
            (7.0, 2.4, 2.8, [230, 180, 40]),
            (4.4, 1.8, 1.4, [60, 60, 65]),
            (4.8, 1.9, 1.6, [150, 150, 160]),
            (4.0, 1.75, 1.5, [120, 50, 140]),
        ];
        (0..n)
            .map(|i| {
                let (l, w, h, c) = BASE[i % BASE.len()];
                VehicleKind {
                    length_m: l,
                    width_m: w,
                    height_m: h,
                    color: c,
                    style: i as u64,
                }
            })
            .collect()
    }
}

/// One vehicle in one frame: its kind, lane and the distance of its front from the camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlacedVehicle {
    pub id: u64,
    pub kind: VehicleKind,
    pub lane: usize,
    /// Distance of the front face from the camera along the road, metres.
    pub z_m: f64,
}

/// Exact ground truth of one rendered vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleTruth {
    pub id: u64,
    /// Silhouette polygon in image coordinates (unclipped).
    pub outline: Vec<Point>,
    /// Inclusive pixel box `[x0, y0, x1, y1]` of the visible instance mask; None when invisible.
    pub visible_box: Option<[u32; 4]>,
    /// Visible mask pixels over the silhouette area.
    pub visible_fraction: f64,
    /// Visible pixels of this vehicle (instance mask), as image indices `y*width+x`.
    pub mask_pixels: Vec<u32>,
}

/// A vehicle's path through a clip: its distance per frame (None = absent).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScriptTrack {
    pub id: u64,
    pub kind: VehicleKind,
    pub lane: usize,
    pub z_per_frame: Vec<Option<f64>>,
}

/// The rendered road and its projection.
pub struct TrafficScene {
    pub config: TrafficSceneConfig,
    /// The background as the scene radiance (before the point-spread).
    sharp: Vec<[f64; 3]>,
    /// `sharp` through the point-spread, quantised.
    background: Frame,
    occluder: Vec<bool>,
    /// Sub-pixel sample offsets from the pixel centre.
    samples: Vec<(f64, f64)>,
    /// Normalised point-spread taps `-r..=r`.
    psf: Vec<f64>,
}

/// n×n stratified sub-pixel offsets in `(-0.5, 0.5)²` with distinct columns and rows
/// (n-rooks): sample (i, j) sits in cell (i, j) of the n×n grid, at sub-cell (j, i).
fn sample_pattern(n: u32) -> Vec<(f64, f64)> {
    let n = n.max(1) as usize;
    let nf = n as f64;
    let mut out = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let sx = (i as f64 + (j as f64 + 0.5) / nf) / nf - 0.5;
            let sy = (j as f64 + (i as f64 + 0.5) / nf) / nf - 0.5;
            out.push((sx, sy));
        }
    }
    out
}

/// Normalised Gaussian taps of std-dev `sigma` pixels over `-r..=r`, `r = ⌈3σ⌉` ([1] when σ ≤ 0).
fn psf_taps(sigma: f64) -> Vec<f64> {
    if !(sigma.is_finite() && sigma > 0.0) {
        return vec![1.0];
    }
    let r = (3.0 * sigma).ceil() as i64;
    let taps: Vec<f64> = (-r..=r)
        .map(|k| (-(k * k) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = taps.iter().sum();
    taps.into_iter().map(|t| t / sum).collect()
}

/// Separable convolution of a `w`×`h` image (row order) with `taps`, edges replicated.
fn convolve(img: &[[f64; 3]], w: usize, h: usize, taps: &[f64]) -> Vec<[f64; 3]> {
    if taps.len() <= 1 || w == 0 || h == 0 {
        return img.to_vec();
    }
    let r = (taps.len() / 2) as i64;
    let mut tmp = vec![[0.0; 3]; w * h];
    for y in 0..h {
        let row = &img[y * w..(y + 1) * w];
        for x in 0..w {
            let mut acc = [0.0; 3];
            for (k, t) in taps.iter().enumerate() {
                let xx = (x as i64 + k as i64 - r).clamp(0, w as i64 - 1) as usize;
                for c in 0..3 {
                    acc[c] += t * row[xx][c];
                }
            }
            tmp[y * w + x] = acc;
        }
    }
    let mut out = vec![[0.0; 3]; w * h];
    for y in 0..h {
        for (k, t) in taps.iter().enumerate() {
            let yy = (y as i64 + k as i64 - r).clamp(0, h as i64 - 1) as usize;
            let src = &tmp[yy * w..(yy + 1) * w];
            let dst = &mut out[y * w..(y + 1) * w];
            for (d, s) in dst.iter_mut().zip(src) {
                for c in 0..3 {
                    d[c] += t * s[c];
                }
            }
        }
    }
    out
}

fn hash64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

fn unit(x: u64) -> f64 {
    (hash64(x) >> 11) as f64 / (1u64 << 53) as f64
}

fn value_noise(seed: u64, x: f64, y: f64) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let g = |i: f64, j: f64| {
        unit(
            seed ^ ((i as i64 as u64).wrapping_mul(73_856_093))
                ^ ((j as i64 as u64).wrapping_mul(19_349_663)),
        )
    };
    let a = g(x0, y0);
    let b = g(x0 + 1.0, y0);
    let c = g(x0, y0 + 1.0);
    let d = g(x0 + 1.0, y0 + 1.0);
    (a * (1.0 - sx) + b * sx) * (1.0 - sy) + (c * (1.0 - sx) + d * sx) * sy
}

impl TrafficScene {
    pub fn new(config: TrafficSceneConfig) -> Self {
        let (w, h) = (config.width.max(1), config.height.max(1));
        let mut s = Self {
            sharp: vec![[0.0; 3]; (w * h) as usize],
            background: Frame::new(w, h),
            occluder: vec![false; (w * h) as usize],
            samples: sample_pattern(config.supersampling),
            psf: psf_taps(config.psf_sigma_px),
            config,
        };
        s.paint_background();
        let blurred = convolve(&s.sharp, w as usize, h as usize, &s.psf);
        for (p, q) in s.background.pixels_mut().zip(&blurred) {
            *p = Rgb(q.map(|v| v.round().clamp(0.0, 255.0) as u8));
        }
        s
    }

    /// The clean background (no vehicles, no noise, occluders included), as the sensor sees it.
    pub fn background(&self) -> &Frame {
        &self.background
    }

    /// True for pixels covered by a static occluder.
    pub fn occluder_mask(&self) -> &[bool] {
        &self.occluder
    }

    fn horizon_px(&self) -> f64 {
        self.config.horizon * self.config.height as f64
    }

    fn cx(&self) -> f64 {
        self.config.width as f64 / 2.0
    }

    /// Lateral position (metres from the left road edge) of a lane centre.
    pub fn lane_u(&self, lane: usize) -> f64 {
        (lane as f64 + 0.5) * self.config.lane_width_m
    }

    /// Project a road point (lateral `u`, height `h`, distance `z`) to the image.
    pub fn project(&self, u: f64, h: f64, z: f64) -> Point {
        let c = &self.config;
        let z = z.max(1e-3);
        [
            self.cx() + c.focal_px * (u - c.camera_lateral_m) / z,
            self.horizon_px() + c.focal_px * (c.camera_height_m - h) / z,
        ]
    }

    /// Distance at which the road point is seen at image row `y` (inverse of the ground projection).
    pub fn ground_z_at_row(&self, y: f64) -> f64 {
        let c = &self.config;
        c.focal_px * c.camera_height_m / (y - self.horizon_px()).max(1e-6)
    }

    fn box_corners(&self, v: &PlacedVehicle) -> [[f64; 3]; 8] {
        let u = self.lane_u(v.lane);
        let (l, w, h) = (v.kind.length_m, v.kind.width_m, v.kind.height_m);
        let mut out = [[0.0; 3]; 8];
        let mut i = 0;
        for dz in [0.0, l] {
            for du in [-w / 2.0, w / 2.0] {
                for hh in [0.0, h] {
                    out[i] = [u + du, hh, v.z_m + dz];
                    i += 1;
                }
            }
        }
        out
    }

    /// Silhouette polygon of a vehicle in the image.
    pub fn outline(&self, v: &PlacedVehicle) -> Vec<Point> {
        let pts: Vec<Point> = self
            .box_corners(v)
            .iter()
            .map(|c| self.project(c[0], c[1], c[2]))
            .collect();
        convex_hull(&pts)
    }

    /// Cast shadow polygon on the road, for one sun direction.
    fn shadow_outline_sun(&self, v: &PlacedVehicle, sun: [f64; 2]) -> Vec<Point> {
        let pts: Vec<Point> = self
            .box_corners(v)
            .iter()
            .map(|c| self.project(c[0] + sun[0] * c[1], 0.0, c[2] + sun[1] * c[1]))
            .collect();
        convex_hull(&pts)
    }

    /// A window `[x0, y0, x1, y1]` containing the vehicle and its shadow with a margin of
    /// `margin_m` metres; each coordinate is the projection of one moving road point, so
    /// for constant speed it follows thesis eq. 2.1 exactly.
    pub fn window(&self, v: &PlacedVehicle, margin_m: f64) -> [f64; 4] {
        let c = &self.config;
        let u = self.lane_u(v.lane);
        let (l, w, h) = (v.kind.length_m, v.kind.width_m, v.kind.height_m);
        let pen = 0.25 * h;
        let u_min = u - w / 2.0 + (c.sun[0] * h).min(0.0) - margin_m - pen;
        let u_max = u + w / 2.0 + (c.sun[0] * h).max(0.0) + margin_m + pen;
        let z_near = v.z_m - margin_m;
        let z_far = v.z_m + l + margin_m + (c.sun[1] * h).max(0.0) + pen;
        let zl = if u_min < c.camera_lateral_m {
            z_near
        } else {
            z_far
        };
        let zr = if u_max > c.camera_lateral_m {
            z_near
        } else {
            z_far
        };
        let x0 = self.project(u_min, 0.0, zl)[0];
        let x1 = self.project(u_max, 0.0, zr)[0];
        let y1 = self.project(u, 0.0, z_near)[1];
        let y0 = self.project(u, h + margin_m, z_far)[1];
        [x0, y0, x1, y1]
    }

    /// Paint the background radiance into `sharp`: sky, road and verges integrated over each
    /// pixel with the sample pattern, then the occluders (whole pixels, flagged in `occluder`).
    fn paint_background(&mut self) {
        let c = self.config.clone();
        let (w, h) = (c.width as usize, c.height as usize);
        let hor = self.horizon_px();
        let road_w = c.lanes as f64 * c.lane_width_m;
        let mut sharp = std::mem::take(&mut self.sharp);
        let colour = |xf: f64, yf: f64| -> [f64; 3] {
            if yf <= hor + 0.5 {
                let t = yf / hor.max(1.0);
                [150.0 + 40.0 * t, 180.0 + 30.0 * t, 220.0]
            } else {
                let z = self.ground_z_at_row(yf);
                let u = c.camera_lateral_m + (xf - self.cx()) * z / c.focal_px;
                let n = value_noise(c.seed ^ 0xA5, u * 2.0, z * 0.5);
                if u < -0.3 || u > road_w + 0.3 {
                    let g = 0.75 + 0.35 * value_noise(c.seed ^ 0x17, u * 0.7, z * 0.3);
                    [70.0 * g, 120.0 * g, 55.0 * g]
                } else {
                    let mut v = 95.0 + 25.0 * n;
                    // Edge lines and dashed lane markings.
                    let edge = u.abs() < 0.12 || (u - road_w).abs() < 0.12;
                    let mut lane_mark = false;
                    for k in 1..c.lanes {
                        if (u - k as f64 * c.lane_width_m).abs() < 0.08
                            && (z / 3.0).rem_euclid(3.0) < 1.2
                        {
                            lane_mark = true;
                        }
                    }
                    if edge || lane_mark {
                        v = 210.0;
                    }
                    [v, v, (v * 1.02).min(255.0)]
                }
            }
        };
        let ns = self.samples.len() as f64;
        sharp.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let mut acc = [0.0; 3];
                for &(sx, sy) in &self.samples {
                    let col = colour(x as f64 + sx, y as f64 + sy);
                    for k in 0..3 {
                        acc[k] += col[k];
                    }
                }
                *out = acc.map(|a| a / ns);
            }
        });
        for occ in &c.occluders {
            for y in 0..h {
                for x in 0..w {
                    let (xf, yf) = (x as f64 + 0.5, y as f64 + 0.5);
                    let (inside, shade) = match *occ {
                        Occluder::Bridge { y0, y1 } => {
                            let (a, b) = (y0 * h as f64, y1 * h as f64);
                            let inside = yf >= a && yf < b;
                            let rel = (yf - a) / (b - a).max(1.0);
                            (inside, if rel < 0.15 { 0.8 } else { 1.0 } - 0.15 * rel)
                        }
                        Occluder::LampPost { x: px, width, top } => {
                            let cxp = px * w as f64;
                            let inside = (xf - cxp).abs() < width / 2.0 && yf >= top * h as f64;
                            (inside, 0.7 + 0.3 * ((xf - cxp) / width + 0.5))
                        }
                    };
                    if inside {
                        let n = value_noise(c.seed ^ 0x33, xf * 0.4, yf * 0.4);
                        let v = (120.0 + 40.0 * n) * shade;
                        self.occluder[y * w + x] = true;
                        sharp[y * w + x] = [v, v * 0.97, v * 0.92];
                    }
                }
            }
        }
        self.sharp = sharp;
    }

    /// Colour of the vehicle surface seen at image point (x, y), or None when outside.
    fn vehicle_color(&self, v: &PlacedVehicle, faces: &Faces, x: f64, y: f64) -> Option<[f64; 3]> {
        let c = &self.config;
        let k = &v.kind;
        let base = [k.color[0] as f64, k.color[1] as f64, k.color[2] as f64];
        let glass = [40.0, 48.0, 60.0];
        let tall = k.height_m > 2.0;
        let u0 = self.lane_u(v.lane) - k.width_m / 2.0;
        let lerp = |a: [f64; 3], s: f64| [a[0] * s, a[1] * s, a[2] * s];
        if point_in_polygon(&faces.front, x, y) {
            let z = v.z_m;
            let u = c.camera_lateral_m + (x - self.cx()) * z / c.focal_px;
            let hh = c.camera_height_m - (y - self.horizon_px()) * z / c.focal_px;
            let a = ((u - u0) / k.width_m).clamp(0.0, 1.0);
            let b = (hh / k.height_m).clamp(0.0, 1.0);
            let col = if b < 0.14 {
                [30.0, 30.0, 32.0]
            } else if (0.24..0.36).contains(&b)
                && !(0.22..=0.78).contains(&a)
                && (0.06..0.94).contains(&a)
            {
                [245.0, 240.0, 215.0]
            } else if (0.2..0.4).contains(&b) && (0.4..0.6).contains(&a) {
                [60.0, 60.0, 62.0]
            } else if b > if tall { 0.72 } else { 0.6 } && (0.07..0.93).contains(&a) {
                lerp(glass, 1.0 + 0.3 * (1.0 - a))
            } else {
                lerp(base, 0.85 + 0.1 * b)
            };
            return Some(col);
        }
        if point_in_polygon(&faces.roof, x, y) {
            let z =
                c.focal_px * (c.camera_height_m - k.height_m) / (y - self.horizon_px()).max(1e-6);
            let u = c.camera_lateral_m + (x - self.cx()) * z / c.focal_px;
            let a = ((u - u0) / k.width_m).clamp(0.0, 1.0);
            let l = ((z - v.z_m) / k.length_m).clamp(0.0, 1.0);
            let stripe = k.style.is_multiple_of(3) && (0.42..0.58).contains(&a);
            let col = if !tall && (l < 0.12 || (0.78..0.9).contains(&l)) {
                lerp(glass, 1.1)
            } else if stripe {
                [235.0, 235.0, 235.0]
            } else {
                lerp(base, 1.0 + 0.08 * (l - 0.5))
            };
            return Some(col);
        }
        for side in &faces.sides {
            if point_in_polygon(side, x, y) {
                return Some(lerp(base, 0.62));
            }
        }
        if point_in_polygon(&faces.hull, x, y) {
            return Some(lerp(base, 0.7));
        }
        None
    }

    fn faces(&self, v: &PlacedVehicle) -> Faces {
        let k = &v.kind;
        let u = self.lane_u(v.lane);
        let (l, w, h, z) = (k.length_m, k.width_m, k.height_m, v.z_m);
        let p = |du: f64, hh: f64, dz: f64| self.project(u + du, hh, z + dz);
        let front = vec![
            p(-w / 2.0, 0.0, 0.0),
            p(w / 2.0, 0.0, 0.0),
            p(w / 2.0, h, 0.0),
            p(-w / 2.0, h, 0.0),
        ];
        let roof = vec![
            p(-w / 2.0, h, 0.0),
            p(w / 2.0, h, 0.0),
            p(w / 2.0, h, l),
            p(-w / 2.0, h, l),
        ];
        let mut sides = vec![];
        let cam = self.config.camera_lateral_m;
        for s in [-1.0, 1.0] {
            let us = u + s * w / 2.0;
            if (s < 0.0 && cam < us) || (s > 0.0 && cam > us) {
                let du = s * w / 2.0;
                sides.push(vec![
                    p(du, 0.0, 0.0),
                    p(du, 0.0, l),
                    p(du, h, l),
                    p(du, h, 0.0),
                ]);
            }
        }
        Faces {
            hull: self.outline(v),
            front,
            roof,
            sides,
        }
    }

    /// Render one frame with `vehicles` (any order; drawn far to near). `frame_index`
    /// seeds the sensor noise; `noise = false` gives the noise-free image.
    pub fn render(
        &self,
        vehicles: &[PlacedVehicle],
        frame_index: u64,
        noise: bool,
    ) -> (Frame, Vec<VehicleTruth>) {
        let c = &self.config;
        let (w, h) = (c.width as usize, c.height as usize);
        let mut img: Vec<[f64; 3]> = self
            .background
            .pixels()
            .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
            .collect();
        let mut label = vec![u32::MAX; w * h];
        // Only the box the vehicles touch differs from the (blurred) background.
        let (region, pixels, labels, truths) = self.draw(vehicles);
        if let Some([x0, y0, x1, y1]) = region {
            let rw = x1 - x0;
            for y in y0..y1 {
                let (o, r) = (y * w + x0, (y - y0) * rw);
                img[o..o + rw].copy_from_slice(&pixels[r..r + rw]);
                label[o..o + rw].copy_from_slice(&labels[r..r + rw]);
            }
        }
        let mut per: Vec<Vec<u32>> = vec![Vec::new(); vehicles.len()];
        for (i, l) in label.iter().enumerate() {
            if *l != u32::MAX {
                per[*l as usize].push(i as u32);
            }
        }
        let mut out = Frame::new(c.width, c.height);
        for (i, p) in out.pixels_mut().enumerate() {
            let q = img[i];
            for k in 0..3 {
                let n = if noise && c.noise_sigma > 0.0 {
                    let key = c.seed
                        ^ (frame_index.wrapping_mul(0x1000_0000_01B3))
                        ^ ((i * 3 + k) as u64).wrapping_mul(0x9E37_79B9);
                    let u1 = unit(key).max(1e-12);
                    let u2 = unit(key ^ 0x5555_AAAA);
                    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos() * c.noise_sigma
                } else {
                    0.0
                };
                p[k] = (q[k] + n).round().clamp(0.0, 255.0) as u8;
            }
        }
        let mut result: Vec<VehicleTruth> = truths
            .into_iter()
            .map(|(vi, hull)| {
                let px = std::mem::take(&mut per[vi]);
                let area = polygon_area(&hull).max(1e-9);
                let visible_box = if px.is_empty() {
                    None
                } else {
                    let mut bb = [u32::MAX, u32::MAX, 0, 0];
                    for &i in &px {
                        let (x, y) = (i % c.width, i / c.width);
                        bb[0] = bb[0].min(x);
                        bb[1] = bb[1].min(y);
                        bb[2] = bb[2].max(x);
                        bb[3] = bb[3].max(y);
                    }
                    Some(bb)
                };
                VehicleTruth {
                    id: vehicles[vi].id,
                    visible_fraction: (px.len() as f64 / area).min(1.0),
                    outline: hull,
                    visible_box,
                    mask_pixels: px,
                }
            })
            .collect();
        result.sort_by_key(|t| t.id);
        (out, result)
    }

    /// The noise-free pixels of `vehicles` with their shadows, only over the box they touch
    /// (grown by the point-spread radius): `Some(([x0, y0, x1, y1), rgb8 rows))`, None when
    /// nothing is inside the image. Identical to the same box of [`TrafficScene::render`]
    /// without noise, and outside it that render is the background, at a cost proportional
    /// to the box (for long clips where vehicles cover a small part of big frames).
    pub fn render_patch(&self, vehicles: &[PlacedVehicle]) -> Option<([usize; 4], Vec<u8>)> {
        let (region, pixels, _, _) = self.draw(vehicles);
        let rgb = pixels
            .iter()
            .flat_map(|q| q.map(|v| v.round().clamp(0.0, 255.0) as u8))
            .collect();
        region.map(|b| (b, rgb))
    }

    /// Draw `vehicles` and their shadows over the radiance of the box they touch, apply the
    /// point-spread and return the box grown by its radius (None when nothing is inside the
    /// image), its pixels before quantisation and vehicle labels (row order, indices into
    /// `vehicles`, `u32::MAX` elsewhere) and [`TrafficScene::composite`]'s silhouettes.
    #[allow(clippy::type_complexity)]
    fn draw(
        &self,
        vehicles: &[PlacedVehicle],
    ) -> (
        Option<[usize; 4]>,
        Vec<[f64; 3]>,
        Vec<u32>,
        Vec<(usize, Vec<Point>)>,
    ) {
        let c = &self.config;
        let (w, h) = (c.width as usize, c.height as usize);
        let mut bb: Option<(usize, usize, usize, usize)> = None;
        for v in vehicles {
            let mut polys = self.shadow_polys(v);
            polys.push(self.outline(v));
            let Some(b) = bounds_union(&polys) else {
                continue;
            };
            let r = clip_box(b, w, h);
            bb = Some(match bb {
                None => r,
                Some(o) => (o.0.min(r.0), o.1.min(r.1), o.2.max(r.2), o.3.max(r.3)),
            });
        }
        let Some((x0, y0, x1, y1)) = bb.filter(|b| b.2 > b.0 && b.3 > b.1) else {
            // Nothing inside the image: the silhouettes only.
            let truths = self.composite(vehicles, [0, 0, 0, 0], &mut [], &mut []);
            return (None, Vec::new(), Vec::new(), truths);
        };
        // The point-spread changes the pixels within `r` of the drawn box, and those read
        // the radiance within `2r` (edges replicated only at the image border, as for the
        // background).
        let r = self.psf.len() / 2;
        let grow = |d: usize| {
            (
                x0.saturating_sub(d),
                y0.saturating_sub(d),
                (x1 + d).min(w),
                (y1 + d).min(h),
            )
        };
        let (ox0, oy0, ox1, oy1) = grow(r);
        let (ix0, iy0, ix1, iy1) = grow(2 * r);
        let iw = ix1 - ix0;
        let mut img: Vec<[f64; 3]> = Vec::with_capacity(iw * (iy1 - iy0));
        for y in iy0..iy1 {
            img.extend_from_slice(&self.sharp[y * w + ix0..y * w + ix1]);
        }
        let mut label = vec![u32::MAX; img.len()];
        let truths = self.composite(vehicles, [ix0, iy0, ix1, iy1], &mut img, &mut label);
        let img = convolve(&img, iw, iy1 - iy0, &self.psf);
        let ow = ox1 - ox0;
        let mut pixels = Vec::with_capacity(ow * (oy1 - oy0));
        let mut labels = Vec::with_capacity(ow * (oy1 - oy0));
        for y in oy0..oy1 {
            let row = (y - iy0) * iw + ox0 - ix0;
            pixels.extend_from_slice(&img[row..row + ow]);
            labels.extend_from_slice(&label[row..row + ow]);
        }
        (Some([ox0, oy0, ox1, oy1]), pixels, labels, truths)
    }

    /// Shadow polygons of a vehicle: sun directions spread around the nominal one (soft shadows).
    fn shadow_polys(&self, v: &PlacedVehicle) -> Vec<Vec<Point>> {
        let c = &self.config;
        [0.85, 1.0, 1.15, 1.3]
            .iter()
            .map(|s| self.shadow_outline_sun(v, [c.sun[0] * s, c.sun[1] * s]))
            .collect()
    }

    /// Draw shadows and vehicles (far to near) into `img`, the pixels of the image box
    /// `region` = `[x0, y0, x1, y1)` in row order, labelling vehicle pixels in `label`
    /// (same layout) with the vehicle's index. Returns (index, silhouette) per drawn vehicle.
    fn composite(
        &self,
        vehicles: &[PlacedVehicle],
        region: [usize; 4],
        img: &mut [[f64; 3]],
        label: &mut [u32],
    ) -> Vec<(usize, Vec<Point>)> {
        let c = &self.config;
        let w = c.width as usize;
        let [rx0, ry0, rx1, ry1] = region;
        let rw = rx1 - rx0;
        let clip = |b| {
            let (x0, y0, x1, y1) = clip_box(b, w, c.height as usize);
            (x0.max(rx0), y0.max(ry0), x1.min(rx1), y1.min(ry1))
        };
        let ns = self.samples.len() as f64;
        // Shadow coverage: samples × sun directions.
        let shadow_total = ns * 4.0;
        let mut order: Vec<usize> = (0..vehicles.len()).collect();
        order.sort_by(|&a, &b| vehicles[b].z_m.total_cmp(&vehicles[a].z_m));
        for &vi in &order {
            let v = &vehicles[vi];
            let polys = self.shadow_polys(v);
            let Some(b) = bounds_union(&polys) else {
                continue;
            };
            let (bx0, by0, bx1, by1) = clip(b);
            let hull = self.outline(v);
            for y in by0..by1 {
                for x in bx0..bx1 {
                    if self.occluder[y * w + x] {
                        continue;
                    }
                    let (xf, yf) = (x as f64, y as f64);
                    // Far from every boundary, all samples fall on the side of the centre.
                    let uniform = std::iter::once(&hull)
                        .chain(&polys)
                        .all(|p| far_from_boundary(p, xf, yf));
                    let mut cov = 0.0;
                    if uniform {
                        if !point_in_polygon(&hull, xf, yf) {
                            let k = polys.iter().filter(|p| point_in_polygon(p, xf, yf)).count();
                            cov = k as f64 * ns;
                        }
                    } else {
                        for &(sx, sy) in &self.samples {
                            let (px, py) = (x as f64 + sx, y as f64 + sy);
                            if point_in_polygon(&hull, px, py) {
                                continue;
                            }
                            for p in &polys {
                                if point_in_polygon(p, px, py) {
                                    cov += 1.0;
                                }
                            }
                        }
                    }
                    if cov > 0.0 {
                        let f = 1.0 - c.shadow_strength * cov / shadow_total;
                        let q = &mut img[(y - ry0) * rw + x - rx0];
                        for ch in q.iter_mut() {
                            *ch *= f;
                        }
                    }
                }
            }
        }
        let mut truths = Vec::with_capacity(vehicles.len());
        for &vi in &order {
            let v = &vehicles[vi];
            let faces = self.faces(v);
            let Some(b) = polygon_bounds(&faces.hull) else {
                continue;
            };
            let (bx0, by0, bx1, by1) = clip(b);
            for y in by0..by1 {
                for x in bx0..bx1 {
                    let (xf, yf) = (x as f64, y as f64);
                    if far_from_boundary(&faces.hull, xf, yf)
                        && !point_in_polygon(&faces.hull, xf, yf)
                    {
                        // The whole pixel is outside the silhouette.
                        continue;
                    }
                    let mut acc = [0.0; 3];
                    let mut n = 0.0;
                    for &(sx, sy) in &self.samples {
                        if let Some(col) =
                            self.vehicle_color(v, &faces, x as f64 + sx, y as f64 + sy)
                        {
                            for k in 0..3 {
                                acc[k] += col[k];
                            }
                            n += 1.0;
                        }
                    }
                    let centre_in = point_in_polygon(&faces.hull, x as f64, y as f64);
                    let i = (y - ry0) * rw + x - rx0;
                    if n > 0.0 && !self.occluder[y * w + x] {
                        let q = &mut img[i];
                        let a = n / ns;
                        for k in 0..3 {
                            q[k] = q[k] * (1.0 - a) + acc[k] / n * a;
                        }
                    }
                    if centre_in && !self.occluder[y * w + x] {
                        label[i] = vi as u32;
                    }
                }
            }
            truths.push((vi, faces.hull));
        }
        truths
    }

    /// Render frame `f` of a script: every track present in that frame.
    pub fn render_script_frame(
        &self,
        tracks: &[ScriptTrack],
        f: usize,
        noise: bool,
    ) -> (Frame, Vec<VehicleTruth>) {
        let placed: Vec<PlacedVehicle> = tracks
            .iter()
            .filter_map(|t| {
                t.z_per_frame
                    .get(f)
                    .copied()
                    .flatten()
                    .map(|z| PlacedVehicle {
                        id: t.id,
                        kind: t.kind.clone(),
                        lane: t.lane,
                        z_m: z,
                    })
            })
            .collect();
        self.render(&placed, f as u64, noise)
    }
}

struct Faces {
    hull: Vec<Point>,
    front: Vec<Point>,
    roof: Vec<Point>,
    sides: Vec<Vec<Point>>,
}

/// True when the point is farther than the pixel's half-diagonal (plus a margin) from every
/// edge of `poly`: then every sample of the pixel lies on the same side as its centre.
fn far_from_boundary(poly: &[Point], x: f64, y: f64) -> bool {
    const R2: f64 = 0.75 * 0.75;
    let n = poly.len();
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (a, b) = (poly[j], poly[i]);
        j = i;
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = dx * dx + dy * dy;
        let t = if l2 > 0.0 {
            (((x - a[0]) * dx + (y - a[1]) * dy) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (ex, ey) = (a[0] + t * dx - x, a[1] + t * dy - y);
        if ex * ex + ey * ey <= R2 {
            return false;
        }
    }
    true
}

fn bounds_union(polys: &[Vec<Point>]) -> Option<(f64, f64, f64, f64)> {
    let mut out: Option<(f64, f64, f64, f64)> = None;
    for p in polys {
        if let Some(b) = polygon_bounds(p) {
            out = Some(match out {
                None => b,
                Some(o) => (o.0.min(b.0), o.1.min(b.1), o.2.max(b.2), o.3.max(b.3)),
            });
        }
    }
    out
}

fn clip_box(b: (f64, f64, f64, f64), w: usize, h: usize) -> (usize, usize, usize, usize) {
    let x0 = (b.0.floor() - 1.0).clamp(0.0, w as f64) as usize;
    let y0 = (b.1.floor() - 1.0).clamp(0.0, h as f64) as usize;
    let x1 = (b.2.ceil() + 2.0).clamp(0.0, w as f64) as usize;
    let y1 = (b.3.ceil() + 2.0).clamp(0.0, h as f64) as usize;
    (x0, y0, x1, y1)
}

/// A clip of `frames` frames in which `n` vehicles of distinct kinds drive toward the
/// camera at constant speeds on alternating lanes, entering one after another so that
/// each is isolated from the others (the input of an analysis test). Speeds are in m/frame.
pub fn demo_tracks(scene: &TrafficScene, n: usize, frames: usize) -> Vec<ScriptTrack> {
    let kinds = VehicleKind::palette(n);
    let c = &scene.config;
    let z_start = 75.0;
    let z_end = scene.ground_z_at_row(c.height as f64 * 1.05);
    kinds
        .into_iter()
        .enumerate()
        .map(|(i, kind)| {
            let lane = i % c.lanes;
            let speed = (z_start - z_end) / (frames as f64 * 0.55)
                * (0.9 + 0.2 * unit(c.seed ^ (i as u64 + 99)));
            let entry = (i as f64 * frames as f64 * 0.45 / n.max(1) as f64).round();
            let z_per_frame = (0..frames)
                .map(|f| {
                    let z = z_start - speed * (f as f64 - entry);
                    (f as f64 >= entry && z > z_end - kind.length_m).then_some(z)
                })
                .collect();
            ScriptTrack {
                id: i as u64,
                kind,
                lane,
                z_per_frame,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car(z: f64, lane: usize) -> PlacedVehicle {
        PlacedVehicle {
            id: 7,
            kind: VehicleKind::palette(1).remove(0),
            lane,
            z_m: z,
        }
    }

    #[test]
    fn nearer_vehicles_are_bigger_and_lower_in_the_image() {
        let s = TrafficScene::new(TrafficSceneConfig::default());
        let far = polygon_bounds(&s.outline(&car(40.0, 1))).unwrap();
        let near = polygon_bounds(&s.outline(&car(20.0, 1))).unwrap();
        assert!((near.2 - near.0) > 1.8 * (far.2 - far.0));
        assert!(near.3 > far.3);
    }

    #[test]
    fn the_window_contains_the_silhouette_and_the_shadow() {
        let s = TrafficScene::new(TrafficSceneConfig::default());
        for lane in 0..3 {
            for z in [15.0, 30.0, 60.0] {
                let v = car(z, lane);
                let w = s.window(&v, 0.3);
                let mut pts = s.outline(&v);
                pts.extend(
                    s.shadow_outline_sun(&v, [s.config.sun[0] * 1.3, s.config.sun[1] * 1.3]),
                );
                for p in pts {
                    assert!(
                        p[0] >= w[0] && p[0] <= w[2] && p[1] >= w[1] && p[1] <= w[3],
                        "lane {lane} z {z}: {p:?} {w:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_rendered_patch_equals_the_same_box_of_the_noise_free_frame() {
        let s = TrafficScene::new(TrafficSceneConfig::default());
        let cars = [car(18.0, 0), car(30.0, 2)];
        let (full, _) = s.render(&cars, 0, false);
        let (b, rgb) = s.render_patch(&cars).unwrap();
        assert!(b[2] > b[0] && b[3] > b[1] && b[2] <= 320 && b[3] <= 240);
        let rw = b[2] - b[0];
        for y in b[1]..b[3] {
            for x in b[0]..b[2] {
                let o = 3 * ((y - b[1]) * rw + x - b[0]);
                assert_eq!(&rgb[o..o + 3], &full.get_pixel(x as u32, y as u32).0[..]);
            }
        }
        // Outside the box the frame is the background.
        for (x, y, p) in full.enumerate_pixels() {
            let inside =
                (b[0]..b[2]).contains(&(x as usize)) && (b[1]..b[3]).contains(&(y as usize));
            if !inside {
                assert_eq!(p, s.background().get_pixel(x, y));
            }
        }
        assert!(s.render_patch(&[]).is_none());
    }

    #[test]
    fn the_sample_pattern_has_one_sample_per_sub_column_and_sub_row() {
        for n in 1..=5u32 {
            let p = sample_pattern(n);
            assert_eq!(p.len(), (n * n) as usize);
            let m = (n * n) as f64;
            let mut cols: Vec<i64> = p.iter().map(|s| ((s.0 + 0.5) * m).floor() as i64).collect();
            let mut rows: Vec<i64> = p.iter().map(|s| ((s.1 + 0.5) * m).floor() as i64).collect();
            cols.sort();
            rows.sort();
            let all: Vec<i64> = (0..(n * n) as i64).collect();
            assert_eq!(cols, all);
            assert_eq!(rows, all);
        }
        let t = psf_taps(0.5);
        assert_eq!(t.len(), 5);
        assert!((t.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert_eq!(psf_taps(0.0), vec![1.0]);
    }

    #[test]
    fn an_edge_moving_by_sub_pixel_steps_changes_the_pixels_smoothly() {
        // A car approaching in steps of about 1/20 pixel of image motion: the pixel values
        // around its front edge take many levels, not the few of a coarse sampling.
        let levels = |cfg: TrafficSceneConfig| {
            let s = TrafficScene::new(cfg);
            let bottom = |z: f64| s.project(s.lane_u(1), 0.0, z)[1];
            let dz = 0.05 / (bottom(19.0) - bottom(20.0));
            let y = bottom(20.0).round() as u32;
            let x = s.project(s.lane_u(1), 0.0, 20.0)[0].round() as u32;
            let mut out: Vec<u8> = (0..20)
                .map(|i| {
                    let v = car(20.0 - dz * i as f64, 1);
                    s.render(&[v], 0, false).0.get_pixel(x, y)[0]
                })
                .collect();
            out.dedup();
            out
        };
        let fine = levels(TrafficSceneConfig::default());
        assert!(fine.len() >= 8, "{fine:?}");
        let coarse = levels(TrafficSceneConfig {
            supersampling: 1,
            psf_sigma_px: 0.0,
            ..TrafficSceneConfig::default()
        });
        assert!(coarse.len() <= 3, "{coarse:?}");
    }

    #[test]
    fn rendering_gives_exact_visible_masks_and_hides_vehicles_under_the_bridge() {
        let s = TrafficScene::new(TrafficSceneConfig::default());
        let (f, t) = s.render(&[car(25.0, 1)], 0, false);
        assert_eq!(t.len(), 1);
        assert!(t[0].visible_fraction > 0.95, "{}", t[0].visible_fraction);
        let bb = t[0].visible_box.unwrap();
        let i = ((bb[1] + bb[3]) / 2 * 320 + (bb[0] + bb[2]) / 2) as usize;
        assert!(t[0].mask_pixels.contains(&(i as u32)));
        assert_ne!(f.as_raw(), s.background().as_raw());
        // A far vehicle whose silhouette lies across the bridge rows is partly hidden.
        let zb = s.ground_z_at_row(0.33 * 240.0);
        let (_, t2) = s.render(&[car(zb, 1)], 0, false);
        assert!(t2[0].visible_fraction < 0.7, "{}", t2[0].visible_fraction);
    }
}
