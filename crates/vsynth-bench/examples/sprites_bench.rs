fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let t = std::time::Instant::now();
    let m = vsynth_bench::sprites::bench_metrics(quick).unwrap();
    println!("{}", serde_json::to_string_pretty(&m).unwrap());
    println!("total {:?}", t.elapsed());
}
