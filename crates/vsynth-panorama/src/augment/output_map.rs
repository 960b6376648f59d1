//! Where an output pixel of the virtual camera looks in the mosaic (thesis
//! §4.3.7): through the image plane of a pinhole (eq. 4.28), or through a
//! cylinder or sphere around the camera (the surfaces of
//! [`crate::background::projection`]), so a wide field of view is not
//! stretched towards the borders.
//!
//! With virtual rotation `R` (virtual camera → reference), virtual focal
//! `f`, output centre `o` and the calibrated reference intrinsics `K_r`,
//! output pixel `(x, y)` has the angles `θ = (x − o_x)/f` and
//! `v = (y − o_y)/(a·f)` (`a` the pixel aspect): on the cylinder the
//! direction is `(sin θ, v, cos θ)`, on the sphere
//! `(cos v sin θ, sin v, cos v cos θ)`; the reference pixel is `K_r R d`.

use super::camera::{intrinsics_with, output_to_reference, Calibration};
use crate::background::mosaic::apply;
use crate::background::projection::Projection;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Output pixel ↔ mosaic point of one virtual camera.
#[derive(Debug, Clone, Copy)]
pub struct OutputMap {
    surface: Option<Projection>,
    /// Plane: output → mosaic homography.
    o2m: Matrix3<f64>,
    /// Curved: `ref_to_mosaic · K_r · R` (direction → mosaic).
    d2m: Matrix3<f64>,
    /// Curved: its inverse (mosaic → direction).
    m2d: Matrix3<f64>,
    f: f64,
    aspect: f64,
    oc: (f64, f64),
}

impl OutputMap {
    /// The map of a virtual camera with rotation `r` (frame → reference) and
    /// focal `f` on `surface` (`None` = the pinhole's plane).
    pub fn new(
        surface: Option<Projection>,
        cal: &Calibration,
        r: &UnitQuaternion<f64>,
        f: f64,
        oc: (f64, f64),
        ref_to_mosaic: &Matrix3<f64>,
    ) -> Option<Self> {
        let o2m = ref_to_mosaic * output_to_reference(cal, r, f, oc)?;
        let kr = intrinsics_with(cal.reference_focal, cal.aspect, cal.center);
        let d2m = ref_to_mosaic * kr * r.to_rotation_matrix().matrix();
        let m2d = d2m.try_inverse()?;
        (f.is_finite() && f > 0.0).then_some(Self {
            surface,
            o2m,
            d2m,
            m2d,
            f,
            aspect: cal.aspect,
            oc,
        })
    }

    /// Mosaic point seen by output pixel `(x, y)`.
    pub fn to_mosaic(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let Some(s) = self.surface else {
            return apply(&self.o2m, x, y);
        };
        let (t, v) = (
            (x - self.oc.0) / self.f,
            (y - self.oc.1) / (self.aspect * self.f),
        );
        if t.abs() >= std::f64::consts::FRAC_PI_2 {
            return None;
        }
        let d = match s {
            Projection::Cylindrical => Vector3::new(t.sin(), v, t.cos()),
            Projection::Spherical => {
                if v.abs() >= std::f64::consts::FRAC_PI_2 {
                    return None;
                }
                Vector3::new(v.cos() * t.sin(), v.sin(), v.cos() * t.cos())
            }
        };
        let q = self.d2m * d;
        // Behind the reference camera: no mosaic point.
        let z = (self.m2d * q).z;
        (q.z.abs() > 1e-12 && z > 0.0).then(|| (q.x / q.z, q.y / q.z))
    }

    /// Output pixel that sees mosaic point `(u, v)` (`None` behind the camera).
    pub fn to_output(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        let Some(s) = self.surface else {
            return apply(&self.o2m.try_inverse()?, u, v);
        };
        let d = self.m2d * Vector3::new(u, v, 1.0);
        let r = d.x.hypot(d.z);
        if d.z <= 0.0 || r < 1e-12 {
            return None;
        }
        let t = d.x.atan2(d.z);
        let w = match s {
            Projection::Cylindrical => d.y / r,
            Projection::Spherical => d.y.atan2(r),
        };
        Some((t * self.f + self.oc.0, w * self.aspect * self.f + self.oc.1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::augment::camera::{Calibration, CameraPose};
    use nalgebra::Rotation3;

    fn cal() -> Calibration {
        Calibration {
            reference_focal: 300.0,
            center: (160.0, 90.0),
            aspect: 1.0,
            warning: None,
            poses: vec![Some(CameraPose {
                focal: 300.0,
                rotation: Rotation3::identity(),
            })],
        }
    }

    #[test]
    fn curved_surfaces_agree_with_the_plane_at_the_centre_and_invert_everywhere() {
        let c = cal();
        let r = UnitQuaternion::from_euler_angles(0.05, 0.3, 0.0);
        let t = Matrix3::new(1.0, 0.0, 40.0, 0.0, 1.0, 20.0, 0.0, 0.0, 1.0);
        let plane = OutputMap::new(None, &c, &r, 250.0, (160.0, 90.0), &t).unwrap();
        for s in [Projection::Cylindrical, Projection::Spherical] {
            let m = OutputMap::new(Some(s), &c, &r, 250.0, (160.0, 90.0), &t).unwrap();
            let (a, b) = (
                plane.to_mosaic(160.0, 90.0).unwrap(),
                m.to_mosaic(160.0, 90.0).unwrap(),
            );
            assert!((a.0 - b.0).hypot(a.1 - b.1) < 1e-9, "{s:?} {a:?} {b:?}");
            for (x, y) in [(0.0, 0.0), (319.0, 10.0), (100.0, 179.0)] {
                let (u, v) = m.to_mosaic(x, y).unwrap();
                let (x2, y2) = m.to_output(u, v).unwrap();
                assert!(
                    (x - x2).hypot(y - y2) < 1e-6,
                    "{s:?} ({x}, {y}) → ({x2}, {y2})"
                );
            }
            // At the same focal a curved output's border reaches further
            // (a wider view, without the plane's stretch towards it).
            let (pu, _) = plane.to_mosaic(319.0, 90.0).unwrap();
            let (cu, _) = m.to_mosaic(319.0, 90.0).unwrap();
            let (u0, _) = plane.to_mosaic(160.0, 90.0).unwrap();
            assert!((cu - u0).abs() > (pu - u0).abs(), "{s:?}: {cu} vs {pu}");
        }
    }
}
