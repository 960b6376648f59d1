//! Per-frame features and pairwise homographies (thesis §4.3.2.1): frames
//! are read once into compact luma planes with their Shi–Tomasi corners;
//! a pair is matched by tracking frame i's corners into frame j with the
//! pyramidal Lucas–Kanade tracker, starting from a predicted homography (the
//! equivalent of pre-warping with the target's warp), then RANSAC + LM.

use nalgebra::Matrix3;
use rayon::prelude::*;
use vsynth_core::homography::{apply, estimate_homography, Correspondence, HomographyParams};
use vsynth_core::imgproc::pyramid::downsample;
use vsynth_core::imgproc::Plane;
use vsynth_core::progress::{checkpoint, Progress};
use vsynth_core::track::{shi_tomasi, track_points, CornerParams, LkParams, LkPyramid};
use vsynth_core::video::FrameSource;

use super::RegisterParams;
use crate::lens::RadialDistortion;
use crate::PanoramaError;

/// One frame at working resolution: 8-bit luma and its corners.
pub(crate) struct FrameFeatures {
    pub luma: Vec<u8>,
    pub corners: Vec<[f32; 2]>,
}

/// All frames at working resolution.
pub(crate) struct FeatureStore {
    pub width: usize,
    pub height: usize,
    /// Working pixel = full pixel × `scale` (1 or a power of ½).
    pub scale: f64,
    pub frames: Vec<FrameFeatures>,
    /// Lens in working coordinates: corners and tracks are undistorted
    /// before RANSAC, so pair homographies act on undistorted pixels.
    pub lens: RadialDistortion,
}

/// Inlier correspondences kept per link at most (for the lens estimation).
pub(crate) const MAX_KEPT_MATCHES: usize = 48;

/// A measured homography between two frames (working coordinates).
#[derive(Debug, Clone)]
pub(crate) struct PairFit {
    /// Frame `i` → frame `j`.
    pub h: Matrix3<f64>,
    pub inliers: usize,
    pub tracked: usize,
    /// Corners offered to the tracker (predicted inside frame j).
    pub offered: usize,
    pub rms_px: f64,
    /// Up to [`MAX_KEPT_MATCHES`] inlier correspondences (frame `i` point,
    /// frame `j` point) in *distorted* working pixels, spread over the inliers.
    pub matches: Vec<([f64; 2], [f64; 2])>,
}

impl FeatureStore {
    /// Read every frame once (in order), downscale to the working width and detect corners.
    pub fn read(
        source: &mut dyn FrameSource,
        params: &RegisterParams,
        progress: &dyn Progress,
    ) -> Result<Self, PanoramaError> {
        let info = source.info().clone();
        let n = info.frame_count as usize;
        let (mut w, mut h) = (info.width as usize, info.height as usize);
        let mut scale = 1.0;
        let mut halvings = 0;
        while w > params.max_working_width && w >= 64 {
            w = w.div_ceil(2);
            h = h.div_ceil(2);
            scale *= 0.5;
            halvings += 1;
        }
        let corner_params = CornerParams {
            max_corners: params.max_corners,
            quality: 0.01,
            min_distance: (w as f32 / 60.0).max(4.0),
            window_radius: 2,
            border: 8,
        };
        let mut frames = Vec::with_capacity(n);
        // Frames are decoded in order, a few at a time, and their luma,
        // downscaling and corners computed in parallel (a bounded number of
        // RGB frames in memory).
        let batch = 2 * rayon::current_num_threads().max(1);
        let mut start = 0;
        while start < n {
            let end = (start + batch).min(n);
            let mut raw = Vec::with_capacity(end - start);
            for i in start..end {
                checkpoint(progress)?;
                if i % 8 == 0 {
                    progress.report("registration: features", i as f64 / n as f64, "");
                }
                raw.push(source.frame(i as u64)?);
            }
            let done: Vec<Result<FrameFeatures, PanoramaError>> = raw
                .into_par_iter()
                .map(|f| {
                    let mut plane = Plane::luma(&f);
                    drop(f);
                    for _ in 0..halvings {
                        plane = downsample(&plane);
                    }
                    let corners = shi_tomasi(&plane, None, &corner_params)?
                        .into_iter()
                        .map(|c| c.position)
                        .collect();
                    let luma = plane
                        .data
                        .iter()
                        .map(|v| (v * 255.0).round().clamp(0.0, 255.0) as u8)
                        .collect();
                    Ok(FrameFeatures { luma, corners })
                })
                .collect();
            for f in done {
                frames.push(f?);
            }
            start = end;
        }
        Ok(Self {
            width: w,
            height: h,
            scale,
            frames,
            lens: RadialDistortion::new(0.0, 0.0, info.width, info.height).scaled(scale),
        })
    }

    pub fn pyramid(&self, i: usize, levels: usize) -> LkPyramid {
        let data = self.frames[i]
            .luma
            .iter()
            .map(|&v| v as f32 / 255.0)
            .collect();
        LkPyramid::new(
            Plane {
                width: self.width,
                height: self.height,
                data,
            },
            levels,
        )
    }

    /// Match frame `i` to frame `j` starting from `guess` (i → j).
    pub fn match_pair(
        &self,
        i: usize,
        j: usize,
        guess: &Matrix3<f64>,
        pyr_i: &LkPyramid,
        pyr_j: &LkPyramid,
        params: &RegisterParams,
    ) -> Option<PairFit> {
        let (w, h) = (self.width as f64, self.height as f64);
        let margin = 8.0;
        let lens = &self.lens;
        let mut pts = Vec::new();
        let mut guesses = Vec::new();
        for &p in &self.frames[i].corners {
            // `guess` acts on undistorted pixels; the tracker on delivered ones.
            let q = apply(guess, lens.undistort([p[0] as f64, p[1] as f64]));
            let Some(q) = lens.distort(q) else { continue };
            if q[0] >= margin
                && q[1] >= margin
                && q[0] <= w - 1.0 - margin
                && q[1] <= h - 1.0 - margin
            {
                pts.push(p);
                guesses.push([q[0] as f32, q[1] as f32]);
            }
        }
        if pts.len() < params.min_inliers {
            return None;
        }
        // RANSAC rejects bad tracks, so the forward-backward pass is not worth its cost.
        let lk = LkParams {
            window_radius: 6,
            levels: params.pyramid_levels,
            max_iterations: 15,
            forward_backward: false,
            ..LkParams::default()
        };
        let tracked = track_points(pyr_i, pyr_j, &pts, Some(&guesses), &lk).ok()?;
        let raw: Vec<([f64; 2], [f64; 2])> = pts
            .iter()
            .zip(&tracked)
            .filter(|(_, t)| t.is_ok())
            .map(|(p, t)| {
                (
                    [p[0] as f64, p[1] as f64],
                    [t.position[0] as f64, t.position[1] as f64],
                )
            })
            .collect();
        let corr: Vec<Correspondence> = raw
            .iter()
            .map(|(a, b)| Correspondence {
                src: lens.undistort(*a),
                dst: lens.undistort(*b),
            })
            .collect();
        if corr.len() < params.min_inliers.max(8) {
            return None;
        }
        let hp = HomographyParams {
            ransac: vsynth_core::homography::RansacParams {
                threshold: params.inlier_threshold_px * params.inlier_threshold_px * 2.0,
                seed: (i as u64) << 32 | j as u64,
                ..Default::default()
            },
            ..HomographyParams::default()
        };
        let fit = estimate_homography(&corr, &hp).ok()?;
        let inl: Vec<([f64; 2], [f64; 2])> = raw
            .iter()
            .zip(&fit.inliers)
            .filter(|(_, &ok)| ok)
            .map(|(m, _)| *m)
            .collect();
        let stride = inl.len().div_ceil(MAX_KEPT_MATCHES).max(1);
        let matches = inl.into_iter().step_by(stride).collect();
        Some(PairFit {
            h: fit.h,
            inliers: fit.inlier_count,
            tracked: corr.len(),
            offered: pts.len(),
            rms_px: fit.rms_error,
            matches,
        })
    }
}

/// Normalised centroid distance of two frame footprints in the mosaic (eq. 4.9).
pub(crate) fn overlap_distance(hi: &Matrix3<f64>, hj: &Matrix3<f64>, w: f64, h: f64) -> f64 {
    let foot = |m: &Matrix3<f64>| {
        let cs = [
            [0.0, 0.0],
            [w - 1.0, 0.0],
            [w - 1.0, h - 1.0],
            [0.0, h - 1.0],
        ]
        .map(|p| apply(m, p));
        let c = [
            cs.iter().map(|p| p[0]).sum::<f64>() / 4.0,
            cs.iter().map(|p| p[1]).sum::<f64>() / 4.0,
        ];
        // Diameter: the longer diagonal.
        let d = (cs[0][0] - cs[2][0])
            .hypot(cs[0][1] - cs[2][1])
            .max((cs[1][0] - cs[3][0]).hypot(cs[1][1] - cs[3][1]));
        (c, d)
    };
    let ((ci, di), (cj, dj)) = (foot(hi), foot(hj));
    let dist = (ci[0] - cj[0]).hypot(ci[1] - cj[1]);
    let v = (dist - (di - dj).abs() / 2.0).max(0.0) / di.min(dj).max(1e-9);
    if v.is_finite() {
        v
    } else {
        f64::INFINITY
    }
}
