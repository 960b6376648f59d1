//! A static camera looking at a dynamic background — waving foliage, rippling
//! water with sparkles, optional illumination flicker — with walking actors
//! and exact per-pixel actor masks (thesis §4.3.4–4.3.5: the classic case
//! where background subtraction must not mark moving background as
//! foreground).
//!
//! Layout of every frame (fractions of the height): sky above `0.12`; a
//! hedge of leaves over the left `0.68` of the width from `0.12` to `0.62`
//! (static textured wall on the right); a canal of water from `0.62` to
//! `0.78`; a textured path below. Leaves are a thresholded noise pattern
//! sampled through a smooth, time-varying displacement (the wind), so a
//! pixel switches between leaf and gap colours; water is a sum of moving
//! sines with bright sparkles at the ripple crests. Actors are articulated
//! stick figures (torso, head, swinging legs and arms) walking along the
//! path, their bodies in front of the hedge and the water; one may pause
//! for a stretch of the clip. A pixel is an actor pixel exactly when its
//! centre is inside an actor shape (no anti-aliasing), so the masks are
//! exact. Everything is a pure function of the params and the seed.

use rayon::prelude::*;
use vsynth_core::geometry::BinaryMask;
use vsynth_core::{CoreError, Frame};

/// Parameters of [`render`].
#[derive(Debug, Clone, PartialEq)]
pub struct DynamicBgParams {
    pub width: u32,
    pub height: u32,
    pub frames: usize,
    pub fps: f64,
    pub seed: u64,
    /// Waving foliage in the hedge region (otherwise a static leaf pattern).
    pub foliage: bool,
    /// Wind displacement amplitude of the leaves, pixels at 320×180.
    pub foliage_amplitude: f64,
    /// Rippling water with sparkles in the canal (otherwise still water).
    pub water: bool,
    /// Relative amplitude of a global illumination flicker (0 = none; e.g.
    /// 0.08 = ±8 % gain changing from frame to frame).
    pub flicker: f64,
    /// Walking actors.
    pub actors: usize,
    /// The first actor stops in the middle of the path for this fraction of
    /// the clip (0 = everybody keeps walking).
    pub linger: f64,
    /// Standard deviation of the sensor noise, 0..255 units.
    pub noise_sigma: f64,
}

impl Default for DynamicBgParams {
    fn default() -> Self {
        Self {
            width: 320,
            height: 180,
            frames: 120,
            fps: 25.0,
            seed: 1,
            foliage: true,
            foliage_amplitude: 3.0,
            water: true,
            flicker: 0.0,
            actors: 3,
            linger: 0.3,
            noise_sigma: 2.0,
        }
    }
}

impl DynamicBgParams {
    /// Bounds of the settings.
    pub fn validate(&self) -> Result<(), CoreError> {
        let bad = |field: &str, expected: &str| CoreError::invalid(field, expected, "out of range");
        if !(32..=4096).contains(&self.width) || !(32..=4096).contains(&self.height) {
            return Err(bad("width/height", "32..=4096"));
        }
        if !(2..=10_000).contains(&self.frames) {
            return Err(bad("frames", "2..=10000"));
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(bad("fps", "> 0"));
        }
        if !(self.flicker.is_finite() && (0.0..0.5).contains(&self.flicker)) {
            return Err(bad("flicker", "0 ≤ flicker < 0.5"));
        }
        if !(self.linger.is_finite() && (0.0..0.8).contains(&self.linger)) {
            return Err(bad("linger", "0 ≤ linger < 0.8"));
        }
        if !(self.noise_sigma.is_finite() && (0.0..=50.0).contains(&self.noise_sigma)) {
            return Err(bad("noise_sigma", "0..=50"));
        }
        if !(self.foliage_amplitude.is_finite() && (0.0..=20.0).contains(&self.foliage_amplitude)) {
            return Err(bad("foliage_amplitude", "0..=20"));
        }
        if self.actors > 16 {
            return Err(bad("actors", "≤ 16"));
        }
        Ok(())
    }
}

/// The rendered clip and its truth.
#[derive(Debug, Clone)]
pub struct DynamicBgScene {
    pub params: DynamicBgParams,
    /// Frames with actors, dynamic background, flicker and noise.
    pub frames: Vec<Frame>,
    /// Per frame, exactly the pixels an actor covers.
    pub fg_masks: Vec<BinaryMask>,
    /// Pixels of dynamic background (hedge and canal when animated).
    pub dynamic_mask: BinaryMask,
    /// Per frame, the illumination gain applied (1 without flicker).
    pub gains: Vec<f64>,
}

/// One walking actor.
#[derive(Debug, Clone, Copy)]
struct Actor {
    /// Start x (pixels at the frame's scale), speed px/frame (signed).
    x0: f64,
    speed: f64,
    /// Feet y.
    feet: f64,
    /// Body height.
    size: f64,
    shirt: [f32; 3],
    trousers: [f32; 3],
    skin: [f32; 3],
    phase: f64,
    /// Frames `[from, to)` during which the actor stands still.
    pause: (f64, f64),
}

impl Actor {
    /// Horizontal position and walk cycle (radians) at frame `t`.
    fn state(&self, t: f64) -> (f64, f64) {
        let (a, b) = self.pause;
        let walked = if t < a {
            t
        } else if t < b {
            a
        } else {
            t - (b - a)
        };
        let x = self.x0 + self.speed * walked;
        let stride = self.size * 0.45;
        (
            x,
            self.phase + walked * self.speed.abs() / stride * std::f64::consts::PI,
        )
    }

    /// Colour of the actor at pixel centre (px, py) at frame `t`, if covered.
    fn shade(&self, t: f64, px: f64, py: f64) -> Option<[f32; 3]> {
        let (x, cyc) = self.state(t);
        let s = self.size;
        let hip = [x, self.feet - 0.47 * s];
        let neck = [x, self.feet - 0.80 * s];
        let head = [x, self.feet - 0.90 * s];
        if py < self.feet - s - 2.0 || py > self.feet + 2.0 || (px - x).abs() > 0.5 * s {
            return None;
        }
        let swing = 0.45 * cyc.sin();
        let limb = |base: [f64; 2], len: f64, ang: f64| -> [f64; 2] {
            [base[0] + len * ang.sin(), base[1] + len * ang.cos()]
        };
        // Head (skin), torso (shirt), arms (shirt), legs (trousers).
        if (px - head[0]).powi(2) + (py - head[1]).powi(2) <= (0.085 * s).powi(2) {
            return Some(self.skin);
        }
        let torso_w = 0.10 * s;
        if (px - x).abs() <= torso_w && py >= neck[1] && py <= hip[1] {
            let stripe = ((py - neck[1]) / (0.06 * s)).floor() as i64 % 2 == 0;
            let k = if stripe { 1.0 } else { 0.82 };
            return Some(self.shirt.map(|c| c * k));
        }
        let shoulder = [x, neck[1] + 0.03 * s];
        for ang in [swing, -swing] {
            let hand = limb(shoulder, 0.33 * s, ang * 0.8);
            if seg_dist(px, py, shoulder, hand) <= 0.035 * s {
                return Some(self.shirt.map(|c| c * 0.9));
            }
        }
        for ang in [swing, -swing] {
            let foot = limb(hip, 0.47 * s, ang);
            if seg_dist(px, py, hip, foot) <= 0.05 * s {
                return Some(self.trousers);
            }
        }
        None
    }
}

fn seg_dist(px: f64, py: f64, a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = (dx * dx + dy * dy).max(1e-12);
    let t = (((px - a[0]) * dx + (py - a[1]) * dy) / l2).clamp(0.0, 1.0);
    ((px - a[0] - t * dx).powi(2) + (py - a[1] - t * dy).powi(2)).sqrt()
}

fn hash(a: u64, b: u64, c: u64) -> u64 {
    let mut h = a.wrapping_mul(0x9e37_79b9_7f4a_7c15)
        ^ b.wrapping_mul(0xbf58_476d_1ce4_e5b9)
        ^ c.wrapping_mul(0x94d0_49bb_1331_11eb);
    h ^= h >> 31;
    h = h.wrapping_mul(0xd6e8_feb8_6659_fd93);
    h ^= h >> 32;
    h
}

fn unit(h: u64) -> f64 {
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Approximately standard normal (sum of four uniforms).
fn gauss(h: u64) -> f64 {
    let s: f64 = (0..4).map(|k| unit(hash(h, k, 77))).sum();
    (s - 2.0) * 1.732
}

/// Smooth value noise in [0, 1].
fn value_noise(x: f64, y: f64, seed: u64) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let g = |i: f64, j: f64| unit(hash(i as i64 as u64, j as i64 as u64, seed));
    let top = g(x0, y0) * (1.0 - sx) + g(x0 + 1.0, y0) * sx;
    let bot = g(x0, y0 + 1.0) * (1.0 - sx) + g(x0 + 1.0, y0 + 1.0) * sx;
    top * (1.0 - sy) + bot * sy
}

struct World {
    p: DynamicBgParams,
    /// Scale of the layout relative to 320×180.
    k: f64,
    actors: Vec<Actor>,
}

impl World {
    fn new(p: &DynamicBgParams) -> Self {
        let (w, h) = (p.width as f64, p.height as f64);
        let k = h / 180.0;
        let palette: [[f32; 3]; 6] = [
            [0.80, 0.15, 0.15],
            [0.15, 0.25, 0.75],
            [0.90, 0.75, 0.15],
            [0.85, 0.45, 0.75],
            [0.95, 0.95, 0.95],
            [0.25, 0.75, 0.85],
        ];
        let n = p.frames as f64;
        let actors = (0..p.actors)
            .map(|a| {
                let r = |c: u64| unit(hash(p.seed, a as u64, c));
                let size = h * (0.46 + 0.08 * r(1));
                let right = a % 2 == 0;
                // Cross the frame (plus the actor's width) over 70–100 % of the clip.
                let span = w + size;
                let speed = span / (n * (0.7 + 0.3 * r(2)));
                let start = -0.5 * size - r(3) * 0.25 * w;
                let pause = if a == 0 && p.linger > 0.0 {
                    let len = p.linger * n;
                    // Stop when the actor reaches about 40 % of the width.
                    let at = ((0.4 * w - start) / speed).clamp(0.0, n);
                    (at, at + len)
                } else {
                    (f64::MAX, f64::MAX)
                };
                let speed = speed * (1.0 + p.linger);
                let (x0, speed) = if right {
                    (start, speed)
                } else {
                    (w - start, -speed)
                };
                Actor {
                    x0,
                    speed,
                    feet: h * (0.93 + 0.05 * r(4)),
                    size,
                    shirt: palette[(hash(p.seed, a as u64, 5) % 6) as usize],
                    trousers: [0.12 + 0.1 * r(6) as f32, 0.1, 0.15 + 0.2 * r(7) as f32],
                    skin: [0.85, 0.62, 0.48],
                    phase: r(8) * std::f64::consts::TAU,
                    pause,
                }
            })
            .collect();
        Self {
            p: p.clone(),
            k,
            actors,
        }
    }

    fn hedge(&self, x: f64, y: f64) -> bool {
        let (w, h) = (self.p.width as f64, self.p.height as f64);
        x < 0.68 * w && y >= 0.12 * h && y < 0.62 * h
    }

    fn canal(&self, y: f64) -> bool {
        let h = self.p.height as f64;
        y >= 0.62 * h && y < 0.78 * h
    }

    /// Background colour (0..1) at pixel (x, y), frame time `t`.
    fn background(&self, x: f64, y: f64, t: f64) -> [f32; 3] {
        let (w, h) = (self.p.width as f64, self.p.height as f64);
        let k = self.k;
        let secs = t / self.p.fps;
        let seed = self.p.seed;
        if self.hedge(x, y) {
            // Wind: smooth displacement, stronger at the top of the hedge.
            let (mut dx, mut dy) = (0.0, 0.0);
            if self.p.foliage {
                let a = self.p.foliage_amplitude * k * (1.2 - (y / h - 0.12) / 0.5 * 0.6);
                dx = a
                    * ((6.3 * secs + 0.045 * x / k + 0.02 * y / k).sin()
                        + 0.5 * (9.7 * secs + 0.09 * y / k + 1.3).sin());
                dy = 0.5 * a * (8.1 * secs + 0.06 * x / k + 0.7).sin();
            }
            let (u, v) = ((x + dx) / k, (y + dy) / k);
            let leaf = value_noise(u / 4.0, v / 4.0, seed ^ 11) * 0.7
                + value_noise(u / 1.7, v / 1.7, seed ^ 12) * 0.3;
            if leaf > 0.5 {
                let tone = value_noise(u / 2.5, v / 2.5, seed ^ 13) as f32;
                return [0.10 + 0.15 * tone, 0.35 + 0.35 * tone, 0.08 + 0.12 * tone];
            }
            // Gaps between the leaves: shadowed branches.
            return [0.20, 0.17, 0.10];
        }
        if y < 0.62 * h && y >= 0.12 * h {
            // Wall: bricks.
            let (bx, by) = (x / (12.0 * k), y / (6.0 * k));
            let row = by.floor();
            let bxs = bx + 0.5 * (row as i64 % 2) as f64;
            let mortar = bxs.fract() < 0.1 || by.fract() < 0.15;
            let n = value_noise(x / (3.0 * k), y / (3.0 * k), seed ^ 21) as f32;
            return if mortar {
                [0.72, 0.70, 0.66]
            } else {
                [0.55 + 0.15 * n, 0.28 + 0.08 * n, 0.20 + 0.05 * n]
            };
        }
        if y < 0.12 * h {
            let g = (y / (0.12 * h)) as f32;
            return [0.55 + 0.2 * g, 0.70 + 0.15 * g, 0.95];
        }
        if self.canal(y) {
            let (u, v) = (x / k, y / k);
            let (a, sparkle) = if self.p.water {
                let a = (0.21 * u + 0.5 * v + 2.7 * secs).sin()
                    + 0.7 * (0.13 * u - 0.37 * v - 3.3 * secs).sin()
                    + 0.5 * (0.41 * u + 0.23 * v + 4.1 * secs).sin();
                (a, a > 1.75)
            } else {
                (0.0, false)
            };
            if sparkle {
                return [0.85, 0.9, 0.95];
            }
            let s = (0.5 + 0.25 * a / 2.2) as f32;
            return [0.08 + 0.12 * s, 0.22 + 0.25 * s, 0.35 + 0.35 * s];
        }
        // Path: gravel.
        let n = value_noise(x / (2.0 * k), y / (2.0 * k), seed ^ 31) as f32;
        let m = value_noise(x / (9.0 * k), y / (5.0 * k), seed ^ 32) as f32;
        let _ = w;
        [
            0.45 + 0.2 * n + 0.1 * m,
            0.42 + 0.18 * n + 0.1 * m,
            0.36 + 0.15 * n + 0.08 * m,
        ]
    }

    fn gain(&self, i: usize) -> f64 {
        if self.p.flicker == 0.0 {
            return 1.0;
        }
        let t = i as f64;
        let f = 0.6 * (2.0 * std::f64::consts::PI * 0.13 * t).sin()
            + 0.4 * (2.0 * unit(hash(self.p.seed, i as u64, 99)) - 1.0);
        1.0 + self.p.flicker * f
    }

    fn frame(&self, i: usize) -> (Frame, BinaryMask) {
        let (w, h) = (self.p.width as usize, self.p.height as usize);
        let t = i as f64;
        let gain = self.gain(i) as f32;
        let sigma = self.p.noise_sigma;
        let seed = self.p.seed;
        let mut buf = vec![0u8; 3 * w * h];
        let mut mask = vec![false; w * h];
        buf.par_chunks_mut(3 * w)
            .zip(mask.par_chunks_mut(w))
            .enumerate()
            .for_each(|(y, (row, mrow))| {
                for x in 0..w {
                    let (px, py) = (x as f64, y as f64);
                    // Later actors walk in front of earlier ones.
                    let fg = self.actors.iter().rev().find_map(|a| a.shade(t, px, py));
                    mrow[x] = fg.is_some();
                    let c = fg.unwrap_or_else(|| self.background(px, py, t));
                    for ch in 0..3 {
                        let n = if sigma > 0.0 {
                            sigma
                                * gauss(hash(
                                    seed ^ 0x5eed,
                                    (i as u64) << 32 | (y as u64) << 16 | x as u64,
                                    ch as u64,
                                ))
                        } else {
                            0.0
                        };
                        let v = c[ch] * gain * 255.0 + n as f32;
                        row[3 * x + ch] = v.round().clamp(0.0, 255.0) as u8;
                    }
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
}

/// Render the clip with its exact actor masks.
pub fn render(params: &DynamicBgParams) -> Result<DynamicBgScene, CoreError> {
    params.validate()?;
    let world = World::new(params);
    let (frames, fg_masks): (Vec<Frame>, Vec<BinaryMask>) =
        (0..params.frames).map(|i| world.frame(i)).unzip();
    let (w, h) = (params.width as usize, params.height as usize);
    let dynamic_mask = BinaryMask::from_fn(w, h, |x, y| {
        let (x, y) = (x as f64, y as f64);
        (params.foliage && world.hedge(x, y)) || (params.water && world.canal(y))
    });
    let gains = (0..params.frames).map(|i| world.gain(i)).collect();
    Ok(DynamicBgScene {
        params: params.clone(),
        frames,
        fg_masks,
        dynamic_mask,
        gains,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> DynamicBgParams {
        DynamicBgParams {
            width: 160,
            height: 90,
            frames: 40,
            ..DynamicBgParams::default()
        }
    }

    #[test]
    fn the_masks_cover_exactly_the_pixels_that_differ_from_the_empty_scene() {
        let p = DynamicBgParams {
            noise_sigma: 0.0,
            ..small()
        };
        let with = render(&p).unwrap();
        let without = render(&DynamicBgParams { actors: 0, ..p }).unwrap();
        let mut covered = 0;
        for i in 0..with.frames.len() {
            let m = &with.fg_masks[i];
            covered += m.count();
            for y in 0..m.height {
                for x in 0..m.width {
                    let (a, b) = (
                        with.frames[i].get_pixel(x as u32, y as u32),
                        without.frames[i].get_pixel(x as u32, y as u32),
                    );
                    if !m.get(x, y) {
                        assert_eq!(a, b, "frame {i} ({x}, {y}) outside the mask");
                    }
                }
            }
            assert!(without.fg_masks[i].count() == 0);
        }
        // The actors are there, in front of the dynamic background too.
        assert!(covered > 40 * 200, "{covered}");
        let over_dynamic: usize = with
            .fg_masks
            .iter()
            .map(|m| {
                m.data
                    .iter()
                    .zip(&with.dynamic_mask.data)
                    .filter(|(a, b)| **a && **b)
                    .count()
            })
            .sum();
        assert!(over_dynamic > covered / 4, "{over_dynamic} of {covered}");
    }

    #[test]
    fn foliage_and_water_move_and_the_rest_of_the_background_does_not() {
        let p = DynamicBgParams {
            noise_sigma: 0.0,
            actors: 0,
            ..small()
        };
        let s = render(&p).unwrap();
        let (mut dyn_changed, mut static_changed) = (0usize, 0usize);
        let (a, b) = (&s.frames[3], &s.frames[11]);
        for y in 0..90u32 {
            for x in 0..160u32 {
                if a.get_pixel(x, y) != b.get_pixel(x, y) {
                    if s.dynamic_mask.get(x as usize, y as usize) {
                        dyn_changed += 1;
                    } else {
                        static_changed += 1;
                    }
                }
            }
        }
        assert_eq!(static_changed, 0);
        assert!(dyn_changed > s.dynamic_mask.count() / 4, "{dyn_changed}");
        // Without animation nothing moves and nothing is dynamic.
        let still = render(&DynamicBgParams {
            foliage: false,
            water: false,
            ..p
        })
        .unwrap();
        assert_eq!(still.frames[3], still.frames[11]);
        assert_eq!(still.dynamic_mask.count(), 0);
    }

    #[test]
    fn flicker_changes_the_gain_and_the_lingering_actor_stands_still() {
        let s = render(&DynamicBgParams {
            flicker: 0.1,
            ..small()
        })
        .unwrap();
        let spread = s.gains.iter().cloned().fold(f64::MIN, f64::max)
            - s.gains.iter().cloned().fold(f64::MAX, f64::min);
        assert!(spread > 0.05, "{:?}", s.gains);
        let w = World::new(&s.params);
        let (a, b) = w.actors[0].pause;
        assert!(b - a > 0.25 * 40.0 && a < 40.0, "{a} {b}");
        let mid = (a + 1.0) as usize;
        assert!(s.fg_masks[mid].count() > 0);
        assert_eq!(w.actors[0].state(a + 1.0).0, w.actors[0].state(b - 1.0).0);
        assert!(render(&DynamicBgParams {
            flicker: 0.7,
            ..small()
        })
        .is_err());
    }
}
