//! The tus `Upload-Metadata` header parser of `POST /v1/uploads`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // Header values reach the parser as `&str` (non-UTF-8 headers are ignored).
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(pairs) = vsynth::routes::uploads::parse_metadata(text) {
        assert!(pairs.len() <= text.len());
    }
});
