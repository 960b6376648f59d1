//! Proposals on the procedural traffic clip: one per vehicle, usable as analysis input.

use vsynth_bench::traffic::procedural::procedural_clip;
use vsynth_core::NoProgress;
use vsynth_traffic::{
    analyze_with_background, propose_with_background, AnalyzeParams, ProposeParams,
};

#[test]
fn proposals_find_each_isolated_vehicle_and_feed_the_analysis() {
    let clip = procedural_clip(240, 180, 3, 110, 3);
    let mut src = clip.source(25.0).unwrap();
    let props = propose_with_background(
        &mut src,
        clip.scene.background(),
        &ProposeParams {
            min_area: 30,
            ..ProposeParams::default()
        },
        &NoProgress,
    )
    .unwrap();
    for p in &props {
        println!(
            "{:?} isolation {:.2} len {} frames {}..{}",
            p.annotation.id, p.isolation, p.track_len, p.first_frame, p.last_frame
        );
    }
    assert!(props.len() >= 3, "{} proposals", props.len());
    let best: Vec<_> = props.iter().take(3).map(|p| p.annotation.clone()).collect();
    let scene = analyze_with_background(
        &mut src,
        clip.scene.background(),
        None,
        &best,
        &AnalyzeParams::default(),
        &NoProgress,
    )
    .unwrap();
    assert_eq!(scene.vehicles.len(), 3);
    for v in &scene.vehicles {
        println!("{}: psnr {:.1}", v.id, v.recon_psnr_db);
        assert!(v.recon_psnr_db > 25.0);
    }
}

#[test]
fn every_proposal_on_procedural_scenes_is_accepted_by_a_strict_analysis() {
    use vsynth_core::progress::WarningLog;
    for (n, frames, seed) in [(3, 110, 3), (5, 200, 7), (4, 150, 11)] {
        let clip = procedural_clip(240, 180, n, frames, seed);
        let mut src = clip.source(25.0).unwrap();
        let params = ProposeParams {
            min_area: 30,
            ..ProposeParams::default()
        };
        let props =
            propose_with_background(&mut src, clip.scene.background(), &params, &NoProgress)
                .unwrap();
        assert!(!props.is_empty(), "seed {seed}: no proposals");
        let all: Vec<_> = props.iter().map(|p| p.annotation.clone()).collect();
        let log = WarningLog::default();
        let scene = analyze_with_background(
            &mut src,
            clip.scene.background(),
            None,
            &all,
            &AnalyzeParams {
                strict: true,
                ..AnalyzeParams::default()
            },
            &log,
        )
        .unwrap_or_else(|e| panic!("seed {seed}: analysis refused a proposal: {e}"));
        assert_eq!(scene.vehicles.len(), all.len(), "seed {seed}");
        assert!(log.warnings().is_empty(), "{:?}", log.warnings());
    }
}

#[test]
fn a_static_structure_missing_from_the_background_is_not_proposed_and_is_reported() {
    use vsynth_core::progress::WarningLog;
    let clip = procedural_clip(240, 180, 3, 110, 3);
    // A dark box (a parked object, a sign) in every frame but not in the given background.
    let mut frames = clip.frames.clone();
    let (bx0, by0, bx1, by1) = (150u32, 120u32, 175u32, 150u32);
    for f in &mut frames {
        for y in by0..by1 {
            for x in bx0..bx1 {
                f.put_pixel(x, y, image::Rgb([20, 200, 30]));
            }
        }
    }
    let params = ProposeParams {
        min_area: 30,
        ..ProposeParams::default()
    };
    let mut plain = clip.source(25.0).unwrap();
    let quiet = WarningLog::default();
    propose_with_background(&mut plain, clip.scene.background(), &params, &quiet).unwrap();
    assert!(
        !quiet.warnings().iter().any(|w| w.contains("static")),
        "{:?}",
        quiet.warnings()
    );
    let mut src = vsynth_core::video::MemorySource::new(frames, 25.0).unwrap();
    let log = WarningLog::default();
    let props = propose_with_background(&mut src, clip.scene.background(), &params, &log).unwrap();
    let on_box = |p: &vsynth_traffic::Proposal| {
        p.annotation.keyframes.iter().all(|k| {
            let c = k.window.centre();
            c[0] > bx0 as f64 - 5.0
                && c[0] < bx1 as f64 + 5.0
                && c[1] > by0 as f64 - 5.0
                && c[1] < by1 as f64 + 5.0
        })
    };
    assert!(!props.iter().any(on_box));
    assert!(
        log.warnings()
            .iter()
            .any(|w| w.contains("static structure")),
        "{:?}",
        log.warnings()
    );
}
