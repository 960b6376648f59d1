//! Measure the 10-minute 1080p analysis (issue #3) in a fresh process, so the peak RSS is
//! its own: `cargo run --release -p vsynth-bench --example long_analysis [-- --quick]`.
fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    match vsynth_bench::traffic::bench::long_analysis_metrics(quick) {
        Ok(m) => println!("{}", serde_json::to_string_pretty(&m).unwrap_or_default()),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
