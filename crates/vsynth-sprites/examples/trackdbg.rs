//! Per-joint tracking error on a puppet clip: `trackdbg [walk|wave|ymca|jj] [frames] [w] [h]`.
use vsynth_core::video::MemorySource;
use vsynth_core::NoProgress;
use vsynth_scenes::puppet;
use vsynth_sprites::skeleton::{human21, SkeletonFrame};
use vsynth_sprites::track::*;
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
    let t0 = std::time::Instant::now();
    let r = track(
        &mut src,
        &human21(),
        &SkeletonFrame::from_points(&truth[0]),
        &TrackParams::default(),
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
            println!(
                "{j:2} mean {m:6.2} max {:6.2}",
                e.iter().cloned().fold(0.0, f32::max)
            );
        }
    }
}
