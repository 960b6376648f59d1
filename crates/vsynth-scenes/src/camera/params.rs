//! The camera scene's parameters ([`CameraSceneParams`]): their bounds, and
//! the radial lens through which frames are delivered
//! ([`CameraSceneParams::undistort`]).

use serde::{Deserialize, Serialize};
use vsynth_core::CoreError;

/// Parameters of the camera scene. All angles are in degrees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraSceneParams {
    /// Frame width in pixels (16..=4096).
    pub width: u32,
    /// Frame height in pixels (16..=4096).
    pub height: u32,
    /// Number of frames (≥ 1).
    pub frames: usize,
    /// Frames per second (reported by the source; also sets animation speed).
    pub fps: f64,
    /// Seed of the texture, actors and noise.
    pub seed: u64,
    /// Reference frame index (its homography is the identity).
    pub reference: usize,
    /// Reference focal length as a multiple of the width (0.9 ≈ 58° field of view).
    pub focal_factor: f64,
    /// Pan amplitude (degrees, ≤ 40).
    pub pan_deg: f64,
    /// Tilt amplitude (degrees, ≤ 20).
    pub tilt_deg: f64,
    /// Roll amplitude (degrees, ≤ 10).
    pub roll_deg: f64,
    /// Relative zoom amplitude: the focal length varies in `f_ref·[1, 1+zoom]` (0..=1).
    pub zoom: f64,
    /// Number of figure-of-eight laps of the path over the clip (≥ 0; 0 = static camera).
    pub loops: f64,
    /// Number of actors (0..=16); actor 0 stands still for most of the clip.
    pub actors: usize,
    /// Add the animated pond and turning wheel (dynamic background).
    pub dynamic: bool,
    /// Near poles shift by up to this many pixels as the camera pans (0 = no poles, no parallax).
    pub parallax_px: f64,
    /// Shutter as a fraction of the frame interval (0 = no motion blur, ≤ 1).
    pub motion_blur: f64,
    /// Standard deviation of additive sensor noise in 8-bit levels (0..=50).
    pub noise_sigma: f64,
    /// Radial distortion coefficient of r² (see the module docs; |k1| ≤ 0.3).
    pub radial_k1: f64,
    /// Radial distortion coefficient of r⁴ (see the module docs; |k2| ≤ 0.3).
    pub radial_k2: f64,
}

impl Default for CameraSceneParams {
    fn default() -> Self {
        Self {
            width: 640,
            height: 360,
            frames: 300,
            fps: 25.0,
            seed: 1,
            reference: 0,
            focal_factor: 0.9,
            pan_deg: 25.0,
            tilt_deg: 6.0,
            roll_deg: 2.0,
            zoom: 0.15,
            loops: 1.0,
            actors: 4,
            dynamic: true,
            parallax_px: 0.0,
            motion_blur: 0.0,
            noise_sigma: 1.5,
            radial_k1: 0.0,
            radial_k2: 0.0,
        }
    }
}

impl CameraSceneParams {
    /// Check every field; the error names the offending one.
    pub fn validate(&self) -> Result<(), CoreError> {
        if !(16..=4096).contains(&self.width) {
            return Err(CoreError::invalid("width", "16..=4096", self.width));
        }
        if !(16..=4096).contains(&self.height) {
            return Err(CoreError::invalid("height", "16..=4096", self.height));
        }
        if self.frames == 0 || self.frames > 100_000 {
            return Err(CoreError::invalid("frames", "1..=100000", self.frames));
        }
        if self.reference >= self.frames {
            return Err(CoreError::invalid(
                "reference",
                format!("0..{}", self.frames),
                self.reference,
            ));
        }
        let ranges: [(&str, f64, f64, f64); 12] = [
            ("fps", self.fps, 1e-3, 1000.0),
            ("focal_factor", self.focal_factor, 0.2, 10.0),
            ("pan_deg", self.pan_deg, 0.0, 40.0),
            ("tilt_deg", self.tilt_deg, 0.0, 20.0),
            ("roll_deg", self.roll_deg, 0.0, 10.0),
            ("zoom", self.zoom, 0.0, 1.0),
            ("loops", self.loops, 0.0, 100.0),
            ("parallax_px", self.parallax_px, 0.0, 200.0),
            ("motion_blur", self.motion_blur, 0.0, 1.0),
            ("noise_sigma", self.noise_sigma, 0.0, 50.0),
            ("radial_k1", self.radial_k1, -0.3, 0.3),
            ("radial_k2", self.radial_k2, -0.3, 0.3),
        ];
        for (name, v, lo, hi) in ranges {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(CoreError::invalid(name, format!("{lo}..={hi}"), v));
            }
        }
        if self.actors > 16 {
            return Err(CoreError::invalid("actors", "0..=16", self.actors));
        }
        // The lens must map the frame one-to-one: r(1 + k1 r² + k2 r⁴) increasing up to the corners.
        let monotone = (0..=20).all(|k| {
            let r2 = (k as f64 / 20.0).powi(2);
            1.0 + 3.0 * self.radial_k1 * r2 + 5.0 * self.radial_k2 * r2 * r2 > 0.2
        });
        if !monotone {
            return Err(CoreError::invalid(
                "radial_k2",
                "a lens that is one-to-one over the frame (1 + 3·k1·r² + 5·k2·r⁴ > 0.2 for r ≤ 1)",
                format!("k1 = {}, k2 = {}", self.radial_k1, self.radial_k2),
            ));
        }
        // The whole footprint must stay in front of the reference camera.
        let half_fov = (0.5 * self.width as f64 / (self.focal_factor * self.width as f64))
            .atan()
            .to_degrees();
        let half_fov_y = (0.5 * self.height as f64 / (self.focal_factor * self.width as f64))
            .atan()
            .to_degrees();
        if self.pan_deg + half_fov > 75.0 || self.tilt_deg + half_fov_y > 75.0 {
            return Err(CoreError::invalid(
                "pan_deg",
                "pan/tilt amplitude + half field of view ≤ 75°",
                format!(
                    "{:.1}° / {:.1}°",
                    self.pan_deg + half_fov,
                    self.tilt_deg + half_fov_y
                ),
            ));
        }
        Ok(())
    }
}

impl CameraSceneParams {
    /// Delivered (distorted) frame pixel → undistorted pixel, on which the
    /// homographies act: `c + (x_d − c)(1 + k1 r² + k2 r⁴)` with `c` the frame
    /// centre and `r = |x_d − c| / (½·diagonal)` (the identity without a lens).
    pub fn undistort(&self, p: [f64; 2]) -> [f64; 2] {
        if self.radial_k1 == 0.0 && self.radial_k2 == 0.0 {
            return p;
        }
        let (w, h) = (self.width as f64, self.height as f64);
        let c = [(w - 1.0) / 2.0, (h - 1.0) / 2.0];
        let half_diag = 0.5 * (w * w + h * h).sqrt();
        let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
        let r2 = (dx * dx + dy * dy) / (half_diag * half_diag);
        let s = 1.0 + self.radial_k1 * r2 + self.radial_k2 * r2 * r2;
        [c[0] + dx * s, c[1] + dy * s]
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::camera::CameraWorld;

    /// A small noiseless scene, shared by the camera modules' tests.
    pub(in crate::camera) fn small() -> CameraSceneParams {
        CameraSceneParams {
            width: 160,
            height: 96,
            frames: 24,
            noise_sigma: 0.0,
            ..CameraSceneParams::default()
        }
    }

    #[test]
    fn invalid_parameters_name_the_field() {
        let p = CameraSceneParams {
            pan_deg: 70.0,
            ..small()
        };
        let e = CameraWorld::new(&p).unwrap_err().to_string();
        assert!(e.contains("pan_deg"), "{e}");
        let p = CameraSceneParams {
            reference: 99,
            ..small()
        };
        assert!(CameraWorld::new(&p)
            .unwrap_err()
            .to_string()
            .contains("reference"));
    }
}
