//! The README's walkthrough on the whole shared real clip `traffic_overpass.avi`:
//! propose → analyze every proposal, strictly. Analysis must refuse none of them.
//! Skipped with a notice when the data folder or ffmpeg is absent, unless
//! `VSYNTH_REQUIRE_ALL=1`, where that fails.

use std::path::PathBuf;

use vsynth_core::progress::WarningLog;
use vsynth_core::video::{open, MediaLimits};
use vsynth_traffic::{analyze, propose, AnalyzeParams, ProposeParams};

fn clip() -> Option<PathBuf> {
    let rel = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/video/traffic_overpass.avi");
    let found = [
        rel,
        PathBuf::from("/work/shared/data/video/traffic_overpass.avi"),
    ]
    .into_iter()
    .find(|p| p.exists());
    if found.is_none() {
        assert!(
            std::env::var("VSYNTH_REQUIRE_ALL").as_deref() != Ok("1"),
            "shared/data/video/traffic_overpass.avi is missing and VSYNTH_REQUIRE_ALL=1"
        );
        println!("NOTICE: shared data folder not found; skipping the real-clip test");
    }
    found
}

#[test]
fn every_proposal_on_the_real_overpass_clip_is_accepted_by_a_strict_analysis() {
    let Some(path) = clip() else { return };
    let cache = std::env::temp_dir().join(format!("vsynth_traffic_real_{}", std::process::id()));
    std::fs::create_dir_all(&cache).unwrap();
    let mut src = match open(&path, &MediaLimits::default(), &cache) {
        Ok(s) => s,
        Err(e) => {
            assert!(
                std::env::var("VSYNTH_REQUIRE_ALL").as_deref() != Ok("1"),
                "cannot decode the clip ({e}) and VSYNTH_REQUIRE_ALL=1"
            );
            println!("NOTICE: cannot decode the clip ({e}); skipping");
            return;
        }
    };
    let log = WarningLog::default();
    let props = propose(src.as_mut(), &ProposeParams::default(), &log).unwrap();
    println!("{} proposals; warnings: {:#?}", props.len(), log.warnings());
    assert!(props.len() >= 10, "only {} proposals", props.len());
    let vehicles: Vec<_> = props.iter().map(|p| p.annotation.clone()).collect();
    let strict = AnalyzeParams {
        strict: true,
        ..AnalyzeParams::default()
    };
    let alog = WarningLog::default();
    let scene = analyze(src.as_mut(), &vehicles, &strict, &alog)
        .unwrap_or_else(|e| panic!("analysis refused a proposal: {e}"));
    assert_eq!(scene.vehicles.len(), vehicles.len());
    assert!(alog.warnings().is_empty(), "{:?}", alog.warnings());
    assert!(scene.vehicles.iter().all(|v| !v.trajectory.is_fallback()));
    let _ = std::fs::remove_dir_all(&cache);
}

#[test]
fn the_real_static_cameras_raise_no_cut_or_camera_motion_warning() {
    use vsynth_core::video::checks::{camera_motion, scene_cuts, InputCheckParams};
    let Some(overpass) = clip() else { return };
    let cache = std::env::temp_dir().join(format!("vsynth_checks_real_{}", std::process::id()));
    std::fs::create_dir_all(&cache).unwrap();
    // Both shared clips are one shot from a fixed camera (waving trees, cars, pedestrians).
    let pedestrians = overpass.with_file_name("pedestrians_vtest.avi");
    for path in [overpass, pedestrians] {
        let Ok(mut src) = open(&path, &MediaLimits::default(), &cache) else {
            assert!(std::env::var("VSYNTH_REQUIRE_ALL").as_deref() != Ok("1"));
            return;
        };
        let p = InputCheckParams::default();
        let np = vsynth_core::NoProgress;
        let cuts = scene_cuts(src.as_mut(), &p, &np).unwrap();
        let motion = camera_motion(src.as_mut(), &p, &np).unwrap();
        println!("{}: cuts {cuts:?}, motion {motion:?}", path.display());
        assert!(cuts.is_empty(), "{cuts:?}");
        assert!(
            !motion.is_moving() && motion.moving_pairs <= 1,
            "{motion:?}"
        );
    }
    let _ = std::fs::remove_dir_all(&cache);
}
