//! Registered frames warped into one mosaic coordinate frame (thesis §4.3.1, Fig. 4.15).
//!
//! Each frame is stored only over its bounding box in the mosaic, with its
//! binary validity mask `B_i`, so 250 warped 720p frames take about 1 GB.
//! Mosaic coordinates are reference-frame coordinates shifted so the union
//! of all warped frames starts at (0, 0).
//!
//! With a lens ([`MosaicParams::lens`], estimated by the registration) the
//! homographies act on undistorted frame pixels: a mosaic pixel maps to an
//! undistorted frame pixel by `to_frame`, then through the lens to the
//! delivered pixel that is sampled ([`WarpedFrame::frame_point`]).

use crate::error::PanoramaError;
use crate::lens::RadialDistortion;
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use vsynth_core::homography::warp_frame;
use vsynth_core::progress::{checkpoint, Progress};
use vsynth_core::video::FrameSource;
use vsynth_core::Frame;

/// Limits for building a mosaic.
#[derive(Debug, Clone, PartialEq)]
pub struct MosaicParams {
    /// Largest accepted mosaic area in pixels (guards against degenerate homographies).
    pub max_pixels: usize,
    /// Radial lens distortion of the frames (`Registration::lens`); the
    /// homographies act on pixels undistorted by it. Default: none.
    pub lens: RadialDistortion,
}

impl Default for MosaicParams {
    fn default() -> Self {
        Self {
            max_pixels: 40_000_000,
            lens: RadialDistortion::default(),
        }
    }
}

/// One frame warped into the mosaic, stored over its bounding box.
#[derive(Debug, Clone)]
pub struct WarpedFrame {
    /// Bounding box origin in the mosaic.
    pub x0: usize,
    /// Bounding box origin in the mosaic.
    pub y0: usize,
    /// Bounding box size.
    pub width: usize,
    /// Bounding box size.
    pub height: usize,
    /// Interleaved RGB of the box (zero where invalid).
    pub rgb: Vec<u8>,
    /// `B_i`: true where the frame sees this mosaic pixel.
    pub valid: Vec<bool>,
    /// Mosaic → original frame pixel coordinates (*undistorted* pixels when
    /// `lens` is not the identity; see [`WarpedFrame::frame_point`]).
    pub to_frame: Matrix3<f64>,
    /// Original frame size.
    pub frame_size: (u32, u32),
    /// The lens the frame was seen through (identity = none).
    pub lens: RadialDistortion,
}

impl WarpedFrame {
    /// RGB at mosaic pixel `(x, y)`, or `None` where the frame does not see it.
    #[inline]
    pub fn get(&self, x: usize, y: usize) -> Option<[u8; 3]> {
        if x < self.x0 || y < self.y0 || x >= self.x0 + self.width || y >= self.y0 + self.height {
            return None;
        }
        let i = (y - self.y0) * self.width + (x - self.x0);
        if !self.valid[i] {
            return None;
        }
        Some([self.rgb[3 * i], self.rgb[3 * i + 1], self.rgb[3 * i + 2]])
    }

    /// Mosaic pixel `(x, y)` → delivered (original, distorted) frame pixel.
    #[inline]
    pub fn frame_point(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let (u, v) = apply(&self.to_frame, x, y)?;
        let d = self.lens.distort([u, v])?;
        Some((d[0], d[1]))
    }

    /// Delivered frame pixel `(u, v)` → mosaic pixel.
    pub fn mosaic_point(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        let q = self.lens.undistort([u, v]);
        apply(&self.to_frame.try_inverse()?, q[0], q[1])
    }

    /// True when every pixel of the window `[x0, x1) × [y0, y1)` is seen.
    ///
    /// Without a lens the warped frame is a convex quadrilateral, so checking
    /// the four corners is enough; with one its sides are curved and the
    /// window's border is checked every 4 pixels (the footprint has no holes).
    pub fn covers(&self, x0: usize, y0: usize, x1: usize, y1: usize) -> bool {
        if x1 <= x0 || y1 <= y0 {
            return false;
        }
        let (w, h) = (self.frame_size.0 as f64, self.frame_size.1 as f64);
        let inside = |x: usize, y: usize| match self.frame_point(x as f64, y as f64) {
            Some((u, v)) => u >= 0.0 && v >= 0.0 && u <= w - 1.0 && v <= h - 1.0,
            None => false,
        };
        let corners = [(x0, y0), (x1 - 1, y0), (x0, y1 - 1), (x1 - 1, y1 - 1)];
        if !corners.iter().all(|&(x, y)| inside(x, y)) {
            return false;
        }
        if self.lens.is_identity() {
            return true;
        }
        (x0..x1)
            .step_by(4)
            .all(|x| inside(x, y0) && inside(x, y1 - 1))
            && (y0..y1)
                .step_by(4)
                .all(|y| inside(x0, y) && inside(x1 - 1, y))
    }
}

/// All frames in mosaic coordinates.
#[derive(Debug, Clone)]
pub struct Mosaic {
    /// Mosaic size.
    pub width: usize,
    /// Mosaic size.
    pub height: usize,
    /// Reference-frame coordinates of mosaic pixel (0, 0).
    pub origin: (f64, f64),
    /// One entry per input frame; `None` where registration failed.
    pub frames: Vec<Option<WarpedFrame>>,
}

impl Mosaic {
    /// Number of frames that were registered.
    pub fn registered(&self) -> usize {
        self.frames.iter().filter(|f| f.is_some()).count()
    }

    /// Every observation of mosaic row `y`: `visit(x, pixel)` for each
    /// registered frame (in frame order) and each of its pixels on that row.
    pub fn for_each_on_row(&self, y: usize, mut visit: impl FnMut(usize, [u8; 3])) {
        for wf in self.frames.iter().flatten() {
            if y < wf.y0 || y >= wf.y0 + wf.height {
                continue;
            }
            for x in wf.x0..wf.x0 + wf.width {
                if let Some(p) = wf.get(x, y) {
                    visit(x, p);
                }
            }
        }
    }

    /// Mosaic → reference-frame translation as a homography.
    pub fn mosaic_to_reference(&self) -> Matrix3<f64> {
        Matrix3::new(
            1.0,
            0.0,
            self.origin.0,
            0.0,
            1.0,
            self.origin.1,
            0.0,
            0.0,
            1.0,
        )
    }
}

pub(crate) fn apply(h: &Matrix3<f64>, x: f64, y: f64) -> Option<(f64, f64)> {
    let p = h * Vector3::new(x, y, 1.0);
    if p.z.abs() < 1e-12 || p.z < 0.0 {
        return None;
    }
    Some((p.x / p.z, p.y / p.z))
}

/// The lens for `w × h` frames: `lens`'s coefficients with that frame's
/// centre and radius (the coefficients are resolution-free).
fn lens_for(lens: &RadialDistortion, w: u32, h: u32) -> RadialDistortion {
    if lens.is_identity() {
        return *lens;
    }
    RadialDistortion::new(lens.k1, lens.k2, w, h)
}

/// Validate homographies and compute the mosaic rectangle.
fn layout(
    sizes: &[(u32, u32)],
    homographies: &[Option<Matrix3<f64>>],
    params: &MosaicParams,
) -> Result<(usize, usize, (f64, f64)), PanoramaError> {
    if !params.lens.is_identity() && !params.lens.is_plausible() {
        return Err(PanoramaError::invalid(
            "lens",
            "plausible radial distortion coefficients (|k| ≤ 0.5, one-to-one over the frame)",
            format!("k1 = {}, k2 = {}", params.lens.k1, params.lens.k2),
        ));
    }
    if sizes.len() != homographies.len() {
        return Err(PanoramaError::invalid(
            "homographies",
            format!("one per frame ({})", sizes.len()),
            homographies.len(),
        ));
    }
    let registered = homographies.iter().filter(|h| h.is_some()).count();
    if registered < 2 {
        return Err(PanoramaError::TooFewFrames {
            expected: 2,
            got: registered,
        });
    }
    let (mut minx, mut miny, mut maxx, mut maxy) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for (i, (h, &(w, hh))) in homographies.iter().zip(sizes).enumerate() {
        let Some(h) = h else { continue };
        if h.try_inverse().is_none() || h.iter().any(|v| !v.is_finite()) {
            return Err(PanoramaError::invalid(
                format!("homographies[{i}]"),
                "a finite invertible 3×3 matrix",
                "a singular or non-finite matrix",
            ));
        }
        let lens = lens_for(&params.lens, w, hh);
        for p in lens.border_points(w as f64, hh as f64, 16) {
            let [x, y] = lens.undistort(p);
            let (u, v) = apply(h, x, y).ok_or_else(|| {
                PanoramaError::invalid(
                    format!("homographies[{i}]"),
                    "a homography keeping the frame in front of the camera",
                    "a corner mapped to infinity",
                )
            })?;
            minx = minx.min(u);
            miny = miny.min(v);
            maxx = maxx.max(u);
            maxy = maxy.max(v);
        }
    }
    let (x0, y0) = (minx.floor(), miny.floor());
    let width = (maxx.ceil() - x0) as usize + 1;
    let height = (maxy.ceil() - y0) as usize + 1;
    if width.saturating_mul(height) > params.max_pixels {
        return Err(PanoramaError::invalid(
            "homographies",
            format!("a mosaic of at most {} pixels", params.max_pixels),
            format!("{width}×{height}"),
        ));
    }
    Ok((width, height, (x0, y0)))
}

fn warp_one(
    frame: &Frame,
    h: &Matrix3<f64>,
    origin: (f64, f64),
    mw: usize,
    mh: usize,
    lens: &RadialDistortion,
) -> Option<WarpedFrame> {
    let lens = lens_for(lens, frame.width(), frame.height());
    let t = Matrix3::new(1.0, 0.0, origin.0, 0.0, 1.0, origin.1, 0.0, 0.0, 1.0);
    let to_frame = h.try_inverse()? * t;
    let from_frame = t.try_inverse()? * h;
    let (fw, fh) = (frame.width() as f64, frame.height() as f64);
    let (mut bx0, mut by0, mut bx1, mut by1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in lens.border_points(fw, fh, 16) {
        let [x, y] = lens.undistort(p);
        let (u, v) = apply(&from_frame, x, y)?;
        bx0 = bx0.min(u);
        by0 = by0.min(v);
        bx1 = bx1.max(u);
        by1 = by1.max(v);
    }
    let x0 = (bx0.floor().max(0.0) as usize).min(mw - 1);
    let y0 = (by0.floor().max(0.0) as usize).min(mh - 1);
    let x1 = ((bx1.ceil() as usize) + 1).min(mw);
    let y1 = ((by1.ceil() as usize) + 1).min(mh);
    let (width, height) = (x1 - x0, y1 - y0);
    // The shared warper resamples into the frame's box of the mosaic.
    let box_from_frame = Matrix3::new(
        1.0,
        0.0,
        -(x0 as f64),
        0.0,
        1.0,
        -(y0 as f64),
        0.0,
        0.0,
        1.0,
    ) * from_frame;
    let (rgb, valid) = if lens.is_identity() {
        let warped = warp_frame(frame, &box_from_frame, width as u32, height as u32).ok()?;
        (warped.image.into_raw(), warped.valid.data)
    } else {
        warp_through_lens(frame, &box_from_frame.try_inverse()?, &lens, width, height)
    };
    Some(WarpedFrame {
        x0,
        y0,
        width,
        height,
        rgb,
        valid,
        to_frame,
        frame_size: (frame.width(), frame.height()),
        lens,
    })
}

/// `warp_frame` with the lens: box pixel → undistorted frame pixel by
/// `frame_from_box`, → delivered pixel by the lens, bilinear sample (same
/// validity rule: inside the frame up to half a pixel).
fn warp_through_lens(
    frame: &Frame,
    frame_from_box: &Matrix3<f64>,
    lens: &RadialDistortion,
    width: usize,
    height: usize,
) -> (Vec<u8>, Vec<bool>) {
    let planes = vsynth_core::imgproc::planes_from_rgb(frame);
    let (sw, sh) = (frame.width() as f64, frame.height() as f64);
    let mut rgb = vec![0u8; width * height * 3];
    let mut valid = vec![false; width * height];
    rgb.par_chunks_mut(width * 3)
        .zip(valid.par_chunks_mut(width))
        .enumerate()
        .for_each(|(y, (row, vrow))| {
            for x in 0..width {
                let Some((u, v)) = apply(frame_from_box, x as f64, y as f64) else {
                    continue;
                };
                let Some([sx, sy]) = lens.distort([u, v]) else {
                    continue;
                };
                if sx >= -0.5 && sy >= -0.5 && sx <= sw - 0.5 && sy <= sh - 0.5 {
                    for c in 0..3 {
                        row[3 * x + c] = (planes[c].sample(sx as f32, sy as f32) * 255.0)
                            .round()
                            .clamp(0.0, 255.0) as u8;
                    }
                    vrow[x] = true;
                }
            }
        });
    (rgb, valid)
}

/// Warp in-memory frames by their frame → reference homographies.
pub fn build_mosaic(
    frames: &[Frame],
    homographies: &[Option<Matrix3<f64>>],
    params: &MosaicParams,
    progress: &dyn Progress,
) -> Result<Mosaic, PanoramaError> {
    let sizes: Vec<(u32, u32)> = frames.iter().map(|f| f.dimensions()).collect();
    if sizes.iter().any(|&(w, h)| w < 2 || h < 2) {
        return Err(PanoramaError::invalid(
            "frames",
            "frames of at least 2×2 pixels",
            "a smaller frame",
        ));
    }
    let (width, height, origin) = layout(&sizes, homographies, params)?;
    let mut out = Vec::with_capacity(frames.len());
    for (i, (f, h)) in frames.iter().zip(homographies).enumerate() {
        checkpoint(progress)?;
        progress.report("mosaic", i as f64 / frames.len() as f64, "warping frames");
        out.push(
            h.as_ref()
                .and_then(|h| warp_one(f, h, origin, width, height, &params.lens)),
        );
    }
    Ok(Mosaic {
        width,
        height,
        origin,
        frames: out,
    })
}

/// Warp the frames of a [`FrameSource`], decoding one frame at a time.
pub fn build_mosaic_from_source(
    source: &mut dyn FrameSource,
    homographies: &[Option<Matrix3<f64>>],
    params: &MosaicParams,
    progress: &dyn Progress,
) -> Result<Mosaic, PanoramaError> {
    let info = source.info().clone();
    let n = homographies.len();
    let sizes = vec![(info.width, info.height); n];
    let (width, height, origin) = layout(&sizes, homographies, params)?;
    let mut out = Vec::with_capacity(n);
    for (i, h) in homographies.iter().enumerate() {
        checkpoint(progress)?;
        progress.report("mosaic", i as f64 / n as f64, "warping frames");
        let Some(h) = h else {
            out.push(None);
            continue;
        };
        let frame = source.frame(i as u64)?;
        out.push(warp_one(&frame, h, origin, width, height, &params.lens));
    }
    Ok(Mosaic {
        width,
        height,
        origin,
        frames: out,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use vsynth_core::NoProgress;

    fn shift(dx: f64, dy: f64) -> Matrix3<f64> {
        Matrix3::new(1.0, 0.0, dx, 0.0, 1.0, dy, 0.0, 0.0, 1.0)
    }

    #[test]
    fn translated_frames_land_at_their_offsets_in_the_mosaic() {
        let a = Frame::from_fn(10, 8, |x, y| image::Rgb([x as u8 * 10, y as u8 * 10, 7]));
        let b = a.clone();
        let m = build_mosaic(
            &[a, b],
            &[Some(shift(0.0, 0.0)), Some(shift(5.0, -3.0))],
            &MosaicParams::default(),
            &NoProgress,
        )
        .unwrap();
        assert_eq!((m.width, m.height), (15, 11));
        assert_eq!(m.origin, (0.0, -3.0));
        let fb = m.frames[1].as_ref().unwrap();
        // Pixel (2, 1) of frame b sits at reference (7, -2) = mosaic (7, 1).
        assert_eq!(fb.get(7, 1), Some([20, 10, 7]));
        assert_eq!(fb.get(2, 1), None);
        assert!(fb.covers(5, 0, 15, 8));
        assert!(!fb.covers(4, 0, 15, 8));
    }

    #[test]
    fn frames_warped_through_their_lens_match_the_true_background_and_ignoring_it_does_not() {
        use vsynth_scenes::camera::{render, CameraSceneParams};
        let p = CameraSceneParams {
            width: 160,
            height: 96,
            frames: 10,
            loops: 0.4,
            actors: 0,
            dynamic: false,
            noise_sigma: 0.0,
            radial_k1: 0.15,
            radial_k2: -0.03,
            ..CameraSceneParams::default()
        };
        let scene = render(&p).unwrap();
        let hs: Vec<Option<Matrix3<f64>>> = scene.homographies.iter().map(|h| Some(*h)).collect();
        let lens = RadialDistortion::new(p.radial_k1, p.radial_k2, 160, 96);
        let error = |lens: RadialDistortion| -> (f64, Mosaic) {
            let params = MosaicParams {
                lens,
                ..MosaicParams::default()
            };
            let m = build_mosaic(&scene.frames, &hs, &params, &NoProgress).unwrap();
            let bg = &scene.background;
            let (sx, sy) = (m.origin.0 + bg.offset[0], m.origin.1 + bg.offset[1]);
            let (mut sum, mut n) = (0.0, 0usize);
            for wf in m.frames.iter().flatten() {
                for y in (wf.y0..wf.y0 + wf.height).step_by(3) {
                    for x in (wf.x0..wf.x0 + wf.width).step_by(3) {
                        let Some(px) = wf.get(x, y) else { continue };
                        let (tx, ty) = ((x as f64 + sx).round(), (y as f64 + sy).round());
                        if tx < 0.0 || ty < 0.0 || tx >= bg.width as f64 || ty >= bg.height as f64 {
                            continue;
                        }
                        let t = bg.image.get_pixel(tx as u32, ty as u32);
                        sum += (px[1] as f64 - t[1] as f64).abs();
                        n += 1;
                    }
                }
            }
            (sum / n.max(1) as f64, m)
        };
        let (with_lens, m) = error(lens);
        let (without, _) = error(RadialDistortion::default());
        assert!(
            with_lens < 8.0,
            "mean abs error through the lens {with_lens}"
        );
        assert!(
            with_lens < 0.6 * without,
            "{with_lens} vs {without} ignoring the lens"
        );
        // Mosaic ↔ delivered pixel round trip, and `covers` agrees with the pixels.
        let wf = m.frames[6].as_ref().unwrap();
        let (mx, my) = wf.mosaic_point(3.0, 5.0).unwrap();
        let (u, v) = wf.frame_point(mx, my).unwrap();
        assert!((u - 3.0).abs() < 1e-6 && (v - 5.0).abs() < 1e-6, "{u} {v}");
        let mut checked = 0;
        for y0 in (wf.y0..wf.y0 + wf.height).step_by(7) {
            for x0 in (wf.x0..wf.x0 + wf.width).step_by(7) {
                let (x1, y1) = (x0 + 12, y0 + 12);
                if wf.covers(x0, y0, x1, y1) {
                    checked += 1;
                    for y in y0..y1 {
                        for x in x0..x1 {
                            assert!(wf.get(x, y).is_some(), "({x}, {y}) in a covered window");
                        }
                    }
                }
            }
        }
        assert!(checked > 20, "{checked}");
        // An absurd lens is refused.
        let bad = MosaicParams {
            lens: RadialDistortion::new(0.9, 0.0, 160, 96),
            ..MosaicParams::default()
        };
        let e = build_mosaic(&scene.frames, &hs, &bad, &NoProgress).unwrap_err();
        assert!(e.to_string().contains("lens"), "{e}");
    }

    #[test]
    fn one_registered_frame_or_a_singular_homography_is_an_error() {
        let a = Frame::new(4, 4);
        let e = build_mosaic(
            &[a.clone(), a.clone()],
            &[Some(shift(0.0, 0.0)), None],
            &MosaicParams::default(),
            &NoProgress,
        )
        .unwrap_err();
        assert!(matches!(
            e,
            PanoramaError::TooFewFrames {
                expected: 2,
                got: 1
            }
        ));
        let e = build_mosaic(
            &[a.clone(), a],
            &[Some(shift(0.0, 0.0)), Some(Matrix3::zeros())],
            &MosaicParams::default(),
            &NoProgress,
        )
        .unwrap_err();
        assert!(e.to_string().contains("homographies[1]"), "{e}");
    }
}
