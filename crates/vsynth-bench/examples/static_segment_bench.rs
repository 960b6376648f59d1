//! The static-camera segmentation metrics by hand (release), printing JSON:
//! `cargo run --release -p vsynth-bench --example static_segment_bench [-- quick]`
//! (`dyn_bg_fg_f1` beside OpenCV's MOG2/KNN on the foliage + water scene).
//!
//! `-- time [REPS] [THREADS]` times `segment_static_frames` alone on the
//! full scene of the `segment` peers pair (median of REPS, default 5, in a
//! rayon pool of THREADS, default 2) and prints its F1 and a digest of the
//! masks, so two builds can be compared for speed and for equal output,
//! and the CPU time per run (all threads; less sensitive to a loaded machine).

use vsynth_bench::panorama::bench_segment::{dyn_bg_scene_params, fg_f1};
use vsynth_core::NoProgress;
use vsynth_panorama::segment::static_camera::{segment_static_frames, StaticSegmentParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    match args.next().as_deref() {
        Some("time") => {
            let reps: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(5);
            let threads: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(2);
            time(reps.max(1), threads.max(1))
        }
        other => {
            let b = vsynth_bench::panorama::bench_segment::bench_static_segment(
                other == Some("quick"),
            )?;
            println!("{}", serde_json::to_string_pretty(&b)?);
            Ok(())
        }
    }
}

fn time(reps: usize, threads: usize) -> Result<(), Box<dyn std::error::Error>> {
    let scene = vsynth_scenes::dynamic_bg::render(&dyn_bg_scene_params(false))?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let params: StaticSegmentParams = match std::env::var("VSYNTH_SEG_PARAMS") {
        Ok(j) => serde_json::from_str(&j)?,
        Err(_) => StaticSegmentParams::default(),
    };
    let mut wall = Vec::new();
    let mut seg = None;
    let cpu0 = cpu_seconds();
    for _ in 0..reps {
        let t = std::time::Instant::now();
        let s = pool.install(|| segment_static_frames(&scene.frames, &params, &NoProgress))?;
        wall.push(t.elapsed().as_secs_f64() * 1e3);
        seg = Some(s);
    }
    let cpu = (cpu_seconds() - cpu0) / reps as f64;
    let seg = seg.ok_or("no run")?;
    wall.sort_by(f64::total_cmp);
    // FNV-1a over the masks, frame by frame.
    let mut digest = 0xcbf2_9ce4_8422_2325u64;
    for m in &seg.masks {
        for &b in &m.data {
            digest = (digest ^ u64::from(b)).wrapping_mul(0x100_0000_01b3);
        }
    }
    let fg: usize = seg.masks.iter().map(|m| m.count()).sum();
    println!(
        "{}",
        serde_json::json!({
            "threads": threads,
            "reps": reps,
            "segment_ms_median": wall[wall.len() / 2],
            "segment_ms_min": wall[0],
            "segment_cpu_ms_mean": cpu * 1e3,
            "segment_f1": fg_f1(&seg.masks, &scene.fg_masks),
            "foreground_pixels": fg,
            "mask_digest": format!("{digest:016x}"),
        })
    );
    Ok(())
}

/// CPU seconds of this process (user + system, all threads) from
/// `/proc/self/stat` (NaN where it cannot be read).
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // Fields after the command name (which may hold spaces): utime is the
    // 12th and stime the 13th, in clock ticks (100 per second on Linux).
    let rest = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<f64> = rest
        .split_whitespace()
        .map(|v| v.parse().unwrap_or(f64::NAN))
        .collect();
    match (f.get(11), f.get(12)) {
        (Some(u), Some(s)) => (u + s) / 100.0,
        _ => f64::NAN,
    }
}
