//! Analysis of the procedural traffic scene against its exact truth.

use vsynth_bench::traffic::procedural::procedural_clip;
use vsynth_core::NoProgress;
use vsynth_traffic::{analyze_with_background, AnalyzeParams, Scene};

#[test]
fn analysing_the_procedural_scene_reconstructs_vehicle_windows_well() {
    let clip = procedural_clip(240, 180, 3, 110, 3);
    assert_eq!(clip.annotations.len(), 3);
    let mut src = clip.source(25.0).unwrap();
    let scene = analyze_with_background(
        &mut src,
        clip.scene.background(),
        None,
        &clip.annotations,
        &AnalyzeParams::default(),
        &NoProgress,
    )
    .unwrap();
    for v in &scene.vehicles {
        let obs = v.observed.iter().filter(|o| **o).count();
        println!(
            "{} lane {} span {}..{} observed {obs} k {} psnr {:.2} dB",
            v.id,
            v.lane,
            v.first_frame,
            v.last_frame,
            v.k(),
            v.recon_psnr_db
        );
        assert!(v.recon_psnr_db > 30.0, "{}: {}", v.id, v.recon_psnr_db);
    }
    println!(
        "compression {:.1}x, horizon {:.1}, lanes {}",
        scene.stats.compression_ratio, scene.road.horizon_y, scene.road.lanes
    );
    // The stored model is a fraction of the raw windows (thesis: 20 %).
    assert!(scene.stats.compression_ratio > 0.0 && scene.stats.model_bytes > 0);
    assert!(
        scene.stats.model_bytes < scene.stats.raw_window_bytes,
        "{:?}",
        scene.stats
    );
    let bytes = scene.to_bytes().unwrap();
    let back = Scene::from_bytes(&bytes).unwrap();
    assert_eq!(back.vehicles.len(), scene.vehicles.len());
    for (a, b) in back.vehicles.iter().zip(&scene.vehicles) {
        assert!(
            a.pixels_z == b.pixels_z
                && a.basis_steps == b.basis_steps
                && a.coeffs == b.coeffs
                && a.observed == b.observed
        );
        assert!((a.trajectory.at(50.0).x0 - b.trajectory.at(50.0).x0).abs() < 1e-9);
    }
    assert!(
        back.background_png == scene.background_png && back.occlusion_png == scene.occlusion_png
    );
    assert!(Scene::from_bytes(&bytes[..bytes.len() - 3]).is_err());
    let png = scene.mean_appearance_png(0).unwrap();
    assert!(png.starts_with(b"\x89PNG"));
    scene
        .sprite_png_at(1, scene.vehicles[1].first_frame as f64 + 3.5)
        .unwrap();
}

#[test]
fn the_full_entry_point_estimates_the_background_and_rejects_bad_annotations_by_vehicle() {
    use vsynth_traffic::{analyze, TrafficError};
    let clip = procedural_clip(200, 150, 2, 90, 4);
    let mut src = clip.source(25.0).unwrap();
    let scene = analyze(
        &mut src,
        &clip.annotations,
        &AnalyzeParams::default(),
        &NoProgress,
    )
    .unwrap();
    assert_eq!(scene.vehicles.len(), clip.annotations.len());
    // The temporal median recovers the clean background up to noise.
    let bg = scene.background().unwrap();
    let diff: f64 = bg
        .as_raw()
        .iter()
        .zip(clip.scene.background().as_raw())
        .map(|(a, b)| (*a as f64 - *b as f64).abs())
        .sum::<f64>()
        / bg.as_raw().len() as f64;
    assert!(diff < 3.0, "mean abs background error {diff}");
    let mut bad = clip.annotations.clone();
    bad[1].keyframes[2].frame = bad[1].keyframes[1].frame;
    match analyze(&mut src, &bad, &AnalyzeParams::default(), &NoProgress) {
        Err(TrafficError::InvalidInput { vehicle, field, .. }) => {
            assert!(vehicle.unwrap().contains("#1"));
            assert_eq!(field, "keyframes[2].frame");
        }
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn lanes_and_horizon_follow_where_the_vehicles_were_filmed() {
    // Five vehicles on lanes 0, 1, 2, 0, 1 (left to right in the image).
    let clip = procedural_clip(240, 180, 5, 200, 7);
    let mut src = clip.source(25.0).unwrap();
    let scene = analyze_with_background(
        &mut src,
        clip.scene.background(),
        None,
        &clip.annotations,
        &AnalyzeParams::default(),
        &NoProgress,
    )
    .unwrap();
    assert_eq!(scene.road.lanes, 3);
    for v in &scene.vehicles {
        let id: u64 = v.id.trim_start_matches("car").parse().unwrap();
        let truth = clip.tracks.iter().find(|t| t.id == id).unwrap().lane;
        assert_eq!(v.lane, truth, "{}", v.id);
    }
    let horizon = clip.scene.config.horizon * 180.0;
    assert!(
        (scene.road.horizon_y - horizon).abs() < 0.05 * 180.0,
        "horizon {} vs {horizon}",
        scene.road.horizon_y
    );
}

/// A copy of `v` whose keyframe windows (and masks) are shifted by `dx[i]` pixels.
fn shifted(v: &vsynth_traffic::VehicleAnnotation, dx: &[f64]) -> vsynth_traffic::VehicleAnnotation {
    let mut v = v.clone();
    for (k, d) in v.keyframes.iter_mut().zip(dx) {
        k.window.x0 += d;
        k.window.x1 += d;
        for p in &mut k.mask {
            p[0] += d;
        }
    }
    v
}

#[test]
fn a_vehicle_that_cannot_be_fitted_falls_back_and_one_that_cannot_be_analysed_is_skipped_with_a_warning(
) {
    use vsynth_core::progress::WarningLog;
    use vsynth_traffic::analyze::fit_trajectory;
    use vsynth_traffic::{Keyframe, Rect, TrafficError, VehicleAnnotation};
    let clip = procedural_clip(240, 180, 3, 110, 3);
    let (w, n) = (240.0, clip.frames.len() as u64);
    let params = AnalyzeParams::default();
    // A zig-zag no curve of eq. 2.1 follows: the second keyframe jumps right, the third left.
    let good = clip.annotations[0].clone();
    let k = &good.keyframes;
    let mut dx = vec![0.0; k.len()];
    let mid = k.len() / 2;
    dx[mid] = (w - 2.0 - k[mid].window.x1).min(60.0);
    let last = k.len() - 1;
    dx[last] = -(k[last].window.x0 + 0.4).min(60.0);
    let mut zigzag = shifted(&good, &dx);
    zigzag.id = Some("zigzag".into());
    assert!(
        fit_trajectory(0, &zigzag, &params, n).is_err(),
        "the test vehicle must defeat eq. 2.1"
    );
    // A "vehicle" on static pixels in the top-left corner: no usable frame at all.
    let corner = |f: u64| Keyframe {
        frame: f,
        window: Rect::new(1.0, 1.0, 21.0, 13.0),
        mask: vec![[3.0, 3.0], [19.0, 3.0], [19.0, 11.0], [3.0, 11.0]],
    };
    let post = VehicleAnnotation {
        id: Some("lamp-post".into()),
        lane: None,
        keyframes: vec![corner(10), corner(40), corner(70)],
    };
    let mut vehicles = clip.annotations.clone();
    vehicles.insert(1, zigzag.clone());
    vehicles.push(post);
    let mut src = clip.source(25.0).unwrap();
    let log = WarningLog::default();
    let scene = analyze_with_background(
        &mut src,
        clip.scene.background(),
        None,
        &vehicles,
        &params,
        &log,
    )
    .unwrap();
    let warnings = log.warnings();
    println!("{warnings:#?}");
    // Every real vehicle plus the zig-zag (on its fallback path); the post is skipped.
    assert_eq!(scene.vehicles.len(), clip.annotations.len() + 1);
    let zz = scene.vehicles.iter().find(|v| v.id == "zigzag").unwrap();
    assert!(zz.trajectory.is_fallback());
    for kf in &zigzag.keyframes {
        let at = zz.trajectory.at(kf.frame as f64);
        assert!((at.x0 - kf.window.x0).abs() < 1e-9 && (at.y1 - kf.window.y1).abs() < 1e-9);
    }
    assert!(scene
        .vehicles
        .iter()
        .filter(|v| v.id != "zigzag")
        .all(|v| !v.trajectory.is_fallback()));
    assert!(!scene.vehicles.iter().any(|v| v.id == "lamp-post"));
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    assert!(warnings[0].contains("zigzag") && warnings[0].contains("piecewise-linear"));
    assert!(warnings[1].contains("lamp-post") && warnings[1].contains("skipped"));
    // Each model keeps its own annotation's keyframes (skipping does not shift them).
    for m in &scene.vehicles {
        let v = vehicles
            .iter()
            .find(|v| v.id.as_deref() == Some(&m.id))
            .unwrap();
        assert_eq!(m.keyframes, v.keyframes, "{}", m.id);
    }
    // strict: the first unfittable vehicle fails the whole analysis, naming it.
    let strict = AnalyzeParams {
        strict: true,
        ..params
    };
    match analyze_with_background(
        &mut src,
        clip.scene.background(),
        None,
        &vehicles,
        &strict,
        &NoProgress,
    ) {
        Err(TrafficError::Numerical { vehicle, .. }) => {
            assert!(vehicle.unwrap().contains("zigzag"))
        }
        other => panic!("unexpected {:?}", other.map(|s| s.vehicles.len())),
    }
}
