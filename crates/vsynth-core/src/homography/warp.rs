//! Warping images through homographies into a given canvas, with bilinear
//! sampling and a valid mask (mosaic previews, pre-warped registration §4.3.2.2).

use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

use crate::geometry::BinaryMask;
use crate::imgproc::Plane;
use crate::{CoreError, Frame};

/// A warped RGB image and the output pixels that received a sample.
#[derive(Debug, Clone)]
pub struct Warped {
    pub image: Frame,
    pub valid: BinaryMask,
}

/// A warped plane and its valid mask (invalid pixels are 0).
#[derive(Debug, Clone)]
pub struct WarpedPlane {
    pub plane: Plane,
    pub valid: BinaryMask,
}

fn check(out_from_src: &Matrix3<f64>, width: u32, height: u32) -> Result<Matrix3<f64>, CoreError> {
    if width == 0 || height == 0 || (width as u64) * (height as u64) > 1 << 28 {
        return Err(CoreError::invalid(
            "output size",
            "1..=2^28 pixels",
            format!("{width}x{height}"),
        ));
    }
    out_from_src
        .try_inverse()
        .filter(|m| m.iter().all(|v| v.is_finite()))
        .ok_or_else(|| {
            CoreError::invalid("homography", "an invertible matrix", "a singular matrix")
        })
}

/// Source coordinates of output pixel (x, y), if they fall inside a `w × h` source.
#[inline]
fn source_of(inv: &Matrix3<f64>, x: usize, y: usize, w: usize, h: usize) -> Option<(f32, f32)> {
    let v = inv * Vector3::new(x as f64, y as f64, 1.0);
    if v.z <= 0.0 {
        return None;
    }
    let (sx, sy) = (v.x / v.z, v.y / v.z);
    if sx >= -0.5 && sy >= -0.5 && sx <= w as f64 - 0.5 && sy <= h as f64 - 0.5 {
        Some((sx as f32, sy as f32))
    } else {
        None
    }
}

/// Warp `src` into a `width × height` canvas where `out_from_src` maps source
/// pixels to canvas pixels. Pixels whose preimage is outside the source are
/// black and not valid.
pub fn warp_frame(
    src: &Frame,
    out_from_src: &Matrix3<f64>,
    width: u32,
    height: u32,
) -> Result<Warped, CoreError> {
    let inv = check(out_from_src, width, height)?;
    let planes = crate::imgproc::planes_from_rgb(src);
    let (sw, sh) = (src.width() as usize, src.height() as usize);
    let (w, h) = (width as usize, height as usize);
    let mut buf = vec![0u8; w * h * 3];
    let mut valid = vec![false; w * h];
    buf.par_chunks_mut(w * 3)
        .zip(valid.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, (row, vrow))| {
            for x in 0..w {
                if let Some((sx, sy)) = source_of(&inv, x, y, sw, sh) {
                    for c in 0..3 {
                        row[3 * x + c] =
                            (planes[c].sample(sx, sy) * 255.0).round().clamp(0.0, 255.0) as u8;
                    }
                    vrow[x] = true;
                }
            }
        });
    Ok(Warped {
        image: Frame::from_raw(width, height, buf)
            .ok_or_else(|| CoreError::Corrupt("warp buffer size".into()))?,
        valid: BinaryMask {
            width: w,
            height: h,
            data: valid,
        },
    })
}

/// [`warp_frame`] for a float plane.
pub fn warp_plane(
    src: &Plane,
    out_from_src: &Matrix3<f64>,
    width: u32,
    height: u32,
) -> Result<WarpedPlane, CoreError> {
    let inv = check(out_from_src, width, height)?;
    let (w, h) = (width as usize, height as usize);
    let mut data = vec![0.0f32; w * h];
    let mut valid = vec![false; w * h];
    data.par_chunks_mut(w)
        .zip(valid.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, (row, vrow))| {
            for x in 0..w {
                if let Some((sx, sy)) = source_of(&inv, x, y, src.width, src.height) {
                    row[x] = src.sample(sx, sy);
                    vrow[x] = true;
                }
            }
        });
    Ok(WarpedPlane {
        plane: Plane {
            width: w,
            height: h,
            data,
        },
        valid: BinaryMask {
            width: w,
            height: h,
            data: valid,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_translation_moves_pixels_and_marks_uncovered_ones_invalid() {
        let src = Frame::from_fn(8, 6, |x, y| image::Rgb([(x * 30) as u8, (y * 40) as u8, 9]));
        let t = Matrix3::new(1.0, 0.0, 2.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0);
        let w = warp_frame(&src, &t, 10, 8).unwrap();
        assert_eq!(w.image.get_pixel(5, 4), src.get_pixel(3, 3));
        assert!(!w.valid.get(0, 0) && w.valid.get(2, 1) && w.valid.get(9, 6) && !w.valid.get(9, 7));
        let p = warp_plane(&Plane::luma(&src), &t, 10, 8).unwrap();
        assert!((p.plane.get(5, 4) - Plane::luma(&src).get(3, 3)).abs() < 1e-6);
    }

    #[test]
    fn a_singular_homography_is_rejected() {
        let src = Frame::new(4, 4);
        assert!(warp_frame(&src, &Matrix3::zeros(), 4, 4).is_err());
    }
}
