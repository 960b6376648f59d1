//! PNG encoder settings on one decoded frame: min wall time of N runs.
use std::time::Instant;
use vsynth_core::video::{self, MediaLimits};
fn main() -> Result<(), Box<dyn std::error::Error>> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    use image::ImageEncoder;
    let path = std::env::args().nth(1).ok_or("video")?;
    let cache = std::env::temp_dir().join("vsynth-random-access");
    let mut src = video::open(path.as_ref(), &MediaLimits::default(), &cache)?;
    let f = src.frame(700)?;
    for (name, c, flt) in [
        ("fast adaptive", CompressionType::Fast, FilterType::Adaptive),
        ("fast sub", CompressionType::Fast, FilterType::Sub),
        ("fast up", CompressionType::Fast, FilterType::Up),
        ("fast paeth", CompressionType::Fast, FilterType::Paeth),
        ("fast none", CompressionType::Fast, FilterType::NoFilter),
    ] {
        let mut best = f64::MAX;
        let mut len = 0;
        for _ in 0..15 {
            let t = Instant::now();
            let mut out = Vec::new();
            PngEncoder::new_with_quality(&mut out, c, flt).write_image(
                f.as_raw(),
                f.width(),
                f.height(),
                image::ExtendedColorType::Rgb8,
            )?;
            best = best.min(t.elapsed().as_secs_f64() * 1e3);
            len = out.len();
        }
        println!("{name}: {best:.1} ms, {} kB", len / 1024);
    }
    Ok(())
}
