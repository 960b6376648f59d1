//! The panorama bench by hand (release), printing JSON:
//!
//! - `cargo run --release -p vsynth-bench --example panorama_bench` — the full bench;
//! - `… -- quick` — the quick variant;
//! - `… -- quality` — only the quality half (120 frames of 320×180, registered);
//! - `… -- e2e 250,1280,720` — one end-to-end run of `frames,width,height`.

use vsynth_bench::panorama::bench::{bench, end_to_end, peak_rss_mb, quality};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        None => println!("{}", serde_json::to_string_pretty(&bench(false)?)?),
        Some("quick") => println!("{}", serde_json::to_string_pretty(&bench(true)?)?),
        Some("quality") => println!(
            "{}",
            serde_json::to_string_pretty(&quality(false, 120, 320, 180)?)?
        ),
        Some("e2e") => {
            let v: Vec<usize> = args
                .get(1)
                .map_or("250,1280,720", String::as_str)
                .split(',')
                .map(str::parse)
                .collect::<Result<_, _>>()?;
            let [frames, w, h] = v[..] else {
                return Err("e2e takes frames,width,height".into());
            };
            let e = end_to_end(frames, w as u32, h as u32)?;
            println!("{}", serde_json::to_string_pretty(&e)?);
            println!("peak_rss_mb {}", peak_rss_mb());
        }
        Some(other) => return Err(format!("unknown mode `{other}` (quick, quality, e2e)").into()),
    }
    Ok(())
}
