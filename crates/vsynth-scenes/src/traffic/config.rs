//! What a traffic scene is made of: the camera, road and rendering settings
//! ([`TrafficSceneConfig`]), its occluders, the vehicles placed in a frame and
//! the ground truth returned for each.

use serde::{Deserialize, Serialize};
use vsynth_core::geometry::Point;

/// A static screen-space occluder drawn over the vehicles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Occluder {
    /// A bridge deck across the whole image between rows `y0..y1` (fractions of the height).
    Bridge { y0: f64, y1: f64 },
    /// A vertical lamp post at column `x` (fraction of the width), `width` pixels wide,
    /// from the bottom of the image up to row `top` (fraction of the height).
    LampPost { x: f64, width: f64, top: f64 },
}

/// Camera, road and rendering settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrafficSceneConfig {
    pub width: u32,
    pub height: u32,
    /// Focal length in pixels.
    pub focal_px: f64,
    /// Camera height above the road in metres.
    pub camera_height_m: f64,
    /// Image row of the horizon (fraction of the height).
    pub horizon: f64,
    /// Number of lanes, all driving toward the camera.
    pub lanes: usize,
    pub lane_width_m: f64,
    /// Lateral camera position relative to the left road edge, metres.
    pub camera_lateral_m: f64,
    /// Shadow offset on the road per metre of height: (lateral, along the road).
    pub sun: [f64; 2],
    /// Fraction of light removed inside the umbra (0..1).
    pub shadow_strength: f64,
    /// Std-dev of the additive Gaussian sensor noise, in 8-bit levels.
    pub noise_sigma: f64,
    pub occluders: Vec<Occluder>,
    pub seed: u64,
    /// Samples per pixel axis (n×n stratified samples per pixel, n ≥ 1).
    #[serde(default = "default_supersampling")]
    pub supersampling: u32,
    /// Std-dev in pixels of the Gaussian optical point-spread (0 = none).
    #[serde(default = "default_psf_sigma")]
    pub psf_sigma_px: f64,
}

fn default_supersampling() -> u32 {
    4
}

fn default_psf_sigma() -> f64 {
    0.5
}

impl Default for TrafficSceneConfig {
    fn default() -> Self {
        Self::with_size(320, 240)
    }
}

impl TrafficSceneConfig {
    /// The default road scaled to `width`×`height`.
    pub fn with_size(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            focal_px: width as f64,
            camera_height_m: 6.0,
            horizon: 0.22,
            lanes: 3,
            lane_width_m: 3.5,
            camera_lateral_m: 5.25,
            sun: [0.55, 0.15],
            shadow_strength: 0.45,
            noise_sigma: 2.0,
            occluders: vec![
                Occluder::Bridge { y0: 0.26, y1: 0.34 },
                Occluder::LampPost {
                    x: 0.93,
                    width: 0.012 * width as f64 + 1.0,
                    top: 0.3,
                },
            ],
            seed: 1,
            supersampling: default_supersampling(),
            psf_sigma_px: default_psf_sigma(),
        }
    }
}

/// The shape and paint of one vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleKind {
    pub length_m: f64,
    pub width_m: f64,
    pub height_m: f64,
    pub color: [u8; 3],
    /// Varies stripes and window layout.
    pub style: u64,
}

impl VehicleKind {
    /// A palette of `n` distinct vehicles (cars, a van, a small truck, ...).
    pub fn palette(n: usize) -> Vec<VehicleKind> {
        const BASE: [(f64, f64, f64, [u8; 3]); 8] = [
            (4.2, 1.8, 1.45, [190, 30, 35]),
            (4.6, 1.85, 1.5, [40, 70, 170]),
            (5.2, 2.0, 2.1, [225, 225, 215]),
            (3.8, 1.7, 1.5, [40, 140, 60]),
            (7.0, 2.4, 2.8, [230, 180, 40]),
            (4.4, 1.8, 1.4, [60, 60, 65]),
            (4.8, 1.9, 1.6, [150, 150, 160]),
            (4.0, 1.75, 1.5, [120, 50, 140]),
        ];
        (0..n)
            .map(|i| {
                let (l, w, h, c) = BASE[i % BASE.len()];
                VehicleKind {
                    length_m: l,
                    width_m: w,
                    height_m: h,
                    color: c,
                    style: i as u64,
                }
            })
            .collect()
    }
}

/// One vehicle in one frame: its kind, lane and the distance of its front from the camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlacedVehicle {
    pub id: u64,
    pub kind: VehicleKind,
    pub lane: usize,
    /// Distance of the front face from the camera along the road, metres.
    pub z_m: f64,
}

/// Exact ground truth of one rendered vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleTruth {
    pub id: u64,
    /// Silhouette polygon in image coordinates (unclipped).
    pub outline: Vec<Point>,
    /// Inclusive pixel box `[x0, y0, x1, y1]` of the visible instance mask; None when invisible.
    pub visible_box: Option<[u32; 4]>,
    /// Visible mask pixels over the silhouette area.
    pub visible_fraction: f64,
    /// Visible pixels of this vehicle (instance mask), as image indices `y*width+x`.
    pub mask_pixels: Vec<u32>,
}
