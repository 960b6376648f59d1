//! ZIP and TAR archives of PNG/JPEG frames, and single PNG/JPEG stills.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vsynth_core::video::MediaFormat;

mod common;

fuzz_target!(|data: &[u8]| {
    common::exercise_media(
        data,
        "archive",
        &[
            MediaFormat::Zip,
            MediaFormat::Tar,
            MediaFormat::Png,
            MediaFormat::Jpeg,
        ],
    );
});
