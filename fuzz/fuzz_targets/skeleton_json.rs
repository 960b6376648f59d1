//! Skeleton-sequence JSON (`skeleton.import` format `json`, the skeleton
//! documents of `sprites.animate`) and topology JSON.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vsynth_sprites::import::{import, ImportInput, ImportParams, SkeletonFormat};
use vsynth_sprites::skeleton::{SkeletonSequence, Topology};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let input = ImportInput { text, asf: None };
    let _ = import(SkeletonFormat::Json, &input, &ImportParams::default());
    if let Ok(seq) = SkeletonSequence::from_json(text) {
        // As `sprites.animate` checks source skeletons against its video.
        if seq.validate(Some((320, 240))).is_ok() {
            let mut filled = seq.clone();
            filled.fill_gaps();
            let _ = filled.to_json();
        }
    }
    if let Ok(t) = Topology::from_json(text) {
        if t.validate().is_ok() {
            let _ = t.children();
            let _ = t.adjacent_limb_pairs();
        }
    }
});
