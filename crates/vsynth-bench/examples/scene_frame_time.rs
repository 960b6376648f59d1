//! Time the procedural scene's frame generation: one 1920×1080 [`LongClip`] frame (background,
//! vehicle patch, noise) single-threaded, averaged over the frames of the 10-minute clip in
//! which a vehicle is visible (sampled), plus the scene construction and a full 320×240
//! [`TrafficScene::render`]. `cargo run --release -p vsynth-bench --example scene_frame_time`
use std::time::Instant;

/// CPU time of this thread in seconds (Linux, 100 Hz ticks), so that the numbers mean
/// something on a loaded machine.
fn thread_cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").unwrap_or_default();
    let f: Vec<&str> = stat
        .rsplit_once(')')
        .map(|(_, r)| r.split_whitespace().collect())
        .unwrap_or_default();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

use vsynth_bench::traffic::long_clip::LongClip;
use vsynth_scenes::traffic::{demo_tracks, TrafficScene, TrafficSceneConfig};

fn main() {
    let t0 = Instant::now();
    let clip = LongClip::new(1920, 1080, 25.0, 600.0, 5, 6.0, 21);
    let build = t0.elapsed().as_secs_f64();
    let frames: Vec<u64> = (0..15000u64)
        .step_by(7)
        .filter(|&f| {
            clip.tracks
                .iter()
                .any(|t| t.z_per_frame[f as usize].is_some())
        })
        .collect();
    let (t1, c1) = (Instant::now(), thread_cpu_s());
    let mut sum = 0u64;
    for &f in &frames {
        sum += clip.render(f).as_raw()[0] as u64;
    }
    let per = t1.elapsed().as_secs_f64() / frames.len().max(1) as f64;
    let per_cpu = (thread_cpu_s() - c1) / frames.len().max(1) as f64;
    let scene = TrafficScene::new(TrafficSceneConfig::with_size(320, 240));
    let tracks = demo_tracks(&scene, 5, 200);
    let (t2, c2) = (Instant::now(), thread_cpu_s());
    for f in 0..200 {
        sum += scene.render_script_frame(&tracks, f, true).0.as_raw()[0] as u64;
    }
    let small = t2.elapsed().as_secs_f64() / 200.0;
    let small_cpu = (thread_cpu_s() - c2) / 200.0;
    println!(
        "1080p long-clip construction {build:.2} s wall; 1080p frame with a vehicle {:.1} ms \
         wall, {:.1} ms CPU ({} frames); 320x240 full render {:.2} ms wall, {:.2} ms CPU \
         (checksum {sum})",
        per * 1e3,
        per_cpu * 1e3,
        frames.len(),
        small * 1e3,
        small_cpu * 1e3
    );
}
