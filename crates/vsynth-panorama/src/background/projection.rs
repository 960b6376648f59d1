//! Cylindrical and spherical panoramas of the static background (the
//! thesis' future work: the reference-plane mosaic stretches and loses
//! resolution far from the reference view, and cannot reach 90° from it).
//!
//! The reference camera has intrinsics `K_r` (focal `f_r`, principal point
//! `c`, from [`crate::augment::camera::calibrate`]); a reference pixel `x`
//! sees the direction `d = K_r⁻¹ x` (x right, y down, z forward). Output
//! column `u` is the yaw `θ = θ₀ + u / s` and row `v` is
//! * cylindrical: the height on the unit cylinder `h = tan φ = h₀ + v / s`,
//!   `d = (sin θ, h, cos θ)`;
//! * spherical: the elevation `φ = φ₀ + v / s`,
//!   `d = (cos φ sin θ, sin φ, cos φ cos θ)`;
//!
//! with `s = f_r · scale` pixels per radian, so at the reference view's
//! centre the panorama has the reference frame's resolution when `scale = 1`.
//! Columns are therefore linear in yaw, and a circle of constant elevation
//! in the world (e.g. the horizon) is a horizontal row.

use crate::augment::camera::{calibrate, intrinsics};
use crate::background::mosaic::apply;
use crate::background::{BackgroundResult, Mosaic};
use crate::error::PanoramaError;
use nalgebra::Matrix3;
use rayon::prelude::*;
use vsynth_core::geometry::BinaryMask;
use vsynth_core::Frame;

/// Surface of the panorama.
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Projection {
    /// Columns = yaw, rows = tan(elevation) (straight verticals stay straight).
    Cylindrical,
    /// Columns = yaw, rows = elevation (equirectangular).
    Spherical,
}

/// Parameters of [`project`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectionParams {
    pub projection: Projection,
    /// Pixels per radian as a multiple of the reference focal length (1 = the
    /// reference frame's resolution at its centre).
    pub scale: f64,
    /// Largest output side; the scale is reduced to fit (16..=16384).
    pub max_side: u32,
}

impl Default for ProjectionParams {
    fn default() -> Self {
        Self {
            projection: Projection::Cylindrical,
            scale: 1.0,
            max_side: 8192,
        }
    }
}

/// A projected panorama.
#[derive(Debug, Clone)]
pub struct ProjectedPanorama {
    pub image: Frame,
    /// Pixels that some frame saw.
    pub coverage: BinaryMask,
    pub projection: Projection,
    /// Yaw of column 0 (radians, positive = right of the reference view).
    pub yaw0: f64,
    /// Height `h₀` (cylindrical) or elevation `φ₀` (spherical) of row 0
    /// (positive = below the reference view's centre, as image `y`).
    pub v0: f64,
    /// Pixels per radian (per unit height for the cylinder).
    pub pixels_per_radian: f64,
    /// Reference focal length and principal point used.
    pub reference_focal: f64,
    pub center: (f64, f64),
}

impl ProjectedPanorama {
    /// Output pixel of the direction `d` (reference camera coordinates).
    pub fn pixel_of(&self, d: [f64; 3]) -> (f64, f64) {
        let yaw = d[0].atan2(d[2]);
        let r = (d[0] * d[0] + d[2] * d[2]).sqrt();
        let v = match self.projection {
            Projection::Cylindrical => d[1] / r,
            Projection::Spherical => d[1].atan2(r),
        };
        (
            (yaw - self.yaw0) * self.pixels_per_radian,
            (v - self.v0) * self.pixels_per_radian,
        )
    }
}

fn direction(p: Projection, yaw: f64, v: f64) -> [f64; 3] {
    match p {
        Projection::Cylindrical => [yaw.sin(), v, yaw.cos()],
        Projection::Spherical => [v.cos() * yaw.sin(), v.sin(), v.cos() * yaw.cos()],
    }
}

/// Project a mosaic-plane image (`image`, its `coverage`; reference pixel =
/// mosaic pixel + `origin`) of a reference camera with focal `focal` and
/// principal point `center` onto a cylinder or sphere.
pub fn project(
    image: &Frame,
    coverage: &BinaryMask,
    origin: (f64, f64),
    focal: f64,
    center: (f64, f64),
    params: &ProjectionParams,
) -> Result<ProjectedPanorama, PanoramaError> {
    let (w, h) = (image.width() as usize, image.height() as usize);
    if (coverage.width, coverage.height) != (w, h) {
        return Err(PanoramaError::invalid(
            "coverage",
            format!("{w}×{h} (the image size)"),
            format!("{}×{}", coverage.width, coverage.height),
        ));
    }
    if !(focal.is_finite() && focal > 0.0) {
        return Err(PanoramaError::invalid("focal", "a finite value > 0", focal));
    }
    if !(params.scale.is_finite() && params.scale > 0.0 && params.scale <= 8.0) {
        return Err(PanoramaError::invalid("scale", "(0, 8]", params.scale));
    }
    if !(16..=16384).contains(&params.max_side) {
        return Err(PanoramaError::invalid(
            "max_side",
            "16..=16384",
            params.max_side,
        ));
    }
    let k_inv = intrinsics(focal, center)
        .try_inverse()
        .ok_or_else(|| PanoramaError::invalid("focal", "an invertible K", focal))?;
    let to_dir = k_inv * Matrix3::new(1.0, 0.0, origin.0, 0.0, 1.0, origin.1, 0.0, 0.0, 1.0);
    // Angular extent of the covered pixels (their corners, on a 2-pixel grid
    // plus every border pixel of the coverage).
    let (mut y0, mut y1, mut v0, mut v1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    let probe = ProjectedPanorama {
        image: Frame::new(1, 1),
        coverage: BinaryMask::new(1, 1, false),
        projection: params.projection,
        yaw0: 0.0,
        v0: 0.0,
        pixels_per_radian: 1.0,
        reference_focal: focal,
        center,
    };
    for y in 0..h {
        for x in 0..w {
            if !coverage.get(x, y) {
                continue;
            }
            let edge = x == 0
                || y == 0
                || x + 1 == w
                || y + 1 == h
                || !coverage.get(x - 1, y)
                || !coverage.get(x + 1, y)
                || !coverage.get(x, y - 1)
                || !coverage.get(x, y + 1);
            if !edge && (x % 2 != 0 || y % 2 != 0) {
                continue;
            }
            for (dx, dy) in [(-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)] {
                let d = to_dir * nalgebra::Vector3::new(x as f64 + dx, y as f64 + dy, 1.0);
                let (a, b) = probe.pixel_of([d.x, d.y, d.z]);
                y0 = y0.min(a);
                y1 = y1.max(a);
                v0 = v0.min(b);
                v1 = v1.max(b);
            }
        }
    }
    if y0 > y1 {
        return Err(PanoramaError::invalid(
            "coverage",
            "at least one covered pixel",
            0,
        ));
    }
    let mut s = focal * params.scale;
    let side = ((y1 - y0) * s).max((v1 - v0) * s);
    if side > params.max_side as f64 - 1.0 {
        s *= (params.max_side as f64 - 1.0) / side;
    }
    let ow = (((y1 - y0) * s).ceil() as usize + 1).max(1);
    let oh = (((v1 - v0) * s).ceil() as usize + 1).max(1);
    let from_dir = to_dir
        .try_inverse()
        .ok_or_else(|| PanoramaError::invalid("focal", "an invertible K", focal))?;
    let raw = image.as_raw();
    let rows: Vec<(Vec<u8>, Vec<bool>)> = (0..oh)
        .into_par_iter()
        .map(|v| {
            let mut rgb = vec![0u8; 3 * ow];
            let mut cov = vec![false; ow];
            for u in 0..ow {
                let d = direction(params.projection, y0 + u as f64 / s, v0 + v as f64 / s);
                let Some((mx, my)) = apply(&from_dir, d[0] / d[2], d[1] / d[2]) else {
                    continue;
                };
                if d[2] <= 0.0 {
                    continue;
                }
                // Bilinear over the covered neighbours.
                let (fx, fy) = (mx.floor(), my.floor());
                let (ax, ay) = (mx - fx, my - fy);
                let mut acc = [0f64; 3];
                let mut wsum = 0f64;
                for (ix, iy, wt) in [
                    (fx, fy, (1.0 - ax) * (1.0 - ay)),
                    (fx + 1.0, fy, ax * (1.0 - ay)),
                    (fx, fy + 1.0, (1.0 - ax) * ay),
                    (fx + 1.0, fy + 1.0, ax * ay),
                ] {
                    if ix < 0.0 || iy < 0.0 || ix >= w as f64 || iy >= h as f64 || wt <= 0.0 {
                        continue;
                    }
                    let (ix, iy) = (ix as usize, iy as usize);
                    if !coverage.get(ix, iy) {
                        continue;
                    }
                    let k = 3 * (iy * w + ix);
                    for c in 0..3 {
                        acc[c] += wt * raw[k + c] as f64;
                    }
                    wsum += wt;
                }
                if wsum > 0.25 {
                    for c in 0..3 {
                        rgb[3 * u + c] = (acc[c] / wsum).round().clamp(0.0, 255.0) as u8;
                    }
                    cov[u] = true;
                }
            }
            (rgb, cov)
        })
        .collect();
    let mut data = Vec::with_capacity(3 * ow * oh);
    let mut cov = Vec::with_capacity(ow * oh);
    for (r, c) in rows {
        data.extend(r);
        cov.extend(c);
    }
    let image = Frame::from_raw(ow as u32, oh as u32, data).ok_or_else(|| {
        PanoramaError::invalid("output", "a valid image size", format!("{ow}×{oh}"))
    })?;
    Ok(ProjectedPanorama {
        image,
        coverage: BinaryMask {
            width: ow,
            height: oh,
            data: cov,
        },
        projection: params.projection,
        yaw0: y0,
        v0,
        pixels_per_radian: s,
        reference_focal: focal,
        center,
    })
}

/// Project the static background of `mosaic`: the reference camera is
/// calibrated from the mosaic's homographies (as the virtual camera does).
pub fn project_background(
    mosaic: &Mosaic,
    bg: &BackgroundResult,
    params: &ProjectionParams,
) -> Result<ProjectedPanorama, PanoramaError> {
    let Some(first) = mosaic.frames.iter().flatten().next() else {
        return Err(PanoramaError::TooFewFrames {
            expected: 2,
            got: 0,
        });
    };
    let (fw, fh) = first.frame_size;
    let to_ref = mosaic.mosaic_to_reference();
    let hs: Vec<Option<Matrix3<f64>>> = mosaic
        .frames
        .iter()
        .map(|f| {
            f.as_ref()
                .and_then(|f| f.to_frame.try_inverse())
                .map(|h| to_ref * h)
        })
        .collect();
    let cal = calibrate(&hs, fw, fh)?;
    project(
        &bg.image,
        &bg.coverage,
        mosaic.origin,
        cal.reference_focal,
        cal.center,
        params,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reference-plane mosaic whose colours mark directions: red where the
    /// yaw is within 0.25° of a multiple of 10°, green where the elevation is
    /// within 0.25° of a multiple of 8° (circles of constant elevation: curved
    /// in the plane away from the horizon).
    fn marked_mosaic(f: f64) -> (Frame, BinaryMask, (f64, f64), (f64, f64)) {
        let (w, h) = (1400u32, 700u32);
        let c = (319.5, 179.5);
        let origin = (-540.0, -260.0);
        let img = Frame::from_fn(w, h, |x, y| {
            let (rx, ry) = (x as f64 + origin.0 - c.0, y as f64 + origin.1 - c.1);
            let (dx, dy, dz) = (rx / f, ry / f, 1.0);
            let yaw = dx.atan2(dz).to_degrees();
            let el = dy.atan2((dx * dx + dz * dz).sqrt()).to_degrees();
            let near = |a: f64, step: f64| (a / step - (a / step).round()).abs() * step < 0.25;
            image::Rgb([
                if near(yaw, 10.0) { 255 } else { 0 },
                if near(el, 8.0) { 255 } else { 0 },
                60,
            ])
        });
        // An elliptic covered region (a typical mosaic footprint).
        let cov = BinaryMask::from_fn(w as usize, h as usize, |x, y| {
            let (u, v) = (x as f64 / w as f64 - 0.5, y as f64 / h as f64 - 0.5);
            u * u / 0.24 + v * v / 0.2 < 1.0
        });
        (img, cov, origin, c)
    }

    #[test]
    fn columns_are_yaw_and_constant_elevation_circles_are_rows() {
        let f = 576.0;
        let (img, cov, origin, c) = marked_mosaic(f);
        for projection in [Projection::Cylindrical, Projection::Spherical] {
            let p = project(
                &img,
                &cov,
                origin,
                f,
                c,
                &ProjectionParams {
                    projection,
                    ..Default::default()
                },
            )
            .unwrap();
            assert!((p.pixels_per_radian - f).abs() < 1e-9);
            let (w, h) = (p.image.width() as usize, p.image.height() as usize);
            let (mut red, mut green) = (0, 0);
            for y in 0..h {
                for x in 0..w {
                    if !p.coverage.get(x, y) {
                        continue;
                    }
                    let px = p.image.get_pixel(x as u32, y as u32);
                    let yaw = (p.yaw0 + x as f64 / p.pixels_per_radian).to_degrees();
                    let v = p.v0 + y as f64 / p.pixels_per_radian;
                    let el = match projection {
                        Projection::Cylindrical => v.atan(),
                        Projection::Spherical => v,
                    }
                    .to_degrees();
                    // One output pixel spans 1/f rad ≈ 0.1°; a mark is 0.5° wide.
                    let off = |a: f64, step: f64| (a / step - (a / step).round()).abs() * step;
                    let slope = match projection {
                        Projection::Cylindrical => 1.0 / (1.0 + v * v),
                        Projection::Spherical => 1.0,
                    };
                    if px[0] > 200 {
                        red += 1;
                        assert!(
                            off(yaw, 10.0) < 0.25 + 0.15,
                            "{projection:?} red at yaw {yaw}"
                        );
                    }
                    if px[1] > 200 {
                        green += 1;
                        assert!(
                            off(el, 8.0) < 0.25 + 0.15 * slope.max(0.2),
                            "{projection:?} green at elevation {el}"
                        );
                    }
                }
            }
            assert!(red > 500 && green > 500, "{projection:?}: {red} {green}");
            // A world direction lands where pixel_of says.
            let d = [0.3f64.sin(), 0.1, 0.3f64.cos()];
            let (u, v) = p.pixel_of(d);
            assert!(((p.yaw0 + u / p.pixels_per_radian) - 0.3).abs() < 1e-12);
            assert!(v.is_finite());
        }
    }

    #[test]
    fn a_mismatched_coverage_is_rejected() {
        let e = project(
            &Frame::new(8, 8),
            &BinaryMask::new(4, 4, true),
            (0.0, 0.0),
            100.0,
            (3.5, 3.5),
            &ProjectionParams::default(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("coverage"), "{e}");
    }
}
