//! Vehicle annotations (the `vehicles` of `traffic.analyze`), checked as the
//! server checks them against the probed video.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vsynth_traffic::annotation::{validate_annotations, VehicleAnnotation};

fuzz_target!(|data: &[u8]| {
    let Ok(vehicles) = serde_json::from_slice::<Vec<VehicleAnnotation>>(data) else {
        return;
    };
    let _ = validate_annotations(&vehicles, 320, 240, 500);
    let _ = validate_annotations(&vehicles, 1, 1, 1);
});
