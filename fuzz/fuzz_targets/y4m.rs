//! The native YUV4MPEG2 reader: probe at upload, open and frame reads in jobs.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vsynth_core::video::MediaFormat;

mod common;

fuzz_target!(|data: &[u8]| {
    common::exercise_media(data, "y4m", &[MediaFormat::Y4m]);
});
