//! Rendering the camera scene: each frame through the lens with motion blur
//! and sensor noise, its foreground (actor) mask, the mosaic-plane truth
//! (frame footprints, clean background, dynamic mask), [`render`] for a
//! whole clip in memory and [`CameraSource`] for frames on demand.

use std::sync::Arc;

use nalgebra::{Matrix3, Rotation3, Vector3};
use rayon::prelude::*;
use vsynth_core::geometry::BinaryMask;
use vsynth_core::video::{FrameSource, VideoInfo};
use vsynth_core::{CoreError, Frame};

use vsynth_core::homography::apply;

use super::model::{angular, camera_at, gauss, hash3, translation, Cam, CameraWorld};
use super::params::CameraSceneParams;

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

impl CameraWorld {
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
    pub(super) fn build_mosaic_truth(&mut self) -> Result<(), CoreError> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::params::tests::small;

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
}
