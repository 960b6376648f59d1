//! The registration bench by hand (release), printing JSON:
//! `cargo run --release -p vsynth-bench --example register_bench [-- quick]`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let quick = std::env::args().nth(1).as_deref() == Some("quick");
    let b = vsynth_bench::panorama::register_bench::bench(quick)?;
    println!("{}", serde_json::to_string_pretty(&b)?);
    Ok(())
}
