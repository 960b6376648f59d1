//! The virtual camera path of `panorama.augment`: user keyframes and
//! smoothing over a calibration of `frames` frames.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vsynth_panorama::augment::camera::{rotation_path, Calibration, CameraPose, Keyframe};

#[derive(serde::Deserialize)]
struct Input {
    #[serde(default)]
    frames: u8,
    #[serde(default)]
    keyframes: Vec<Keyframe>,
    #[serde(default)]
    smoothing: f64,
    /// Frames left unregistered (every n-th), 0 = none.
    #[serde(default)]
    gaps: u8,
}

fuzz_target!(|data: &[u8]| {
    let Ok(input) = serde_json::from_slice::<Input>(data) else {
        return;
    };
    let n = usize::from(input.frames).max(1);
    let pose = CameraPose {
        focal: 100.0,
        rotation: nalgebra::Rotation3::identity(),
    };
    let cal = Calibration {
        reference_focal: 100.0,
        center: (50.0, 40.0),
        poses: (0..n)
            .map(|i| (input.gaps == 0 || i % usize::from(input.gaps) != 0).then_some(pose))
            .collect(),
    };
    if let Ok(path) = rotation_path(&cal, &input.keyframes, input.smoothing) {
        assert_eq!(path.len(), n);
    }
});
