//! Print `vsynth_bench::traffic::bench_metrics` as JSON: `cargo run --release -p vsynth-bench --example bench_traffic [-- --quick] [--keyframes N] [--params JSON]`
//! (`--params` overrides analysis settings, e.g. `{"energy": 0.99}`).
fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let kf = std::env::args()
        .skip_while(|a| a != "--keyframes")
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let params: vsynth_traffic::AnalyzeParams = match std::env::args()
        .skip_while(|a| a != "--params")
        .nth(1)
        .map(|j| serde_json::from_str(&j))
        .transpose()
    {
        Ok(p) => p.unwrap_or_default(),
        Err(e) => {
            eprintln!("error: --params: {e}");
            std::process::exit(2);
        }
    };
    match vsynth_bench::traffic::bench::bench_metrics_params(quick, kf, &params) {
        Ok(m) => println!("{}", serde_json::to_string_pretty(&m).unwrap_or_default()),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
