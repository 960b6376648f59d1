//! Traffic scenarios (explicit, or built from a preset with fuzzed preset
//! options) checked against a small analysed scene, as `traffic.synthesize` does.
//!
//! Input: one selector byte (bit 0: explicit scenario or preset; the rest
//! picks the preset), then JSON.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use vsynth_bench::traffic::procedural::procedural_clip;
use vsynth_core::NoProgress;
use vsynth_traffic::analyze::{analyze, AnalyzeParams};
use vsynth_traffic::scenario::{preset, PresetParams, Scenario, PRESETS};
use vsynth_traffic::scene::Scene;

/// A tiny procedural clip with two vehicles, analysed once per process.
fn scene() -> &'static Scene {
    static SCENE: OnceLock<Scene> = OnceLock::new();
    SCENE.get_or_init(|| {
        let clip = procedural_clip(192, 144, 2, 60, 7);
        let mut src = clip.source(25.0).expect("source");
        analyze(
            &mut src,
            &clip.annotations,
            &AnalyzeParams::default(),
            &NoProgress,
        )
        .expect("the fixture scene analyses")
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((&sel, json)) = data.split_first() else {
        return;
    };
    let scene = scene();
    if sel & 1 == 0 {
        if let Ok(s) = serde_json::from_slice::<Scenario>(json) {
            let _ = s.validate(scene);
        }
    } else if let Ok(p) = serde_json::from_slice::<PresetParams>(json) {
        let name = PRESETS[(sel as usize >> 1) % PRESETS.len()];
        if let Ok(s) = preset(scene, name, &p) {
            let _ = s.validate(scene);
        }
    }
});
