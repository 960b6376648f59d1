//! A camera panning back and forth over a flat world with dynamic texture —
//! rippling water, a turning wheel and swaying foliage — with the exact
//! truth of the *whole* world at every time, including what the camera did
//! not see (ground truth for the augmented panoramic video, thesis §4.3.5–4.3.6).
//!
//! # Model
//! The world is `world_width × height` pixels; frame `t` is the window
//! `x ∈ [offset(t), offset(t) + width)` of the world at time `t`, plus
//! sensor noise. The offset sweeps `0 → world_width − width → 0` `sweeps`
//! times over the clip (a triangle wave), so every part of the world is
//! seen for a while and then not seen for a while.
//!
//! # Conventions (stable API)
//! * `homographies[t]` maps frame-`t` pixels to reference (frame 0) pixels:
//!   a translation by `(offset(t), 0)`; frame 0 has offset 0, so reference
//!   pixels are world pixels.
//! * [`DynamicPan::truth`]`(t)` is the noise-free world at time `t`;
//!   [`DynamicPan::dynamic_mask`] marks the water, wheel and foliage pixels.
//! * Every dynamic element is periodic in time with period `period_frames`,
//!   so frame `s` shows a region at the right phase for time `t` exactly
//!   when `s ≡ t (mod period_frames)`.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use vsynth_core::geometry::BinaryMask;
use vsynth_core::{CoreError, Frame};

/// Parameters of the panning scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DynamicPanParams {
    /// Frame width in pixels (16..=4096, < `world_width`).
    pub width: u32,
    /// Frame (and world) height in pixels (16..=4096).
    pub height: u32,
    /// World width in pixels (> `width`, ≤ 16384).
    pub world_width: u32,
    /// Number of frames (2..=100000).
    pub frames: usize,
    /// Back-and-forth sweeps of the camera over the clip (0.5..=100).
    pub sweeps: f64,
    /// Period of the dynamic texture in frames (2..=10000).
    pub period_frames: usize,
    /// Seed of the static texture and the noise.
    pub seed: u64,
    /// Standard deviation of additive sensor noise in 8-bit levels (0..=50).
    pub noise_sigma: f64,
}

impl Default for DynamicPanParams {
    fn default() -> Self {
        Self {
            width: 96,
            height: 64,
            world_width: 256,
            frames: 160,
            sweeps: 1.0,
            period_frames: 20,
            seed: 1,
            noise_sigma: 1.0,
        }
    }
}

impl DynamicPanParams {
    /// Check every field; the error names the offending one.
    pub fn validate(&self) -> Result<(), CoreError> {
        if !(16..=4096).contains(&self.width) {
            return Err(CoreError::invalid("width", "16..=4096", self.width));
        }
        if !(16..=4096).contains(&self.height) {
            return Err(CoreError::invalid("height", "16..=4096", self.height));
        }
        if self.world_width <= self.width || self.world_width > 16384 {
            return Err(CoreError::invalid(
                "world_width",
                format!("{}..=16384", self.width + 1),
                self.world_width,
            ));
        }
        if !(2..=100_000).contains(&self.frames) {
            return Err(CoreError::invalid("frames", "2..=100000", self.frames));
        }
        if !(2..=10_000).contains(&self.period_frames) {
            return Err(CoreError::invalid(
                "period_frames",
                "2..=10000",
                self.period_frames,
            ));
        }
        for (name, v, lo, hi) in [
            ("sweeps", self.sweeps, 0.5, 100.0),
            ("noise_sigma", self.noise_sigma, 0.0, 50.0),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(CoreError::invalid(name, format!("{lo}..={hi}"), v));
            }
        }
        Ok(())
    }
}

/// Which dynamic element a world pixel belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Element {
    Static,
    Water,
    Wheel,
    Foliage,
}

/// The scene: parameters, layout and exact truth on demand.
#[derive(Debug, Clone)]
pub struct DynamicPan {
    params: DynamicPanParams,
    /// Frame → reference (= world) homographies.
    pub homographies: Vec<nalgebra::Matrix3<f64>>,
    dynamic: BinaryMask,
    wheel: (f64, f64, f64),
    water: [f64; 4],
    foliage: [f64; 4],
}

impl DynamicPan {
    /// Lay out the world for `params`.
    pub fn new(params: &DynamicPanParams) -> Result<Self, CoreError> {
        params.validate()?;
        let (ww, h) = (params.world_width as f64, params.height as f64);
        let homographies = (0..params.frames)
            .map(|t| {
                let o = Self::offset_of(params, t);
                nalgebra::Matrix3::new(1.0, 0.0, o, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
            })
            .collect();
        let mut s = Self {
            params: params.clone(),
            homographies,
            dynamic: BinaryMask::new(params.world_width as usize, params.height as usize, false),
            wheel: (0.5 * ww, 0.4 * h, 0.28 * h),
            water: [0.06 * ww, 0.62 * h, 0.4 * ww, h],
            foliage: [0.7 * ww, 0.0, 0.95 * ww, 0.55 * h],
        };
        for y in 0..params.height as usize {
            for x in 0..params.world_width as usize {
                let d = s.element(x as f64, y as f64) != Element::Static;
                s.dynamic.set(x, y, d);
            }
        }
        Ok(s)
    }

    fn offset_of(p: &DynamicPanParams, t: usize) -> f64 {
        let span = (p.world_width - p.width) as f64;
        let phase = (t as f64 * p.sweeps / (p.frames - 1) as f64).fract();
        let tri = if phase < 0.5 {
            2.0 * phase
        } else {
            2.0 - 2.0 * phase
        };
        // Whole sweeps end back at 0 (fract of an integer is 0).
        let tri = if t + 1 == p.frames && p.sweeps.fract() == 0.0 {
            0.0
        } else {
            tri
        };
        (span * tri).round()
    }

    /// The parameters.
    pub fn params(&self) -> &DynamicPanParams {
        &self.params
    }

    /// World x of frame `t`'s left column (reference = world coordinates).
    pub fn offset(&self, t: usize) -> f64 {
        Self::offset_of(&self.params, t)
    }

    /// World pixels of the water, the wheel and the foliage.
    pub fn dynamic_mask(&self) -> &BinaryMask {
        &self.dynamic
    }

    fn element(&self, x: f64, y: f64) -> Element {
        let inside = |r: &[f64; 4]| x >= r[0] && x < r[2] && y >= r[1] && y < r[3];
        let (cx, cy, r) = self.wheel;
        if (x - cx).hypot(y - cy) <= r {
            Element::Wheel
        } else if inside(&self.water) {
            Element::Water
        } else if inside(&self.foliage) {
            Element::Foliage
        } else {
            Element::Static
        }
    }

    /// Noise-free colour (0..255) of world pixel `(x, y)` at time `t`.
    fn colour(&self, x: f64, y: f64, t: usize) -> [f64; 3] {
        let seed = self.params.seed as u32;
        let ph = TAU * (t % self.params.period_frames) as f64 / self.params.period_frames as f64;
        match self.element(x, y) {
            Element::Static => {
                let (bx, by) = ((x / 14.0).floor() as i64, (y / 10.0).floor() as i64);
                let h = hash3(bx as u32, by as u32, seed);
                let base = [
                    60.0 + 120.0 * unit(h),
                    60.0 + 120.0 * unit(h >> 8),
                    60.0 + 120.0 * unit(h >> 16),
                ];
                let n = 30.0 * (value_noise(x / 5.0, y / 5.0, seed ^ 0x51) - 0.5);
                let window = (x % 14.0 > 4.0 && x % 14.0 < 9.0 && y % 10.0 > 3.0 && y % 10.0 < 7.0)
                    as u8 as f64;
                base.map(|b| b + n - 40.0 * window)
            }
            Element::Water => {
                let w = 0.5 * (TAU * x / 23.0 + ph).sin() * (TAU * y / 11.0 - 2.0 * ph).cos()
                    + 0.5 * (TAU * (x + 2.0 * y) / 37.0 - ph).sin();
                [30.0 + 40.0 * w, 90.0 + 50.0 * w, 170.0 + 60.0 * w]
            }
            Element::Wheel => {
                let (cx, cy, r) = self.wheel;
                let (dx, dy) = (x - cx, y - cy);
                let d = dx.hypot(dy);
                let spokes = 6.0;
                // A turn of one spoke spacing per period: periodic in t.
                let a = dy.atan2(dx) * spokes - ph;
                let spoke = (0.5 + 0.5 * a.cos()).powi(4);
                let rim = ((d - 0.85 * r).abs() < 0.12 * r) as u8 as f64;
                let v = (40.0 + 200.0 * spoke).max(220.0 * rim);
                [v, 0.8 * v, 0.5 * v]
            }
            Element::Foliage => {
                let sway = 2.5 * (ph + y / 9.0).sin();
                let n = value_noise((x + sway) / 3.0, y / 3.0, seed ^ 0xf0);
                let m = value_noise((x - 0.6 * sway) / 7.0, y / 7.0, seed ^ 0x0f);
                [
                    20.0 + 60.0 * n,
                    70.0 + 120.0 * (0.6 * n + 0.4 * m),
                    20.0 + 40.0 * m,
                ]
            }
        }
    }

    /// The noise-free whole world at time `t` (`world_width × height`).
    pub fn truth(&self, t: usize) -> Frame {
        let (w, h) = (self.params.world_width, self.params.height);
        let mut img = Frame::new(w, h);
        img.as_mut()
            .par_chunks_mut(3 * w as usize)
            .enumerate()
            .for_each(|(y, row)| {
                for x in 0..w as usize {
                    let c = self.colour(x as f64, y as f64, t);
                    for k in 0..3 {
                        row[3 * x + k] = c[k].round().clamp(0.0, 255.0) as u8;
                    }
                }
            });
        img
    }

    /// Frame `t` as filmed (with sensor noise).
    pub fn frame(&self, t: usize) -> Result<Frame, CoreError> {
        if t >= self.params.frames {
            return Err(CoreError::FrameOutOfRange {
                index: t as u64,
                count: self.params.frames as u64,
            });
        }
        let o = self.offset(t);
        let (w, h) = (self.params.width, self.params.height);
        let sigma = self.params.noise_sigma;
        let seed = self.params.seed as u32;
        Ok(Frame::from_fn(w, h, |x, y| {
            let wx = x as f64 + o;
            let c = self.colour(wx, y as f64, t);
            let mut p = [0u8; 3];
            for k in 0..3 {
                let n = sigma * gauss(hash3(wx as u32 * 3 + k as u32, y, seed ^ (t as u32 * 7919)));
                p[k] = (c[k] + n).round().clamp(0.0, 255.0) as u8;
            }
            image::Rgb(p)
        }))
    }

    /// Every frame (rendered in parallel).
    pub fn frames(&self) -> Result<Vec<Frame>, CoreError> {
        (0..self.params.frames)
            .into_par_iter()
            .map(|t| self.frame(t))
            .collect()
    }
}

fn hash3(a: u32, b: u32, c: u32) -> u32 {
    let mut h = a
        .wrapping_mul(0x9E37_79B1)
        .wrapping_add(b.wrapping_mul(0x85EB_CA77))
        .wrapping_add(c.wrapping_mul(0xC2B2_AE3D));
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297A_2D39);
    h ^ (h >> 15)
}

fn unit(h: u32) -> f64 {
    (h & 0xff) as f64 / 255.0
}

/// Roughly standard normal from a hash (sum of four uniforms, rescaled).
fn gauss(h: u32) -> f64 {
    let s: f64 = (0..4).map(|k| ((h >> (8 * k)) & 0xff) as f64 / 255.0).sum();
    (s - 2.0) * (3.0f64).sqrt()
}

/// Smooth value noise in [0, 1].
fn value_noise(x: f64, y: f64, seed: u32) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let v = |i: f64, j: f64| unit(hash3((x0 + i) as i64 as u32, (y0 + j) as i64 as u32, seed));
    let top = v(0.0, 0.0) * (1.0 - sx) + v(1.0, 0.0) * sx;
    let bot = v(0.0, 1.0) * (1.0 - sx) + v(1.0, 1.0) * sx;
    top * (1.0 - sy) + bot * sy
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_the_truth_seen_through_the_panning_window() {
        let p = DynamicPanParams {
            noise_sigma: 0.0,
            ..DynamicPanParams::default()
        };
        let s = DynamicPan::new(&p).unwrap();
        assert_eq!(s.offset(0), 0.0);
        assert_eq!(s.offset(p.frames - 1), 0.0);
        let far = s.offset(p.frames / 2);
        assert!(far > 150.0, "{far}");
        for t in [0, 37, 80, 159] {
            let (f, w) = (s.frame(t).unwrap(), s.truth(t));
            let o = s.offset(t) as u32;
            assert_eq!(s.homographies[t][(0, 2)], o as f64);
            for y in 0..p.height {
                for x in 0..p.width {
                    assert_eq!(f.get_pixel(x, y), w.get_pixel(x + o, y), "t {t} ({x}, {y})");
                }
            }
        }
        assert!(s.frame(p.frames).is_err());
    }

    #[test]
    fn dynamic_elements_move_periodically_and_static_pixels_never_change() {
        let p = DynamicPanParams::default();
        let s = DynamicPan::new(&p).unwrap();
        let (a, b, c) = (s.truth(3), s.truth(4), s.truth(3 + p.period_frames));
        let m = s.dynamic_mask();
        let (mut moved, mut dyn_px) = (0usize, 0usize);
        for y in 0..p.height {
            for x in 0..p.world_width {
                let d = m.get(x as usize, y as usize);
                assert_eq!(a.get_pixel(x, y), c.get_pixel(x, y), "period ({x}, {y})");
                if d {
                    dyn_px += 1;
                    moved += (a.get_pixel(x, y) != b.get_pixel(x, y)) as usize;
                } else {
                    assert_eq!(a.get_pixel(x, y), b.get_pixel(x, y), "static ({x}, {y})");
                }
            }
        }
        let total = (p.height * p.world_width) as usize;
        assert!(dyn_px > total / 8 && dyn_px < total / 2, "{dyn_px}/{total}");
        assert!(moved > dyn_px / 2, "{moved}/{dyn_px} dynamic pixels moved");
    }

    #[test]
    fn bad_parameters_name_their_field() {
        let bad = |p: DynamicPanParams| match p.validate() {
            Err(CoreError::InvalidInput { field, .. }) => field,
            other => panic!("{other:?}"),
        };
        let d = DynamicPanParams::default();
        assert_eq!(
            bad(DynamicPanParams {
                world_width: 90,
                ..d.clone()
            }),
            "world_width"
        );
        assert_eq!(
            bad(DynamicPanParams {
                period_frames: 1,
                ..d.clone()
            }),
            "period_frames"
        );
        assert_eq!(bad(DynamicPanParams { sweeps: 0.0, ..d }), "sweeps");
    }
}
