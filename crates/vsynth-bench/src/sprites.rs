//! The `vsynth bench sprites` entry point: tracking accuracy on a puppet
//! video, matching quality with and without the penalties of Table 3.1, and
//! DP timing (exact and pruned) at T = 1000 × S = 5000.

use std::collections::BTreeMap;
use std::time::Instant;

use vsynth_core::video::MemorySource;
use vsynth_core::NoProgress;
use vsynth_scenes::puppet;

use vsynth_sprites::matching::{
    self, cost_matrix, dp, freeze_and_fluctuations, CostParams, DpMode, DpParams, MatchParams,
};
use vsynth_sprites::skeleton::{human21, SkeletonFrame, SkeletonSequence};
use vsynth_sprites::track::{mean_end_point_error, track, OcclusionMark, TrackParams};
use vsynth_sprites::SpritesError;

/// Predecessors kept by the pruned DP in the bench (plus j±3 and the 4 most similar frames).
pub const PRUNED_CANDIDATES: usize = 150;
/// Source frames kept as DP states per target frame by the pruned DP in the bench.
pub const PRUNED_STATES: usize = 500;

/// A long source performance: the four procedural motions at varying speeds.
pub fn puppet_performance(frames: usize, seed: u32) -> SkeletonSequence {
    let motions = [
        puppet::Motion::Ymca,
        puppet::Motion::Wave,
        puppet::Motion::JumpingJacks,
        puppet::Motion::Walk,
    ];
    let mut out = Vec::with_capacity(frames);
    let seg = 150usize;
    let mut t = 0.0f32;
    for f in 0..frames {
        let k = (f / seg + seed as usize) % motions.len();
        let speed = 0.7 + 0.25 * (((f / seg) as f32 * 1.7 + seed as f32).sin() + 1.0);
        t += speed / 25.0;
        let mut pose = puppet::motion_pose(motions[k], t, [320.0, 260.0], 300.0);
        // ±1 px of deterministic "tracking noise" so no two frames are identical.
        for (j, p) in pose.iter_mut().enumerate() {
            for (c, v) in p.iter_mut().enumerate() {
                let mut h = (f as u32).wrapping_mul(0x9E37_79B9)
                    ^ ((j * 2 + c) as u32).wrapping_mul(0x85EB_CA6B)
                    ^ seed.wrapping_mul(0xC2B2_AE35);
                h ^= h >> 15;
                h = h.wrapping_mul(0x2C1B_3C6D);
                h ^= h >> 12;
                *v += (h % 2001) as f32 / 1000.0 - 1.0;
            }
        }
        out.push(SkeletonFrame::from_points(&pose));
    }
    SkeletonSequence::new(human21(), 25.0, out)
}

/// One occlusion mark per (frame, joint) whose marker is mostly covered by the
/// marker of a joint drawn later that is not its parent or child.
pub fn simulated_occlusion_marks(poses: &[puppet::Pose], marker_radius: f32) -> Vec<OcclusionMark> {
    let mut out = Vec::new();
    for (f, p) in poses.iter().enumerate() {
        for j in 0..puppet::JOINTS {
            let covered = (j + 1..puppet::JOINTS).any(|i| {
                let adjacent = puppet::PARENTS[i] == Some(j) || puppet::PARENTS[j] == Some(i);
                let d = ((p[i][0] - p[j][0]).powi(2) + (p[i][1] - p[j][1]).powi(2)).sqrt();
                !adjacent && d < 1.5 * marker_radius
            });
            if covered {
                out.push(OcclusionMark {
                    start: f,
                    end: f,
                    joints: vec![j],
                });
            }
        }
    }
    out
}

/// CPU seconds (user + system, all threads) used by this process so far (Linux; None elsewhere).
fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Metrics for `vsynth bench sprites`. `quick` shrinks every size for CI.
pub fn bench_metrics(quick: bool) -> Result<BTreeMap<String, f64>, SpritesError> {
    let mut m = BTreeMap::new();
    // Tracking on a puppet clip.
    let n_track = if quick { 60 } else { 300 };
    let (frames, poses) = puppet::clip(puppet::Motion::Ymca, n_track, 320, 240, 25.0);
    let truth: Vec<Vec<[f32; 2]>> = poses.iter().map(|p| p.to_vec()).collect();
    let mut src = MemorySource::new(frames, 25.0)?;
    let init = SkeletonFrame::from_points(&truth[0]);
    // Without any user help.
    let t0 = Instant::now();
    let r = track(
        &mut src,
        &human21(),
        &init,
        &TrackParams::default(),
        &NoProgress,
    )?;
    let dt = t0.elapsed().as_secs_f64();
    m.insert(
        "track_epe_px_unassisted".into(),
        mean_end_point_error(&r.sequence, &truth) as f64,
    );
    m.insert("track_fps".into(), n_track as f64 / dt.max(1e-9));
    m.insert("track_failures_unassisted".into(), r.failures as f64);
    // As in §3.3.1 the user marks the frames where a joint is hidden (here: its
    // marker is covered by a later-drawn, non-adjacent joint's marker).
    let occlusions =
        simulated_occlusion_marks(&poses, puppet::MARKER_RADIUS * puppet::clip_scale(240));
    m.insert(
        "track_occluded_joint_frames".into(),
        occlusions.len() as f64,
    );
    let params = TrackParams {
        occlusions,
        ..TrackParams::default()
    };
    let r = track(&mut src, &human21(), &init, &params, &NoProgress)?;
    m.insert(
        "track_epe_px".into(),
        mean_end_point_error(&r.sequence, &truth) as f64,
    );
    m.insert("track_failures".into(), r.failures as f64);

    // Matching quality: a target performance against another source performance.
    let (ns, nt) = if quick { (600, 200) } else { (1500, 500) };
    let source = puppet_performance(ns, 0);
    let target = puppet_performance(nt, 2);
    for (suffix, dpp) in [
        ("", DpParams::default()),
        (
            "_nopenalty",
            DpParams {
                repeat_weight: 0.0,
                fluctuation_weight: 0.0,
                mode: DpMode::Exact,
            },
        ),
    ] {
        let params = MatchParams {
            dp: dpp,
            refine: matching::RefineParams {
                enabled: false,
                ..Default::default()
            },
            ..MatchParams::default()
        };
        let r = matching::match_skeletons(&source, &target, &params, &NoProgress)?;
        let excess: f64 = r
            .cost
            .iter()
            .zip(&r.best_cost)
            .map(|(a, b)| (a - b) as f64)
            .sum::<f64>()
            / r.cost.len() as f64;
        m.insert(format!("match_pose_err{suffix}"), excess);
        m.insert(
            format!("max_freeze_frames{suffix}"),
            r.max_freeze_frames as f64,
        );
        m.insert(format!("fluctuations{suffix}"), r.fluctuations as f64);
    }
    let refined =
        matching::match_skeletons(&source, &target, &MatchParams::default(), &NoProgress)?;
    let (fr, fl) = freeze_and_fluctuations(&refined.chosen);
    m.insert("max_freeze_frames_refined".into(), fr as f64);
    m.insert("fluctuations_refined".into(), fl as f64);
    m.insert(
        "match_blocks_target".into(),
        refined.target_blocks.len() as f64,
    );

    // DP timing.
    let (s, t) = if quick { (1000, 200) } else { (5000, 1000) };
    let cp = CostParams::default();
    let sf = matching::sequence_features(&puppet_performance(s, 1), &cp);
    let tf = matching::sequence_features(&puppet_performance(t, 3), &cp);
    let mc = cost_matrix(&tf, &sf, &cp, 1.0);
    let sc = cost_matrix(&sf, &sf, &cp, 1.0);
    let problem = dp::DpProblem {
        match_cost: &mc,
        source_cost: &sc,
        locks: &[],
        rules: None,
    };
    let c0 = process_cpu_seconds();
    let t0 = Instant::now();
    let exact = dp::solve(&problem, &DpParams::default(), &NoProgress)?;
    let te = t0.elapsed().as_secs_f64();
    let c1 = process_cpu_seconds();
    let t0 = Instant::now();
    let pruned = dp::solve(
        &problem,
        &DpParams {
            mode: DpMode::Pruned {
                candidates: PRUNED_CANDIDATES,
                states: PRUNED_STATES,
            },
            ..DpParams::default()
        },
        &NoProgress,
    )?;
    let tp = t0.elapsed().as_secs_f64();
    let c2 = process_cpu_seconds();
    let key = if quick {
        format!("T{t}_S{s}")
    } else {
        "T1000_S5000".to_string()
    };
    m.insert(format!("dp_s_{key}"), te);
    m.insert(format!("dp_pruned_s_{key}"), tp);
    m.insert(
        "dp_pruned_cost_ratio".into(),
        pruned.total_cost / exact.total_cost.max(1e-12),
    );
    m.insert("dp_pruned_speedup".into(), te / tp.max(1e-9));
    m.insert("dp_exact_work_fraction".into(), exact.work_fraction);
    // CPU time is robust to other load on the machine (wall ≈ CPU / cores when idle).
    if let (Some(c0), Some(c1), Some(c2)) = (c0, c1, c2) {
        m.insert(format!("dp_cpu_s_{key}"), c1 - c0);
        m.insert(format!("dp_pruned_cpu_s_{key}"), c2 - c1);
        m.insert(
            "dp_pruned_cpu_speedup".into(),
            (c1 - c0) / (c2 - c1).max(0.01),
        );
    }
    m.insert("threads".into(), rayon::current_num_threads() as f64);
    Ok(m)
}

#[cfg(test)]
mod tests {
    #[test]
    fn quick_bench_reports_every_metric_and_penalties_reduce_stutter() {
        let m = super::bench_metrics(true).unwrap();
        for k in [
            "track_epe_px",
            "track_fps",
            "match_pose_err",
            "max_freeze_frames",
            "fluctuations",
            "match_pose_err_nopenalty",
            "max_freeze_frames_nopenalty",
            "fluctuations_nopenalty",
            "dp_pruned_cost_ratio",
            "dp_pruned_speedup",
        ] {
            assert!(
                m.get(k).is_some_and(|v| v.is_finite()),
                "{k}: {:?}",
                m.get(k)
            );
        }
        assert!(
            m.keys().any(|k| k.starts_with("dp_s_T"))
                && m.keys().any(|k| k.starts_with("dp_pruned_s_T"))
        );
        assert!(m["fluctuations"] < m["fluctuations_nopenalty"], "{m:?}");
        assert!(m["dp_pruned_cost_ratio"] >= 0.999, "{m:?}");
        assert!(m["track_epe_px"] < 10.0, "{m:?}");
    }
}
