//! The static-camera segmentation metrics by hand (release), printing JSON:
//! `cargo run --release -p vsynth-bench --example static_segment_bench [-- quick]`
//! (`dyn_bg_fg_f1` beside OpenCV's MOG2/KNN on the foliage + water scene).

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let quick = std::env::args().nth(1).as_deref() == Some("quick");
    let b = vsynth_bench::panorama::bench_segment::bench_static_segment(quick)?;
    println!("{}", serde_json::to_string_pretty(&b)?);
    Ok(())
}
