//! Test support for every crate's tests: where the shared real footage is,
//! and skips that are visible.
//!
//! A test that cannot run here (a tool or the shared data set is missing)
//! prints a notice and passes, so `cargo test` works on a bare machine. With
//! `VSYNTH_REQUIRE_ALL=1` (set by CI, which installs every tool) such a skip
//! is a failure instead. The shared data set (`../shared/data`) may be
//! declared absent with `VSYNTH_SHARED_DATA_OPTIONAL=1`, which `.ci/run`
//! sets, loudly, only when it cannot find the folder.

use std::path::PathBuf;

/// Whether a test that cannot run must fail (`VSYNTH_REQUIRE_ALL=1`).
pub fn require_all() -> bool {
    std::env::var("VSYNTH_REQUIRE_ALL").as_deref() == Ok("1")
}

/// `ok`, after failing (under [`require_all`]) or printing a notice when
/// `what` is missing. Use as `if !require("ffmpeg", have_ffmpeg) { return; }`.
pub fn require(what: &str, ok: bool) -> bool {
    if !ok {
        assert!(
            !require_all(),
            "{what} is missing and VSYNTH_REQUIRE_ALL=1: the test cannot be skipped"
        );
        eprintln!("notice: {what} is missing; skipping this test");
    }
    ok
}

/// The shared data folder (`VSYNTH_SHARED_DATA`, else `shared/data` beside
/// the workspace, else `/work/shared/data`), if present.
pub fn shared_data_dir() -> Option<PathBuf> {
    let workspace = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../..");
    std::env::var_os("VSYNTH_SHARED_DATA")
        .map(PathBuf::from)
        .into_iter()
        .chain([
            workspace.join("shared/data"),
            PathBuf::from("/work/shared/data"),
        ])
        .find(|p| p.is_dir())
}

/// A file of the shared data set (`rel` below it, e.g.
/// `video/traffic_overpass.avi`), or None with a notice; under
/// [`require_all`] a missing file fails unless the whole data set is
/// declared optional (`VSYNTH_SHARED_DATA_OPTIONAL=1`).
pub fn shared_file(rel: &str) -> Option<PathBuf> {
    let found = shared_data_dir()
        .map(|d| d.join(rel))
        .filter(|p| p.is_file());
    if found.is_none() {
        let optional = std::env::var("VSYNTH_SHARED_DATA_OPTIONAL").as_deref() == Ok("1");
        assert!(
            optional || !require_all(),
            "the shared data file {rel} is missing and VSYNTH_REQUIRE_ALL=1"
        );
        eprintln!("notice: the shared data file {rel} is missing; skipping this test");
    }
    found
}
