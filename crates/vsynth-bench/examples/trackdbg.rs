//! Per-joint tracking error on a puppet clip: `trackdbg [walk|wave|ymca|jj] [frames] [w] [h]`.
use vsynth_core::video::MemorySource;
use vsynth_core::NoProgress;
use vsynth_scenes::puppet;
use vsynth_sprites::skeleton::{human21, SkeletonFrame};
use vsynth_sprites::track::*;
fn env_f32(name: &str) -> Option<f32> {
    std::env::var(name).ok().and_then(|v| v.parse().ok())
}
#[allow(clippy::needless_range_loop)]
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let motion = match args.get(1).map(|s| s.as_str()) {
        Some("walk") => puppet::Motion::Walk,
        Some("wave") => puppet::Motion::Wave,
        Some("ymca") => puppet::Motion::Ymca,
        _ => puppet::Motion::JumpingJacks,
    };
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let w: u32 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(320);
    let h: u32 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(240);
    let (frames, poses) = puppet::clip(motion, n, w, h, 25.0);
    let mut src = MemorySource::new(frames, 25.0).unwrap();
    let truth: Vec<Vec<[f32; 2]>> = poses.iter().map(|p| p.to_vec()).collect();
    // With `OCCL=1` the joints hidden behind other markers are marked as the bench does.
    let occlusions = if std::env::var("OCCL").is_ok_and(|v| v == "1") {
        vsynth_bench::sprites::simulated_occlusion_marks(
            &poses,
            puppet::MARKER_RADIUS * puppet::clip_scale(h),
        )
    } else {
        Vec::new()
    };
    let mut marked = [0usize; 21];
    for o in &occlusions {
        for &j in &o.joints {
            marked[j] += 1;
        }
    }
    println!("occlusion-marked frames per joint: {marked:?}");
    if let Some(j) = std::env::var("TDBG")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        for (f, p) in poses.iter().enumerate() {
            eprintln!(
                "truth f {f} j {j} {:?} parent {:?}",
                p[j],
                p[puppet::PARENTS[j].unwrap_or(0)]
            );
        }
    }
    let d = TrackParams::default();
    let t0 = std::time::Instant::now();
    let r = track(
        &mut src,
        &human21(),
        &SkeletonFrame::from_points(&truth[0]),
        &TrackParams {
            occlusions,
            // Overrides for sensitivity checks: DRIFT=0, KEY_SUPPORT=…, MAX_CORR=….
            drift_correction: std::env::var("DRIFT").map_or(true, |v| v != "0"),
            min_key_support: env_f32("KEY_SUPPORT").unwrap_or(d.min_key_support),
            max_drift_correction: env_f32("MAX_CORR").unwrap_or(d.max_drift_correction),
            ..TrackParams::default()
        },
        &NoProgress,
    )
    .unwrap();
    println!(
        "time {:?} failures {} EPE {}",
        t0.elapsed(),
        r.failures,
        mean_end_point_error(&r.sequence, &truth)
    );
    for j in 0..21 {
        let e: Vec<f32> = (0..n)
            .map(|f| {
                let p = r.sequence.frames[f].joints[j].unwrap();
                ((p[0] - truth[f][j][0]).powi(2) + (p[1] - truth[f][j][1]).powi(2)).sqrt()
            })
            .collect();
        let m = e.iter().sum::<f32>() / n as f32;
        if m > 0.5 {
            let lost = r
                .sources
                .iter()
                .filter(|s| s[j] != JointSource::Tracked)
                .count();
            for kind in [
                JointSource::Tracked,
                JointSource::Interpolated,
                JointSource::Held,
            ] {
                let v: Vec<f32> = (0..n)
                    .filter(|&f| r.sources[f][j] == kind)
                    .map(|f| e[f])
                    .collect();
                if !v.is_empty() {
                    println!(
                        "   {kind:?}: {} frames, mean {:.2}",
                        v.len(),
                        v.iter().sum::<f32>() / v.len() as f32
                    );
                }
            }
            if std::env::var("FRAMES").is_ok() {
                let s: Vec<String> = (0..n)
                    .map(|f| format!("{f}:{:?}:{:.1}", r.sources[f][j], e[f]))
                    .collect();
                println!("{}", s.join(" "));
            }
            println!(
                "{j:2} mean {m:6.2} max {:6.2} not tracked {lost}",
                e.iter().cloned().fold(0.0, f32::max)
            );
        }
    }
}
