//! Virtual camera (thesis §4.3.7, eqs. 4.27–4.28): recover `H = K_r R K_i⁻¹`
//! from the registration homographies, replace the rotation path by a
//! user-controlled, smoothed one and choose the field of view.
//!
//! Calibration is the linear self-calibration of de Agapito et al. 1999
//! ([`super::calibrate`]): zero skew, a shared principal point and aspect
//! ratio, one focal length per frame. When that is ill-conditioned (e.g. a
//! camera that only pans, or pure translations) the fallback assumes square
//! pixels with the principal point at the image centre: for a trial
//! reference focal length `f_r`, `M = K_r⁻¹ H_i C` (with `C` moving the
//! principal point to the origin) equals `R_i·diag(1/f_i, 1/f_i, 1)`, so `f_i`
//! follows from column norms and the orthogonality of `M`'s columns scores
//! `f_r`; a 1D search picks the best `f_r`, and
//! [`Calibration::warning`] says so.

use crate::error::PanoramaError;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// Intrinsics and rotation of one registered frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// Focal length in pixels.
    pub focal: f64,
    /// Frame → reference rotation `R` with `H = K_r R K_i⁻¹`.
    pub rotation: Rotation3<f64>,
}

/// The calibration of all frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Reference focal length `f_r`.
    pub reference_focal: f64,
    /// Principal point (shared by all frames).
    pub center: (f64, f64),
    /// Pixel aspect ratio `f_y / f_x` (shared by all frames).
    pub aspect: f64,
    /// Set when the linear self-calibration was ill-conditioned and square
    /// pixels with a centred principal point were assumed instead.
    pub warning: Option<String>,
    /// One pose per frame (`None` where unregistered).
    pub poses: Vec<Option<CameraPose>>,
}

/// One frame's `K` and `R` (`H = K_r R K_i⁻¹`), rows first, for reports.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FrameCalibration {
    pub k: [[f64; 3]; 3],
    pub r: [[f64; 3]; 3],
}

fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|i| [0, 1, 2].map(|j| m[(i, j)]))
}

impl Calibration {
    /// `K_i` and `R_i` per frame (`None` where unregistered).
    pub fn per_frame(&self) -> Vec<Option<FrameCalibration>> {
        self.poses
            .iter()
            .map(|p| {
                p.map(|p| FrameCalibration {
                    k: rows(&intrinsics_with(p.focal, self.aspect, self.center)),
                    r: rows(p.rotation.matrix()),
                })
            })
            .collect()
    }
}

/// `K = [[f,0,cx],[0,f,cy],[0,0,1]]`.
pub fn intrinsics(f: f64, c: (f64, f64)) -> Matrix3<f64> {
    intrinsics_with(f, 1.0, c)
}

/// `K = [[f,0,cx],[0,a·f,cy],[0,0,1]]` (aspect `a`, zero skew).
pub fn intrinsics_with(f: f64, aspect: f64, c: (f64, f64)) -> Matrix3<f64> {
    Matrix3::new(f, 0.0, c.0, 0.0, aspect * f, c.1, 0.0, 0.0, 1.0)
}

/// Split `M = R · diag(1/f, 1/f, 1)` (up to scale and sign, with
/// `M = K_r⁻¹ H K_i`-like products) into the focal length `f` and the
/// candidate rotation `R` (orthogonal only when the intrinsics are right).
pub(super) fn focal_and_rotation(mut m: Matrix3<f64>) -> Option<(f64, Matrix3<f64>)> {
    let n3 = m.column(2).norm();
    if n3.is_nan() || n3 < 1e-12 {
        return None;
    }
    m /= n3;
    if m.determinant() < 0.0 {
        m = -m;
    }
    let (n1, n2) = (m.column(0).norm(), m.column(1).norm());
    if n1 < 1e-12 || n2 < 1e-12 {
        return None;
    }
    let f = 2.0 / (n1 + n2);
    Some((f, m * Matrix3::from_diagonal(&Vector3::new(f, f, 1.0))))
}

fn pose_for(h: &Matrix3<f64>, fr: f64, c: (f64, f64)) -> Option<(CameraPose, f64)> {
    let kr_inv = intrinsics(fr, c).try_inverse()?;
    let cm = Matrix3::new(1.0, 0.0, c.0, 0.0, 1.0, c.1, 0.0, 0.0, 1.0);
    let (fi, r) = focal_and_rotation(kr_inv * h * cm)?;
    // Orthogonality residual of the candidate rotation.
    let err = (r.transpose() * r - Matrix3::identity()).norm();
    let rot = Rotation3::from_matrix(&r);
    Some((
        CameraPose {
            focal: fi,
            rotation: rot,
        },
        err,
    ))
}

/// Calibrate from frame → reference homographies of `width × height` frames.
pub fn calibrate(
    homographies: &[Option<Matrix3<f64>>],
    width: u32,
    height: u32,
) -> Result<Calibration, PanoramaError> {
    if let Some(s) = super::calibrate::self_calibrate(homographies, width, height) {
        let poses = homographies
            .iter()
            .map(|h| {
                let (focal, r, _) = super::calibrate::frame_fit(h.as_ref()?, &s)?;
                Some(CameraPose {
                    focal,
                    rotation: Rotation3::from_matrix(&r),
                })
            })
            .collect();
        return Ok(Calibration {
            reference_focal: s.reference_focal,
            center: s.center,
            aspect: s.aspect,
            warning: None,
            poses,
        });
    }
    let c = ((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
    let total = |fr: f64| -> f64 {
        homographies
            .iter()
            .flatten()
            .map(|h| pose_for(h, fr, c).map_or(10.0, |p| p.1))
            .sum()
    };
    // Coarse log-spaced search over 0.2–10 × width, then golden refinement.
    let w = width as f64;
    let mut best = (f64::MAX, w);
    for k in 0..=80 {
        let fr = w * 0.2 * (50f64).powf(k as f64 / 80.0);
        let e = total(fr);
        if e < best.0 {
            best = (e, fr);
        }
    }
    let (mut lo, mut hi) = (best.1 / 1.05, best.1 * 1.05);
    for _ in 0..40 {
        let (a, b) = (lo + 0.382 * (hi - lo), lo + 0.618 * (hi - lo));
        if total(a) < total(b) {
            hi = b;
        } else {
            lo = a;
        }
    }
    let fr = 0.5 * (lo + hi);
    let poses = homographies
        .iter()
        .map(|h| h.as_ref().and_then(|h| pose_for(h, fr, c)).map(|p| p.0))
        .collect();
    Ok(Calibration {
        reference_focal: fr,
        center: c,
        aspect: 1.0,
        warning: Some(
            "linear self-calibration ill-conditioned (too few frames or rotations about one \
             axis): square pixels and a centred principal point assumed"
                .into(),
        ),
        poses,
    })
}

/// A user keyframe of the virtual camera: at `frame`, rotate by `pan`, `tilt`,
/// `roll` degrees relative to the reference view.
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Keyframe {
    pub frame: usize,
    pub pan_deg: f64,
    pub tilt_deg: f64,
    pub roll_deg: f64,
}

fn keyframe_rotation(k: &Keyframe) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(
        k.tilt_deg.to_radians(),
        k.pan_deg.to_radians(),
        k.roll_deg.to_radians(),
    )
}

/// Largest Gaussian smoothing of the camera path, in frames. The kernel spans
/// ±3σ frames per output frame, so an unbounded σ is an unbounded loop.
pub const MAX_SMOOTHING: f64 = 1000.0;

/// Keyframes (strictly increasing frames below `frames`, angles within
/// ±90°) and path smoothing (`[0, MAX_SMOOTHING]` frames) of a camera path.
pub fn check_path(
    keyframes: &[Keyframe],
    smoothing: f64,
    frames: usize,
) -> Result<(), PanoramaError> {
    let n = frames;
    for (i, k) in keyframes.iter().enumerate() {
        let ok = [k.pan_deg, k.tilt_deg, k.roll_deg]
            .iter()
            .all(|v| v.is_finite() && v.abs() <= 90.0);
        if !ok || k.frame >= n || (i > 0 && k.frame <= keyframes[i - 1].frame) {
            return Err(PanoramaError::invalid(
                format!("keyframes[{i}]"),
                if n == usize::MAX {
                    "strictly increasing frames and angles within ±90°".to_string()
                } else {
                    format!("strictly increasing frames below {n} and angles within ±90°")
                },
                format!(
                    "frame {} ({}, {}, {})",
                    k.frame, k.pan_deg, k.tilt_deg, k.roll_deg
                ),
            ));
        }
    }
    if !(smoothing.is_finite() && (0.0..=MAX_SMOOTHING).contains(&smoothing)) {
        return Err(PanoramaError::invalid(
            "smoothing",
            format!("a number of frames in [0, {MAX_SMOOTHING}]"),
            smoothing,
        ));
    }
    Ok(())
}

/// The virtual rotation path (frame → reference, like [`CameraPose::rotation`]).
///
/// Without keyframes the path is the original rotations smoothed with a
/// Gaussian of `smoothing` frames (stabilisation); with keyframes it is their
/// spherical interpolation, smoothed the same way.
pub fn rotation_path(
    cal: &Calibration,
    keyframes: &[Keyframe],
    smoothing: f64,
) -> Result<Vec<UnitQuaternion<f64>>, PanoramaError> {
    let n = cal.poses.len();
    check_path(keyframes, smoothing, n)?;
    let raw: Vec<UnitQuaternion<f64>> = if keyframes.is_empty() {
        // Fill unregistered frames from the previous registered one.
        let mut last = UnitQuaternion::identity();
        cal.poses
            .iter()
            .map(|p| {
                if let Some(p) = p {
                    last = UnitQuaternion::from_rotation_matrix(&p.rotation);
                }
                last
            })
            .collect()
    } else {
        (0..n)
            .map(|t| {
                let j = keyframes.partition_point(|k| k.frame <= t);
                if j == 0 {
                    keyframe_rotation(&keyframes[0])
                } else if j == keyframes.len() {
                    keyframe_rotation(&keyframes[j - 1])
                } else {
                    let (a, b) = (&keyframes[j - 1], &keyframes[j]);
                    let s = (t - a.frame) as f64 / (b.frame - a.frame) as f64;
                    keyframe_rotation(a).slerp(&keyframe_rotation(b), s)
                }
            })
            .collect()
    };
    if smoothing == 0.0 {
        return Ok(raw);
    }
    let r = (3.0 * smoothing).ceil() as isize;
    Ok((0..n as isize)
        .map(|t| {
            let mut acc = nalgebra::Vector4::zeros();
            let q0 = raw[t as usize];
            for d in -r..=r {
                let k = (t + d).clamp(0, n as isize - 1) as usize;
                let w = (-(d * d) as f64 / (2.0 * smoothing * smoothing)).exp();
                let mut q = raw[k].into_inner().coords;
                if q.dot(&q0.coords) < 0.0 {
                    q = -q;
                }
                acc += w * q;
            }
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(acc))
        })
        .collect())
}

/// Output pixel → reference pixel for a virtual camera with rotation `r`
/// (frame → reference) and focal `f` (eq. 4.28 with `K_i` replaced by the
/// virtual intrinsics).
pub fn output_to_reference(
    cal: &Calibration,
    r: &UnitQuaternion<f64>,
    f: f64,
    out_center: (f64, f64),
) -> Option<Matrix3<f64>> {
    let kr = intrinsics_with(cal.reference_focal, cal.aspect, cal.center);
    let kv_inv = intrinsics_with(f, cal.aspect, out_center).try_inverse()?;
    Some(kr * r.to_rotation_matrix().matrix() * kv_inv)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn homography(fr: f64, fi: f64, c: (f64, f64), rot: &Rotation3<f64>) -> Matrix3<f64> {
        intrinsics(fr, c) * rot.matrix() * intrinsics(fi, c).try_inverse().unwrap()
    }

    #[test]
    fn calibration_recovers_focal_lengths_and_rotations_of_a_rotating_zooming_camera() {
        let c = (319.5, 179.5);
        let fr = 576.0;
        let truth: Vec<(f64, Rotation3<f64>)> = (0..8)
            .map(|i| {
                let a = i as f64 * 0.05;
                (
                    fr * (1.0 + 0.02 * i as f64),
                    Rotation3::from_euler_angles(0.3 * a, a, 0.1 * a),
                )
            })
            .collect();
        let hs: Vec<Option<Matrix3<f64>>> = truth
            .iter()
            .map(|(f, r)| Some(homography(fr, *f, c, r)))
            .collect();
        let cal = calibrate(&hs, 640, 360).unwrap();
        assert!(
            (cal.reference_focal - fr).abs() / fr < 0.01,
            "{}",
            cal.reference_focal
        );
        for (p, (f, r)) in cal.poses.iter().zip(&truth) {
            let p = p.unwrap();
            assert!((p.focal - f).abs() / f < 0.01, "{} vs {f}", p.focal);
            assert!(p.rotation.angle_to(r) < 0.01);
        }
    }

    /// `n` frames of a camera that never moves (focal 500).
    fn still_calibration(n: usize) -> Calibration {
        Calibration {
            reference_focal: 500.0,
            center: (10.0, 10.0),
            aspect: 1.0,
            warning: None,
            poses: vec![
                Some(CameraPose {
                    focal: 500.0,
                    rotation: Rotation3::identity()
                });
                n
            ],
        }
    }

    #[test]
    fn a_huge_smoothing_is_an_error_instead_of_a_kernel_of_billions_of_frames() {
        // Before: σ = 1e300 passed the finiteness check and the ±3σ kernel
        // loop never ended (and `d * d` overflowed).
        let cal = still_calibration(3);
        for s in [
            1e300,
            1e10,
            MAX_SMOOTHING + 1.0,
            f64::INFINITY,
            f64::NAN,
            -1.0,
        ] {
            let e = rotation_path(&cal, &[], s).unwrap_err();
            assert!(e.to_string().contains("smoothing"), "{s}: {e}");
        }
        assert_eq!(rotation_path(&cal, &[], MAX_SMOOTHING).unwrap().len(), 3);
    }

    #[test]
    fn keyframes_out_of_order_are_rejected_and_smoothing_keeps_a_constant_path() {
        let cal = still_calibration(5);
        let k = |frame| Keyframe {
            frame,
            pan_deg: 0.0,
            tilt_deg: 0.0,
            roll_deg: 0.0,
        };
        let e = rotation_path(&cal, &[k(3), k(2)], 1.0).unwrap_err();
        assert!(e.to_string().contains("keyframes[1]"), "{e}");
        assert!(rotation_path(&cal, &[k(9)], 1.0).is_err());
        let p = rotation_path(&cal, &[], 2.0).unwrap();
        assert!(p.iter().all(|q| q.angle() < 1e-9));
        let p = rotation_path(
            &cal,
            &[
                Keyframe {
                    frame: 0,
                    pan_deg: 0.0,
                    tilt_deg: 0.0,
                    roll_deg: 0.0,
                },
                Keyframe {
                    frame: 4,
                    pan_deg: 20.0,
                    tilt_deg: 0.0,
                    roll_deg: 0.0,
                },
            ],
            0.0,
        )
        .unwrap();
        assert!((p[2].angle().to_degrees() - 10.0).abs() < 1e-6);
    }
}
