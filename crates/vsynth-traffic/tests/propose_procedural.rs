//! Proposals on the procedural traffic clip: one per vehicle, usable as analysis input.

use vsynth_core::NoProgress;
use vsynth_traffic::procedural::procedural_clip;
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
