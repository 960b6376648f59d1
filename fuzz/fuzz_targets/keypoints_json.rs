//! COCO-17 and OpenPose BODY_25 keypoint JSON, through `skeleton.import`'s importer.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vsynth_sprites::import::{import, ImportInput, ImportParams, SkeletonFormat};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let input = ImportInput { text, asf: None };
    let params = ImportParams::default();
    let _ = import(SkeletonFormat::Coco17, &input, &params);
    let _ = import(SkeletonFormat::Openpose25, &input, &params);
});
