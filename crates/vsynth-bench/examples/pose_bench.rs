//! Print the pose bench metrics as JSON:
//! `cargo run --release -p vsynth-bench --example pose_bench [quick]`
//! (env PATCH, OVERLAP, ALPHA, BETA override the defaults for tuning).

fn env<T: std::str::FromStr>(k: &str, d: T) -> T {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let quick = std::env::args().any(|a| a == "quick");
    let d = vsynth_pose::PoseParams::default();
    let p = vsynth_pose::PoseParams {
        patch_size: env("PATCH", d.patch_size),
        overlap: env("OVERLAP", d.overlap),
        alpha: env("ALPHA", d.alpha),
        beta: env("BETA", d.beta),
        ..d
    };
    let mut p = p;
    if let Ok(i) = std::env::var("ITERS") {
        p.bp.max_iterations = i.parse().unwrap_or(50);
        p.bp.stable_iterations = 0;
        p.bp.tolerance = 0.0;
    }
    let b = vsynth_bench::pose::bench_with(quick, &p)?;
    println!("{}", serde_json::to_string_pretty(&b)?);
    Ok(())
}
