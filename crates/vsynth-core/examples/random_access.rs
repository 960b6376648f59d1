//! Random access timing on one video: open + decode frame n + PNG encode,
//! for random n, cold (a new source per request, as the frame endpoint does).
//!
//! `cargo run --release -p vsynth-core --example random_access <video> [requests]`

use std::time::Instant;

use vsynth_core::video::{self, MediaLimits};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .ok_or("usage: random_access <video> [requests]")?;
    let reqs: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(40);
    let cache = std::env::temp_dir().join("vsynth-random-access");
    std::fs::create_dir_all(&cache)?;
    let limits = MediaLimits::default();
    let t = Instant::now();
    let count = video::open(path.as_ref(), &limits, &cache)?
        .info()
        .frame_count;
    eprintln!(
        "index/open: {:.1} ms, {count} frames",
        t.elapsed().as_secs_f64() * 1e3
    );
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let (mut open, mut dec, mut png) = (vec![], vec![], vec![]);
    for _ in 0..reqs {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        let n = s % count;
        let t0 = Instant::now();
        let mut src = video::open(path.as_ref(), &limits, &cache)?;
        let t1 = Instant::now();
        let f = src.frame(n)?;
        let t2 = Instant::now();
        let mut out = Vec::new();
        {
            use image::codecs::png::{CompressionType, FilterType, PngEncoder};
            use image::ImageEncoder;
            PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Adaptive)
                .write_image(
                    f.as_raw(),
                    f.width(),
                    f.height(),
                    image::ExtendedColorType::Rgb8,
                )?;
        }
        let t3 = Instant::now();
        open.push((t1 - t0).as_secs_f64() * 1e3);
        dec.push((t2 - t1).as_secs_f64() * 1e3);
        png.push((t3 - t2).as_secs_f64() * 1e3);
    }
    let med = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "open {:.1} ms, decode {:.1} ms, png {:.1} ms (medians of {reqs})",
        med(open),
        med(dec),
        med(png)
    );
    Ok(())
}
