//! BVH motion capture, through the importer `skeleton.import` calls.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vsynth_sprites::import::{import, ImportInput, ImportParams, SkeletonFormat};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let input = ImportInput { text, asf: None };
    let _ = import(SkeletonFormat::Bvh, &input, &ImportParams::default());
});
