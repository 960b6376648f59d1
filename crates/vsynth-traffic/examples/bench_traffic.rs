//! Print `vsynth_traffic::bench_metrics` as JSON: `cargo run --release -p vsynth-traffic --example bench_traffic [-- --quick]`.
fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    match vsynth_traffic::bench_metrics(quick) {
        Ok(m) => println!("{}", serde_json::to_string_pretty(&m).unwrap_or_default()),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
