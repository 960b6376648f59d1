//! Registered frames warped into one mosaic coordinate frame (thesis §4.3.1, Fig. 4.15).
//!
//! Each frame is stored only over its bounding box in the mosaic, with its
//! binary validity mask `B_i`, so 250 warped 720p frames take about 1 GB.
//! Mosaic coordinates are reference-frame coordinates shifted so the union
//! of all warped frames starts at (0, 0).

use crate::error::PanoramaError;
use nalgebra::{Matrix3, Vector3};
use vsynth_core::homography::warp_frame;
use vsynth_core::progress::{checkpoint, Progress};
use vsynth_core::video::FrameSource;
use vsynth_core::Frame;

/// Limits for building a mosaic.
#[derive(Debug, Clone, PartialEq)]
pub struct MosaicParams {
    /// Largest accepted mosaic area in pixels (guards against degenerate homographies).
    pub max_pixels: usize,
}

impl Default for MosaicParams {
    fn default() -> Self {
        Self {
            max_pixels: 40_000_000,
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
    /// Mosaic → original frame pixel coordinates.
    pub to_frame: Matrix3<f64>,
    /// Original frame size.
    pub frame_size: (u32, u32),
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

    /// True when every pixel of the window `[x0, x1) × [y0, y1)` is seen.
    ///
    /// The warped frame is a convex quadrilateral, so checking the four
    /// corners is enough.
    pub fn covers(&self, x0: usize, y0: usize, x1: usize, y1: usize) -> bool {
        if x1 <= x0 || y1 <= y0 {
            return false;
        }
        let (w, h) = (self.frame_size.0 as f64, self.frame_size.1 as f64);
        [(x0, y0), (x1 - 1, y0), (x0, y1 - 1), (x1 - 1, y1 - 1)]
            .iter()
            .all(|&(x, y)| match apply(&self.to_frame, x as f64, y as f64) {
                Some((u, v)) => u >= 0.0 && v >= 0.0 && u <= w - 1.0 && v <= h - 1.0,
                None => false,
            })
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

/// Validate homographies and compute the mosaic rectangle.
fn layout(
    sizes: &[(u32, u32)],
    homographies: &[Option<Matrix3<f64>>],
    params: &MosaicParams,
) -> Result<(usize, usize, (f64, f64)), PanoramaError> {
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
        for (x, y) in [
            (0.0, 0.0),
            (w as f64 - 1.0, 0.0),
            (0.0, hh as f64 - 1.0),
            (w as f64 - 1.0, hh as f64 - 1.0),
        ] {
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
) -> Option<WarpedFrame> {
    let t = Matrix3::new(1.0, 0.0, origin.0, 0.0, 1.0, origin.1, 0.0, 0.0, 1.0);
    let to_frame = h.try_inverse()? * t;
    let from_frame = t.try_inverse()? * h;
    let (fw, fh) = (frame.width() as f64, frame.height() as f64);
    let (mut bx0, mut by0, mut bx1, mut by1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for (x, y) in [
        (0.0, 0.0),
        (fw - 1.0, 0.0),
        (0.0, fh - 1.0),
        (fw - 1.0, fh - 1.0),
    ] {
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
    let warped = warp_frame(frame, &box_from_frame, width as u32, height as u32).ok()?;
    let rgb = warped.image.into_raw();
    let valid = warped.valid.data;
    Some(WarpedFrame {
        x0,
        y0,
        width,
        height,
        rgb,
        valid,
        to_frame,
        frame_size: (frame.width(), frame.height()),
    })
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
                .and_then(|h| warp_one(f, h, origin, width, height)),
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
        out.push(warp_one(&frame, h, origin, width, height));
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
