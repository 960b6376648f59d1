//! Regression tests for hostile motion-capture and skeleton inputs: each
//! feeds the exact input that once crashed, hung or exhausted memory (found
//! by the fuzz targets in `fuzz/` or while hardening, issue #9) and expects
//! a structured error. Inputs too long to inline live in `tests/regressions/`.

use vsynth_sprites::import::{asf, bvh, import, ImportInput, ImportParams, SkeletonFormat};
use vsynth_sprites::SpritesError;

fn regression(name: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/regressions")
        .join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn import_text(format: SkeletonFormat, text: &str, asf: Option<&str>) -> Result<(), SpritesError> {
    import(format, &ImportInput { text, asf }, &ImportParams::default()).map(|_| ())
}

#[test]
fn a_bvh_declaring_a_quintillion_frames_of_no_channels_is_a_limit_error_without_allocating() {
    // Before: `Vec::with_capacity(frames)` for 10^18 rows (capacity overflow
    // panic), then a loop of 10^18 empty rows.
    let text = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 0\n}\nMOTION\nFrames: 1000000000000000000\nFrame Time: 0.1\n";
    let e = bvh::parse(text).unwrap_err();
    assert!(matches!(e, SpritesError::LimitExceeded { .. }), "{e}");
}

#[test]
fn a_bvh_declaring_more_frames_than_it_holds_fails_fast_without_reserving_them() {
    // 900 000 declared frames × 1 channel pass the frame and value limits;
    // only two are present. Before: the whole declared size reserved up front.
    let text = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 900000\nFrame Time: 0.1\n1\n2\n";
    let e = bvh::parse(text).unwrap_err();
    assert!(matches!(e, SpritesError::Parse { .. }), "{e}");
}

#[test]
fn a_bvh_with_thousands_of_channel_less_joints_and_a_million_frames_is_refused_before_kinematics() {
    // 10000 joints × 10^6 frames of no values: before, forward kinematics
    // allocated 10^10 joint positions (240 GB).
    let mut text = String::from("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 0\n");
    for i in 0..9_000 {
        text.push_str(&format!("JOINT j{i}\n{{\nOFFSET 0 1 0\n}}\n"));
    }
    text.push_str("}\nMOTION\nFrames: 1000000\nFrame Time: 0.01\n");
    let e = import_text(SkeletonFormat::Bvh, &text, None).unwrap_err();
    assert!(matches!(e, SpritesError::LimitExceeded { .. }), "{e}");
}

#[test]
fn an_amc_of_bare_frame_numbers_on_a_large_skeleton_is_a_limit_error_not_gigabytes() {
    // Each frame number line reserved 7 values per bone: 2000 bones × 10^4
    // two-byte lines asked for 1.1 GB. Now bounded by MAX_AMC_BONE_FRAMES.
    let mut skel =
        String::from(":units\n  angle deg\n:root\n  order TX TY TZ RX RY RZ\n:bonedata\n");
    for i in 0..2_000 {
        skel.push_str(&format!(
            "  begin\n    name b{i}\n    direction 0 1 0\n    length 1\n    dof rx\n  end\n"
        ));
    }
    skel.push_str(":hierarchy\n  begin\n    root");
    for i in 0..2_000 {
        skel.push_str(&format!(" b{i}"));
    }
    skel.push_str("\n  end\n");
    let sk = asf::parse_asf(&skel).unwrap();
    let amc: String = (1..=10_000).map(|i| format!("{i}\n")).collect();
    let e = asf::parse_amc_values(&sk, &amc).unwrap_err();
    assert!(matches!(e, SpritesError::LimitExceeded { .. }), "{e}");
}

#[test]
fn an_asf_whose_hierarchy_is_a_cycle_is_an_error() {
    let e = asf::parse_asf(&regression("cyclic.asf")).unwrap_err();
    assert!(
        e.to_string().contains("cannot be a child") || e.to_string().contains("cyclic"),
        "{e}"
    );
}
