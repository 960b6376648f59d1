//! Synthesis over a scene analysed from the procedural traffic clip.

use std::sync::OnceLock;

use vsynth_bench::traffic::procedural::procedural_clip;
use vsynth_core::NoProgress;
use vsynth_traffic::scenario::{Phase, PhaseEnd};
use vsynth_traffic::{
    analyze_with_background, export_coco, export_mot, preset, synthesize, AnalyzeParams,
    FrameTruth, PresetParams, Scenario, Scene, SpeedProfile, SynthParams, TrafficError,
    VehicleInstance,
};

fn scene() -> &'static Scene {
    static S: OnceLock<Scene> = OnceLock::new();
    S.get_or_init(|| {
        let clip = procedural_clip(200, 150, 3, 90, 5);
        let mut src = clip.source(25.0).unwrap();
        let p = AnalyzeParams {
            components: 8,
            ..AnalyzeParams::default()
        };
        analyze_with_background(
            &mut src,
            clip.scene.background(),
            None,
            &clip.annotations,
            &p,
            &NoProgress,
        )
        .unwrap()
    })
}

fn run(sc: &Scenario) -> Vec<FrameTruth> {
    let mut out = Vec::new();
    synthesize(
        scene(),
        sc,
        &SynthParams::default(),
        &NoProgress,
        |_, _, t| {
            out.push(t.clone());
            Ok(())
        },
    )
    .unwrap();
    out
}

#[test]
fn a_follower_brakes_for_a_stopped_leader_and_never_overlaps_it() {
    let s = scene();
    let v = s.vehicles[0].id.clone();
    let stop = SpeedProfile {
        initial: 1.0,
        phases: vec![
            Phase {
                target: 1.0,
                ramp_s: 0.0,
                until: PhaseEnd::Fraction(0.4),
            },
            Phase {
                target: 0.0,
                ramp_s: 0.3,
                until: PhaseEnd::Forever,
            },
        ],
    };
    let sc = Scenario {
        duration_s: 5.0,
        fps: 25.0,
        seed: 1,
        allow_overlap: false,
        instances: vec![
            VehicleInstance {
                vehicle: v.clone(),
                entry_s: 0.0,
                profile: stop,
                start_fraction: 0.0,
            },
            VehicleInstance {
                vehicle: v.clone(),
                entry_s: 0.8,
                profile: SpeedProfile::constant(1.5),
                start_fraction: 0.0,
            },
        ],
    };
    let truths = run(&sc);
    let mut both = 0;
    let mut follower_stopped = false;
    for t in &truths {
        if let (Some(a), Some(b)) = (
            t.objects.iter().find(|o| o.track_id == 0),
            t.objects.iter().find(|o| o.track_id == 1),
        ) {
            both += 1;
            // The follower (farther away) keeps its front behind the leader's back.
            assert!(
                b.distance_m > a.distance_m,
                "frame {}: follower passed the leader",
                t.frame
            );
            let leader_len = 2.4 * 1.0; // lower bound on any estimated length
            assert!(
                b.distance_m - a.distance_m > leader_len,
                "frame {}: gap {}",
                t.frame,
                b.distance_m - a.distance_m
            );
            follower_stopped |= b.stopped;
        }
    }
    assert!(both > 20);
    assert!(
        follower_stopped,
        "the follower should come to a stop behind the leader"
    );
    assert!(truths.last().unwrap().queue_length.iter().any(|q| *q >= 2));
    // With overlap allowed, the fast follower drives through.
    let mut sc2 = sc.clone();
    sc2.allow_overlap = true;
    let passed = run(&sc2).iter().any(|t| {
        matches!((t.objects.iter().find(|o| o.track_id == 0), t.objects.iter().find(|o| o.track_id == 1)), (Some(a), Some(b)) if b.distance_m < a.distance_m)
    });
    assert!(passed);
}

#[test]
fn presets_are_reproducible_and_reverse_drives_backwards() {
    let s = scene();
    let p = PresetParams {
        duration_s: 6.0,
        fps: Some(25.0),
        seed: 9,
        density: 1.0,
    };
    for name in ["normal", "jam", "sudden_stop", "reverse"] {
        let a = preset(s, name, &p).unwrap();
        assert_eq!(a, preset(s, name, &p).unwrap());
        assert!(!a.instances.is_empty());
    }
    let truths = run(&preset(s, "reverse", &p).unwrap());
    assert!(truths.iter().any(|t| t.objects.iter().any(|o| o.reversing)));
    let mot = export_mot(&truths);
    assert!(mot.lines().count() > 10);
    let coco = export_coco(&truths);
    assert_eq!(coco["images"].as_array().unwrap().len(), truths.len());
}

#[test]
fn bad_scenarios_are_rejected_naming_the_instance_and_field() {
    let s = scene();
    let mut sc = preset(s, "normal", &PresetParams::default()).unwrap();
    sc.instances[0].vehicle = "nope".into();
    match synthesize(s, &sc, &SynthParams::default(), &NoProgress, |_, _, _| {
        Ok(())
    }) {
        Err(TrafficError::InvalidInput { vehicle, field, .. }) => {
            assert_eq!(vehicle.as_deref(), Some("instance 0"));
            assert_eq!(field, "instances[0].vehicle");
        }
        other => panic!("unexpected {other:?}"),
    }
    let mut sc = preset(s, "normal", &PresetParams::default()).unwrap();
    sc.duration_s = -1.0;
    assert!(
        matches!(synthesize(s, &sc, &SynthParams::default(), &NoProgress, |_, _, _| Ok(())), Err(TrafficError::InvalidInput { field, .. }) if field == "duration_s")
    );
}
