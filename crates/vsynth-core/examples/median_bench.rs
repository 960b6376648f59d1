//! Quick timing of the temporal median: 200 frames of 1920×1080 RGB from a
//! `MemorySource`, default parameters, median of 3 runs.
//!
//! `cargo run --release -p vsynth-core --example median_bench [frames] [width] [height]`
//! (`MEDIAN_SOURCE=y4m` reads the frames back from a Y4M file instead;
//! `MEDIAN_BUDGET=bytes` sets the memory budget).

use std::time::Instant;

use vsynth_core::background::{temporal_median, MedianParams};
use vsynth_core::video::{self, FrameSource, MediaLimits, MemorySource, OutputFormat};
use vsynth_core::{Frame, NoProgress};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<u64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let n = args.first().copied().unwrap_or(200) as usize;
    let w = args.get(1).copied().unwrap_or(1920) as u32;
    let h = args.get(2).copied().unwrap_or(1080) as u32;
    // Noisy frames (xorshift) so no shortcut on constant data can help.
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let frames: Vec<Frame> = (0..n)
        .map(|i| {
            let mut raw = vec![0u8; w as usize * h as usize * 3];
            for (j, v) in raw.iter_mut().enumerate() {
                if j % 8 == 0 {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                }
                *v = (s >> ((j % 8) * 8)) as u8 ^ (i as u8);
            }
            Frame::from_raw(w, h, raw).ok_or("frame size")
        })
        .collect::<Result<_, _>>()?;
    // MEDIAN_SOURCE=y4m times the same frames read back from a 4:2:0 Y4M file.
    let from_y4m = std::env::var("MEDIAN_SOURCE").is_ok_and(|s| s == "y4m");
    let dir = tempfile::tempdir()?;
    let mut src: Box<dyn FrameSource> = if from_y4m {
        let path = dir.path().join("bench.y4m");
        let limits = MediaLimits::default();
        let mut sink = video::create_writer(&path, OutputFormat::Y4m, w, h, 25.0, &limits)?;
        for f in &frames {
            sink.push(f)?;
        }
        sink.finish()?;
        drop(frames);
        video::open(&path, &limits, dir.path())?
    } else {
        Box::new(MemorySource::new(frames, 25.0)?)
    };
    let params = MedianParams {
        memory_budget_bytes: std::env::var("MEDIAN_BUDGET")
            .ok()
            .and_then(|b| b.parse().ok())
            .unwrap_or(MedianParams::default().memory_budget_bytes),
        ..MedianParams::default()
    };
    let mut times = Vec::new();
    for _ in 0..3 {
        let t = Instant::now();
        let m = temporal_median(src.as_mut(), &params, &NoProgress)?;
        times.push(t.elapsed().as_secs_f64());
        std::hint::black_box(m);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "temporal_median {n} x {w}x{h} from {}: median of 3 = {:.3} s (runs {:?})",
        if from_y4m { "y4m" } else { "memory" },
        times[1],
        times
    );
    Ok(())
}
