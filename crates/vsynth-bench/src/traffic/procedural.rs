//! Bridge to the procedural traffic scene of `vsynth-scenes`: build a source
//! clip with exact annotations (windows, silhouettes) from a script, and turn
//! synthesis ground truth back into a script the scene renders directly, so a
//! resynthesised scenario can be compared with directly rendered truth.

use vsynth_core::video::MemorySource;
use vsynth_core::Frame;
use vsynth_scenes::traffic::{
    demo_tracks, Occluder, PlacedVehicle, ScriptTrack, TrafficScene, TrafficSceneConfig,
    VehicleTruth,
};

use vsynth_traffic::annotation::{Keyframe, Rect, VehicleAnnotation};
use vsynth_traffic::TrafficError;

/// Margin (metres) of the scene windows around vehicle and shadow.
pub const WINDOW_MARGIN_M: f64 = 0.3;

/// A rendered source clip with its script, truth and annotations.
pub struct ProceduralClip {
    pub scene: TrafficScene,
    pub tracks: Vec<ScriptTrack>,
    pub frames: Vec<Frame>,
    pub truth: Vec<Vec<VehicleTruth>>,
    pub annotations: Vec<VehicleAnnotation>,
}

impl ProceduralClip {
    /// The clip as a frame source.
    pub fn source(&self, fps: f64) -> Result<MemorySource, TrafficError> {
        Ok(MemorySource::new(self.frames.clone(), fps)?)
    }
}

fn placed(t: &ScriptTrack, z: f64) -> PlacedVehicle {
    PlacedVehicle {
        id: t.id,
        kind: t.kind.clone(),
        lane: t.lane,
        z_m: z,
    }
}

/// Lowest image row (fraction) covered by a bridge, 0 when there is none.
fn bridge_bottom(cfg: &TrafficSceneConfig) -> f64 {
    cfg.occluders
        .iter()
        .filter_map(|o| match o {
            Occluder::Bridge { y1, .. } => Some(*y1),
            _ => None,
        })
        .fold(0.0, f64::max)
}

/// Keyframes of a track (`count` ≥ 3, evenly spread over the frames where its window is
/// inside the image and entirely below the bridge, first and last included).
pub fn annotate(scene: &TrafficScene, t: &ScriptTrack, count: usize) -> Option<VehicleAnnotation> {
    let cfg = &scene.config;
    let yb = bridge_bottom(cfg) * cfg.height as f64 + 1.0;
    let ok: Vec<(usize, Rect)> = t
        .z_per_frame
        .iter()
        .enumerate()
        .filter_map(|(f, z)| {
            let z = (*z)?;
            let w = scene.window(&placed(t, z), WINDOW_MARGIN_M);
            let r = Rect::new(w[0], w[1], w[2], w[3]);
            (r.inside(cfg.width, cfg.height) && r.y0 > yb && r.width() >= 6.0).then_some((f, r))
        })
        .collect();
    let count = count.max(3);
    if ok.len() < count {
        return None;
    }
    let pick: Vec<usize> = (0..count)
        .map(|i| i * (ok.len() - 1) / (count - 1))
        .collect();
    let keyframes = pick
        .iter()
        .map(|&i| {
            let (f, r) = ok[i];
            let z = t.z_per_frame[f].unwrap_or(0.0);
            Keyframe {
                frame: f as u64,
                window: r,
                mask: scene.outline(&placed(t, z)),
            }
        })
        .collect();
    Some(VehicleAnnotation {
        id: Some(format!("car{}", t.id)),
        lane: None,
        keyframes,
    })
}

/// Render `frames` frames of `n` isolated vehicles on a `width`×`height` road, annotated
/// with 3 keyframes each (as in the thesis).
pub fn procedural_clip(
    width: u32,
    height: u32,
    n: usize,
    frames: usize,
    seed: u64,
) -> ProceduralClip {
    procedural_clip_with_keyframes(width, height, n, frames, seed, 3)
}

/// As [`procedural_clip`] with `keyframes` keyframes per vehicle.
pub fn procedural_clip_with_keyframes(
    width: u32,
    height: u32,
    n: usize,
    frames: usize,
    seed: u64,
    keyframes: usize,
) -> ProceduralClip {
    let mut cfg = TrafficSceneConfig::with_size(width, height);
    cfg.seed = seed;
    let scene = TrafficScene::new(cfg);
    let tracks = demo_tracks(&scene, n, frames);
    let rendered: Vec<(Frame, Vec<VehicleTruth>)> = {
        use rayon::prelude::*;
        (0..frames)
            .into_par_iter()
            .map(|f| scene.render_script_frame(&tracks, f, true))
            .collect()
    };
    let (frames, truth): (Vec<Frame>, Vec<Vec<VehicleTruth>>) = rendered.into_iter().unzip();
    let annotations = tracks
        .iter()
        .filter_map(|t| annotate(&scene, t, keyframes))
        .collect();
    ProceduralClip {
        scene,
        tracks,
        frames,
        truth,
        annotations,
    }
}
