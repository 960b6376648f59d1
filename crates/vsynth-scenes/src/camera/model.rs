//! The camera scene's world model: the camera path (pan, tilt, roll and
//! zoom about the optical centre, so that every two frames are related by a
//! homography, thesis §4.3.2), the world texture on the sphere of
//! directions, the actors and the dynamic elements (pond, wheel, parallax
//! poles), and [`CameraWorld`], which holds them with the exact homographies.

use nalgebra::{Matrix3, Rotation3, Vector3};
use rayon::prelude::*;
use vsynth_core::geometry::BinaryMask;
use vsynth_core::imgproc::sample_rgb_grid;
use vsynth_core::{CoreError, Frame};

use super::params::CameraSceneParams;
use super::render::MosaicBackground;

/// `[[1,0,tx],[0,1,ty],[0,0,1]]`.
pub fn translation(t: [f64; 2]) -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, t[0], 0.0, 1.0, t[1], 0.0, 0.0, 1.0)
}

#[derive(Debug, Clone, Copy)]
pub(super) struct Cam {
    pub(super) k: Matrix3<f64>,
    pub(super) r: Rotation3<f64>,
    /// Pan phase in -1..1 (drives the parallax of the near poles).
    pub(super) pan_phase: f64,
}

#[derive(Debug, Clone)]
pub(super) struct Actor {
    start: [f64; 2],
    /// Texels per frame.
    velocity: [f64; 2],
    radii: [f64; 2],
    colors: [[f32; 3]; 2],
    /// Frame range during which the actor stands still.
    still: Option<(f64, f64)>,
}

impl Actor {
    pub(super) fn position(&self, t: f64) -> [f64; 2] {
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
        sample_rgb_grid(&self.data, self.w, self.h, u - self.u0, v - self.v0)
    }
}

/// The scene, ready to render any frame on demand.
#[derive(Debug, Clone)]
pub struct CameraWorld {
    pub(super) params: CameraSceneParams,
    pub(super) f_ref: f64,
    pub(super) cams: Vec<Cam>,
    pub(super) homographies: Vec<Matrix3<f64>>,
    texture: Texture,
    pub(super) actors: Vec<Actor>,
    /// Pond ellipse (centre, radii) and wheel (centre, radius), in texels.
    pond: ([f64; 2], [f64; 2]),
    wheel: ([f64; 2], f64),
    /// Pole u positions and half width.
    poles: Vec<f64>,
    pole_half_width: f64,
    pub(super) background: MosaicBackground,
    pub(super) dynamic_mask: BinaryMask,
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
}

impl CameraWorld {
    /// Colour of world direction `d` at (fractional) frame time `t`, and
    /// whether an actor covers it. `pan_phase` drives the pole parallax.
    pub(super) fn shade(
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

    pub(super) fn is_dynamic(&self, u: f64, v: f64) -> bool {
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
}

/// Camera at fractional frame time `t`.
pub(super) fn camera_at(p: &CameraSceneParams, f_ref: f64, t: f64) -> Cam {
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

/// Texel coordinates of a world direction (`u` right, `v` down): `f_ref`
/// times the unit direction's x and y.
/// (Cheaper than azimuth/elevation and injective on the front hemisphere.)
pub(super) fn angular(d: &Vector3<f64>, f_ref: f64) -> (f64, f64) {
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

pub(super) fn hash3(a: u32, b: u32, c: u32) -> u32 {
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
pub(super) fn gauss(h: u32) -> f32 {
    let a = unit(h)
        + unit(h.rotate_left(8) ^ 0x5bd1_e995)
        + unit(h.rotate_left(16).wrapping_mul(0x9e37_79b9))
        + unit(h.rotate_left(24) ^ 0x85eb_ca6b);
    (a - 2.0) * 1.732
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::params::tests::small;
    use vsynth_core::homography::apply;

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
}
