//! A procedural static-camera traffic scene with exact ground truth, for
//! validating the rigid-object pipeline of thesis chapter 2 (§2.3–2.4).
//!
//! A pinhole camera at height `camera_height_m` looks down a straight road
//! with several lanes; vehicles are textured boxes of different sizes and
//! colours that drive toward the camera (so their image speed grows with
//! perspective), cast soft shadows sideways on the road, and pass under a
//! bridge and behind a lamp post. Sensor noise is seeded per frame and pixel.
//!
//! Sensor model: each pixel integrates the scene over its area with
//! `supersampling`² stratified samples (an n-rooks pattern: every sample has its
//! own sub-pixel column and row, so an edge moving across the pixel changes its
//! value in `supersampling`² steps instead of `supersampling`), then a Gaussian
//! optical point-spread of `psf_sigma_px` (lens + demosaicing) blurs the whole
//! image — road, shadows, vehicles and occluders alike — before the sensor noise
//! is added and the values are quantised to 8 bits.
//!
//! The scene renders any arrangement of vehicles ([`PlacedVehicle`]: kind,
//! lane, distance) exactly, returning per vehicle its silhouette polygon,
//! visible box, visible fraction and instance mask. It has no dependency on
//! the traffic crate: scenarios are described with plain per-frame
//! distances ([`ScriptTrack`]).
//!
//! # Files
//! * `config.rs`: the settings, occluders, vehicles and their truth;
//! * `geometry.rs`: projection, silhouettes, faces, shadows and windows;
//! * `sensor.rs`: the sample pattern, the point-spread and the seeded noise;
//! * `render.rs`: [`TrafficScene`], the background and the frame renderer;
//! * `script.rs`: [`ScriptTrack`] clips and [`demo_tracks`].

mod config;
mod geometry;
mod render;
mod script;
mod sensor;

pub use config::{Occluder, PlacedVehicle, TrafficSceneConfig, VehicleKind, VehicleTruth};
pub use render::TrafficScene;
pub use script::{demo_tracks, ScriptTrack};
