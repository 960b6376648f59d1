//! A camera that pans faster and faster until consecutive frames barely
//! overlap — ground truth for the panorama registration's low-overlap
//! warning (thesis §4.3.2; issue #16, "low overlap").
//!
//! # Model
//! The frames are frames of the camera scene ([`crate::camera`]): a pure pan
//! (no tilt, roll or zoom) over its textured world, sampled densely over a
//! quarter lap (`pan = pan_deg · sin(s)`, `s ∈ [0, π/2]`, monotone). The
//! delivered clip picks from that dense path the frames whose pan angles step
//! by a growing share of the field of view: the first step is `first_step`
//! of the frame width, the last `last_step`, linearly in between, so the
//! camera accelerates smoothly (a tracker that predicts constant velocity
//! keeps up) and consecutive frames overlap by about `1 − step` at the end.
//!
//! # Conventions (stable API)
//! * `homographies[i]` maps frame-`i` pixels to frame-0 pixels (the camera
//!   scene's convention; frame 0 is the reference).
//! * [`FastPan::overlaps`]`[i]` is the true share of frame `i`'s area that
//!   frame `i + 1` sees (a 12×12 grid of points, as the registration
//!   measures it).

use crate::camera::{CameraSceneParams, CameraWorld};
use nalgebra::Matrix3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vsynth_core::homography::frame_overlap;
use vsynth_core::{CoreError, Frame};

/// Parameters of the fast-pan clip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FastPanParams {
    /// Frame width in pixels (16..=4096).
    pub width: u32,
    /// Frame height in pixels (16..=4096).
    pub height: u32,
    /// Focal length as a multiple of the width (1..=10; 6 ≈ 9.5° field of view).
    pub focal_factor: f64,
    /// Pan step of the first pair, as a share of the frame width (0.01..=0.95).
    pub first_step: f64,
    /// Pan step of the last pair, as a share of the frame width (0.01..=0.95).
    pub last_step: f64,
    /// Number of frames (3..=64).
    pub frames: usize,
    /// Seed of the world texture and the noise.
    pub seed: u64,
    /// Standard deviation of additive sensor noise in 8-bit levels (0..=50).
    pub noise_sigma: f64,
}

impl Default for FastPanParams {
    fn default() -> Self {
        Self {
            width: 192,
            height: 108,
            focal_factor: 6.0,
            first_step: 0.05,
            last_step: 0.6,
            frames: 12,
            seed: 1,
            noise_sigma: 1.0,
        }
    }
}

impl FastPanParams {
    /// Check every field; the error names the offending one.
    pub fn validate(&self) -> Result<(), CoreError> {
        if !(3..=64).contains(&self.frames) {
            return Err(CoreError::invalid("frames", "3..=64", self.frames));
        }
        let ranges: [(&str, f64, f64, f64); 4] = [
            ("focal_factor", self.focal_factor, 1.0, 10.0),
            ("first_step", self.first_step, 0.01, 0.95),
            ("last_step", self.last_step, 0.01, 0.95),
            ("noise_sigma", self.noise_sigma, 0.0, 50.0),
        ];
        for (name, v, lo, hi) in ranges {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(CoreError::invalid(name, format!("{lo}..={hi}"), v));
            }
        }
        // The pan stays within the camera scene's ±40° (with a margin so the
        // dense path is not flat at its end).
        let fov = 2.0 * (0.5 / self.focal_factor).atan().to_degrees();
        let total = self.total_steps() * fov;
        if total > 36.0 {
            return Err(CoreError::invalid(
                "last_step",
                "steps whose sum × the field of view is ≤ 36°",
                format!("{total:.1}°"),
            ));
        }
        Ok(())
    }

    /// Sum of the pan steps in fields of view.
    fn total_steps(&self) -> f64 {
        let n = self.frames - 1;
        (0..n).map(|k| self.step(k)).sum()
    }

    /// Step `k` of `frames − 1`, as a share of the frame width.
    fn step(&self, k: usize) -> f64 {
        let n = (self.frames - 1).max(2) - 1;
        self.first_step + (self.last_step - self.first_step) * k as f64 / n as f64
    }
}

/// The rendered clip and its truth.
#[derive(Debug, Clone)]
pub struct FastPan {
    pub params: FastPanParams,
    pub frames: Vec<Frame>,
    /// Frame-`i` pixel → frame-0 pixel.
    pub homographies: Vec<Matrix3<f64>>,
    /// True overlap of frames `i` and `i + 1` (`frames − 1` entries).
    pub overlaps: Vec<f64>,
}

impl FastPan {
    /// Render the clip (frames in parallel).
    pub fn new(params: &FastPanParams) -> Result<Self, CoreError> {
        params.validate()?;
        let dense = 1200;
        let pan_deg = 40.0;
        let cam = CameraSceneParams {
            width: params.width,
            height: params.height,
            frames: dense,
            seed: params.seed,
            focal_factor: params.focal_factor,
            pan_deg,
            tilt_deg: 0.0,
            roll_deg: 0.0,
            zoom: 0.0,
            // A quarter lap over the dense clip: pan 0 → pan_deg, monotone.
            loops: 0.25,
            actors: 0,
            dynamic: false,
            noise_sigma: params.noise_sigma,
            ..CameraSceneParams::default()
        };
        let world = CameraWorld::new(&cam)?;
        let fov = 2.0 * (0.5 / params.focal_factor).atan().to_degrees();
        // Wanted pan angle per delivered frame → the dense frame closest to it.
        let mut angle = 0.0;
        let mut picks = vec![0usize];
        for k in 0..params.frames - 1 {
            angle += params.step(k) * fov;
            let s = (angle / pan_deg).clamp(0.0, 1.0).asin();
            let t = (s / std::f64::consts::FRAC_PI_2 * (dense - 1) as f64).round() as usize;
            picks.push(t.min(dense - 1));
        }
        let homographies: Vec<Matrix3<f64>> = picks
            .iter()
            .map(|&t| {
                world
                    .homography(t)
                    .ok_or_else(|| CoreError::invalid("frame", "an index of the clip", t))
            })
            .collect::<Result<_, _>>()?;
        let frames: Vec<Frame> = picks
            .par_iter()
            .map(|&t| world.frame(t))
            .collect::<Result<_, _>>()?;
        let overlaps = homographies
            .windows(2)
            .map(|h| frame_overlap(&h[0], &h[1], params.width, params.height))
            .collect();
        Ok(Self {
            params: params.clone(),
            frames,
            homographies,
            overlaps,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pan_accelerates_until_the_last_frames_overlap_by_about_one_minus_the_last_step() {
        let p = FastPanParams {
            width: 96,
            height: 54,
            ..FastPanParams::default()
        };
        let s = FastPan::new(&p).unwrap();
        assert_eq!(s.frames.len(), p.frames);
        assert_eq!(s.overlaps.len(), p.frames - 1);
        let (first, last) = (s.overlaps[0], s.overlaps[p.frames - 2]);
        assert!(first > 0.9, "{:?}", s.overlaps);
        assert!((last - 0.4).abs() < 0.1, "{:?}", s.overlaps);
        // Overlap shrinks step by step (within the 12×12 grid's resolution).
        assert!(
            s.overlaps.windows(2).all(|o| o[1] <= o[0] + 0.02),
            "{:?}",
            s.overlaps
        );
        // The homographies are the camera scene's: frame 0 is the reference.
        assert!((s.homographies[0] - Matrix3::identity()).norm() < 1e-9);
    }

    #[test]
    fn steps_beyond_the_scene_pan_range_are_refused_by_name() {
        let p = FastPanParams {
            focal_factor: 1.0,
            frames: 30,
            ..FastPanParams::default()
        };
        let e = FastPan::new(&p).unwrap_err();
        assert!(e.to_string().contains("last_step"), "{e}");
    }
}
