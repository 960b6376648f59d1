//! Time rendering alone: `cargo run --release -p vsynth-bench --example render_speed -- W H VEHICLES FRAMES`.
fn main() -> Result<(), vsynth_traffic::TrafficError> {
    let a: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    let (w, h, v, f) = (
        a.first().copied().unwrap_or(640),
        a.get(1).copied().unwrap_or(360),
        a.get(2).copied().unwrap_or(10),
        a.get(3).copied().unwrap_or(60),
    );
    let clip = vsynth_bench::traffic::procedural::procedural_clip(w as u32, h as u32, 4, 90, 11);
    let mut src = clip.source(25.0)?;
    let scene = vsynth_traffic::analyze_with_background(
        &mut src,
        clip.scene.background(),
        None,
        &clip.annotations,
        &Default::default(),
        &vsynth_core::NoProgress,
    )?;
    let t = std::time::Instant::now();
    let (fps, vis) = vsynth_bench::traffic::bench::render_speed(&scene, v, f as u64, 0.15)?;
    println!(
        "{fps:.1} fps, {vis} visible, {:.2}s; sprite sizes {:?}",
        t.elapsed().as_secs_f64(),
        scene
            .vehicles
            .iter()
            .map(|m| (m.sprite_width, m.sprite_height, m.k()))
            .collect::<Vec<_>>()
    );
    Ok(())
}
