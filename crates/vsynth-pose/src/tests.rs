//! End-to-end tests of pose synthesis on the wardrobe scene.

use super::*;
use image::{GrayImage, RgbImage};
use vsynth_core::geometry::BinaryMask;
use vsynth_core::NoProgress;
use vsynth_scenes::wardrobe;
use vsynth_skeleton::{human21, SkeletonFrame, Topology};

fn inputs(s: &wardrobe::WardrobeScene) -> Vec<PoseInput> {
    s.inputs
        .iter()
        .map(|i| PoseInput {
            image: i.image.clone(),
            skeleton: Some(SkeletonFrame::from_points(&i.pose)),
            sprite: SpriteSource::Mask(i.mask.clone()),
        })
        .collect()
}

#[test]
fn the_synthesised_pose_matches_the_truth_and_takes_arms_and_legs_from_their_inputs() {
    let s = wardrobe::scene(120, 150, 3);
    let target = SkeletonFrame::from_points(&s.target.pose);
    let out = synthesize_pose(
        &inputs(&s),
        &human21(),
        &target,
        Some(&s.background),
        &PoseParams::default(),
        &NoProgress,
    )
    .unwrap();
    let img = out.composite.clone().unwrap();
    let mask = BinaryMask {
        width: 120,
        height: 150,
        data: s.target.mask.pixels().map(|p| p[0] > 127).collect(),
    };
    let psnr = metrics::psnr_masked(&img, &s.target.image, &mask);
    assert!(psnr > 20.0, "psnr {psnr}");
    // The sprite covers most of the true silhouette and little else.
    let covered = mask
        .data
        .iter()
        .enumerate()
        .filter(|(k, &m)| m && out.sprite.as_raw()[4 * k + 3] > 0)
        .count();
    assert!(
        covered as f64 > 0.85 * mask.count() as f64,
        "{covered} of {}",
        mask.count()
    );
    // The forearm midpoints of the target are fixed content of the arm parts.
    let p = |a: usize, b: usize| {
        (
            ((s.target.pose[a][0] + s.target.pose[b][0]) / 2.0) as u32,
            ((s.target.pose[a][1] + s.target.pose[b][1]) / 2.0) as u32,
        )
    };
    let (x, y) = p(6, 7);
    assert_eq!(out.debug.part_map.get_pixel(x, y).0, Part::LeftArm.colour());
    let (x, y) = p(18, 19);
    assert_eq!(
        out.debug.part_map.get_pixel(x, y).0,
        Part::RightLeg.colour()
    );
    assert!(out.stats.overlap_pixels > 50 && out.stats.fusion_nodes > 0);
    assert_eq!(out.debug.meshes.len(), 3);
}

#[test]
fn bad_inputs_are_reported_naming_the_input() {
    let s = wardrobe::scene(80, 100, 2);
    let target = SkeletonFrame::from_points(&s.target.pose);
    let p = PoseParams::default();
    let run = |inp: &[PoseInput], t: &SkeletonFrame, topo: &Topology| {
        synthesize_pose(inp, topo, t, None, &p, &NoProgress)
    };
    let ok = inputs(&s);
    assert!(matches!(
        run(&ok[..1], &target, &human21()),
        Err(PoseError::InputCount { got: 1, .. })
    ));
    let mut no_sk = ok.clone();
    no_sk[1].skeleton = None;
    assert!(matches!(
        run(&no_sk, &target, &human21()),
        Err(PoseError::MissingSkeleton { input: 1 })
    ));
    let mut bad_mask = ok.clone();
    bad_mask[0].sprite = SpriteSource::Mask(GrayImage::new(10, 10));
    assert!(matches!(
        run(&bad_mask, &target, &human21()),
        Err(PoseError::InputMismatch {
            input: 0,
            field: "mask",
            ..
        })
    ));
    let mut empty = ok.clone();
    empty[1].sprite = SpriteSource::Mask(GrayImage::new(80, 100));
    assert!(matches!(
        run(&empty, &target, &human21()),
        Err(PoseError::EmptySprite { input: 1, .. })
    ));
    let mut nan = target.clone();
    nan.joints[7] = Some([f32::NAN, 1.0]);
    let e = run(&ok, &nan, &human21()).unwrap_err();
    assert!(e.to_string().contains("target.joints[7]"), "{e}");
    let short = SkeletonFrame::from_points(&s.target.pose[..15]);
    assert!(matches!(
        run(&ok, &short, &human21()),
        Err(PoseError::InvalidInput { .. })
    ));
    let mut topo = human21();
    topo.joints.pop();
    assert!(matches!(
        run(&ok, &target, &topo),
        Err(PoseError::InvalidInput { .. })
    ));
    let bad_params = PoseParams {
        overlap: 16,
        ..PoseParams::default()
    };
    assert!(matches!(
        synthesize_pose(&ok, &human21(), &target, None, &bad_params, &NoProgress),
        Err(PoseError::InvalidInput { field, .. }) if field == "overlap"
    ));
}

#[test]
fn the_animate_fallback_composites_a_frame_over_the_plate() {
    let s = wardrobe::scene(100, 120, 3);
    let frames: Vec<&RgbImage> = s.inputs.iter().map(|i| &i.image).collect();
    let sks: Vec<SkeletonFrame> = s
        .inputs
        .iter()
        .map(|i| SkeletonFrame::from_points(&i.pose))
        .collect();
    let target = SkeletonFrame::from_points(&s.target.pose);
    let img = synthesize_frame(
        &frames,
        &sks,
        &s.background,
        20.0,
        &human21(),
        &target,
        &PoseParams::default(),
        &NoProgress,
    )
    .unwrap();
    assert_eq!(img.dimensions(), (100, 120));
    let mask = BinaryMask {
        width: 100,
        height: 120,
        data: s.target.mask.pixels().map(|p| p[0] > 127).collect(),
    };
    assert!(metrics::psnr_masked(&img, &s.target.image, &mask) > 18.0);
    assert_eq!(img.get_pixel(1, 1), s.background.get_pixel(1, 1));
}

#[test]
fn params_parse_from_partial_json_with_defaults_for_the_rest() {
    let p: PoseParams = serde_json::from_str(
        r#"{"alpha": 5, "patch_size": 20, "fusion": "average", "bp": {"schedule": {"priority": {"confidence": 0.5}}}}"#,
    )
    .unwrap();
    assert_eq!(p.alpha, 5.0);
    assert_eq!(p.patch_size, 20);
    assert_eq!(p.fusion, FusionMode::Average);
    assert_eq!(p.overlap, PoseParams::default().overlap);
    assert_eq!(
        p.bp.schedule,
        vsynth_core::mrf::Schedule::Priority { confidence: 0.5 }
    );
}
