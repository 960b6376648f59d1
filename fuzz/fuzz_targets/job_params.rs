//! Every job kind's submission-time params validation (`JobKind::validate`
//! and the admission memory estimate), as `POST /v1/jobs` runs them.
//!
//! Input: one byte picking the kind, one byte of input flags, then the
//! params JSON.
#![no_main]

use std::collections::BTreeMap;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use serde_json::Value;
use vsynth::jobs::{InputFile, InputKind, Registry};
use vsynth_core::video::VideoInfo;

fn registry() -> &'static Registry {
    static R: OnceLock<Registry> = OnceLock::new();
    R.get_or_init(Registry::builtin)
}

fn video_input(w: u32, h: u32, frames: u64) -> InputFile {
    InputFile {
        asset_id: Some("asset".into()),
        sha256: "0".repeat(64),
        media_type: "video/x-yuv4mpeg".into(),
        video: Some(VideoInfo {
            width: w,
            height: h,
            frame_count: frames,
            fps: 25.0,
            container: "y4m".into(),
            codec: None,
        }),
        path: "/nonexistent".into(),
        cache_dir: "/nonexistent".into(),
    }
}

fuzz_target!(|data: &[u8]| {
    let [k, flags, json @ ..] = data else {
        return;
    };
    let names = registry().names();
    let kind = registry()
        .get(names[*k as usize % names.len()])
        .expect("a registered kind");
    // The server parses the whole body with serde_json's recursion limit.
    let Ok(params) = serde_json::from_slice::<Value>(json) else {
        return;
    };
    // Video inputs present (probed, as after upload) or absent; documents
    // and job outputs are absent (they are read from disk).
    let mut inputs = BTreeMap::new();
    if flags & 1 == 1 {
        let (w, h, n) = if flags & 2 == 2 {
            (8192, 8192, 100_000)
        } else {
            (64, 48, 30)
        };
        for spec in kind.inputs() {
            if spec.kind == InputKind::Video {
                inputs.insert(spec.name.to_string(), video_input(w, h, n));
            }
        }
    }
    if let Ok(normalised) = kind.validate(&params, &inputs) {
        let _ = kind.memory_estimate(&normalised, &inputs);
        // Validation is idempotent: the stored params validate again.
        kind.validate(&normalised, &inputs)
            .expect("normalised params validate again");
    }
});
