//! Print `vsynth_traffic::bench_metrics` as JSON: `cargo run --release -p vsynth-traffic --example bench_traffic [-- --quick] [--keyframes N]`.
fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let kf = std::env::args()
        .skip_while(|a| a != "--keyframes")
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    match vsynth_traffic::bench::bench_metrics_with(quick, kf) {
        Ok(m) => println!("{}", serde_json::to_string_pretty(&m).unwrap_or_default()),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
