//! CMU ASF skeleton + AMC motion (the input is `asf NUL amc`), through the
//! importer `skeleton.import` calls.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vsynth_sprites::import::{asf, import, ImportInput, ImportParams, SkeletonFormat};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (asf_text, amc_text) = text.split_once('\0').unwrap_or((text, ""));
    // The ASF parser alone, as every AMC import starts with it.
    let _ = asf::parse_asf(asf_text);
    let input = ImportInput {
        text: amc_text,
        asf: Some(asf_text),
    };
    let _ = import(SkeletonFormat::Amc, &input, &ImportParams::default());
});
