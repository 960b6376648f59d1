//! Scripted clips: vehicles given by their distance per frame
//! ([`ScriptTrack`]), the frame of a script, and [`demo_tracks`], a clip of
//! isolated vehicles at constant speeds.

use serde::{Deserialize, Serialize};
use vsynth_core::Frame;

use super::config::{PlacedVehicle, VehicleKind, VehicleTruth};
use super::render::TrafficScene;
use super::sensor::unit;

/// A vehicle's path through a clip: its distance per frame (None = absent).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScriptTrack {
    pub id: u64,
    pub kind: VehicleKind,
    pub lane: usize,
    pub z_per_frame: Vec<Option<f64>>,
}

impl ScriptTrack {
    /// A vehicle driving toward the camera at a constant `speed` (m/frame) from
    /// `z_start` at frame `entry`, present while it has not fully passed `z_end`.
    #[allow(clippy::too_many_arguments)]
    pub fn constant_speed(
        id: u64,
        kind: VehicleKind,
        lane: usize,
        frames: usize,
        entry: f64,
        speed: f64,
        z_start: f64,
        z_end: f64,
    ) -> Self {
        let z_per_frame = (0..frames)
            .map(|f| {
                let z = z_start - speed * (f as f64 - entry);
                (f as f64 >= entry && z > z_end - kind.length_m).then_some(z)
            })
            .collect();
        Self {
            id,
            kind,
            lane,
            z_per_frame,
        }
    }
}

impl TrafficScene {
    /// Render frame `f` of a script: every track present in that frame.
    pub fn render_script_frame(
        &self,
        tracks: &[ScriptTrack],
        f: usize,
        noise: bool,
    ) -> (Frame, Vec<VehicleTruth>) {
        let placed: Vec<PlacedVehicle> = tracks
            .iter()
            .filter_map(|t| {
                t.z_per_frame
                    .get(f)
                    .copied()
                    .flatten()
                    .map(|z| PlacedVehicle {
                        id: t.id,
                        kind: t.kind.clone(),
                        lane: t.lane,
                        z_m: z,
                    })
            })
            .collect();
        self.render(&placed, f as u64, noise)
    }
}

/// A clip of `frames` frames in which `n` vehicles of distinct kinds drive toward the
/// camera at constant speeds on alternating lanes, entering one after another so that
/// each is isolated from the others (the input of an analysis test). Speeds are in m/frame.
pub fn demo_tracks(scene: &TrafficScene, n: usize, frames: usize) -> Vec<ScriptTrack> {
    let kinds = VehicleKind::palette(n);
    let c = &scene.config;
    let z_start = 75.0;
    let z_end = scene.ground_z_at_row(c.height as f64 * 1.05);
    kinds
        .into_iter()
        .enumerate()
        .map(|(i, kind)| {
            let lane = i % c.lanes;
            let speed = (z_start - z_end) / (frames as f64 * 0.55)
                * (0.9 + 0.2 * unit(c.seed ^ (i as u64 + 99)));
            let entry = (i as f64 * frames as f64 * 0.45 / n.max(1) as f64).round();
            ScriptTrack::constant_speed(i as u64, kind, lane, frames, entry, speed, z_start, z_end)
        })
        .collect()
}
