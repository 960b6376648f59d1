//! A procedural camera with known intrinsics: ground truth for the
//! self-calibration of [`super::calibrate`] (thesis §4.3.7.1), used by its tests
//! and by `vsynth-bench`.

use nalgebra::{Matrix3, Rotation3};

use super::camera::intrinsics_with;

/// Homographies, focal per frame, principal point, aspect.
pub type ProceduralCamera = (Vec<Option<Matrix3<f64>>>, Vec<f64>, (f64, f64), f64);

/// A procedural rotating and zooming camera with known, non-square,
/// off-centre intrinsics: frame → reference homographies (`H_i = K_r R_i K_i⁻¹`),
/// the truth `(focal per frame, principal point, aspect)`.
pub fn procedural_camera(frames: usize, width: u32, height: u32) -> ProceduralCamera {
    let pp = (0.5 * width as f64 + 9.0, 0.5 * height as f64 - 6.0);
    let aspect = 1.03;
    let fr = 0.9 * width as f64;
    let kr = intrinsics_with(fr, aspect, pp);
    let mut hs = Vec::with_capacity(frames);
    let mut focal = Vec::with_capacity(frames);
    for i in 0..frames {
        let s = i as f64 / frames.max(2) as f64 * std::f64::consts::TAU;
        let f = fr * (1.0 + 0.15 * (0.5 - 0.5 * (2.0 * s).cos()));
        let r = Rotation3::from_euler_angles(
            (8.0 * (2.0 * s).sin()).to_radians(),
            (25.0 * s.sin()).to_radians(),
            (3.0 * s.cos()).to_radians() - 3f64.to_radians(),
        );
        let ki = intrinsics_with(f, aspect, pp);
        let h = ki.try_inverse().map(|kinv| kr * r.matrix() * kinv);
        hs.push(h);
        focal.push(f);
    }
    (hs, focal, pp, aspect)
}
