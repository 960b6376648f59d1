//! Time synthesis alone on a saved scene: `render_bench SCENE_FILE [VEHICLES FRAMES FACTOR]`
//! (the scene of the 720p bench is analysed and saved to SCENE_FILE when it does not exist).
fn main() -> Result<(), vsynth_traffic::TrafficError> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let path = a
        .first()
        .cloned()
        .unwrap_or("/tmp/vsynth_traffic_720p.scene".into());
    let v: usize = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let f: u64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(120);
    let factor: f64 = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(0.15);
    let scene = match std::fs::read(&path) {
        Ok(b) => vsynth_traffic::Scene::from_bytes(&b)?,
        Err(_) => {
            let clip = vsynth_bench::traffic::procedural::procedural_clip(1280, 720, 4, 120, 11);
            let mut src = clip.source(25.0)?;
            let scene = vsynth_traffic::analyze_with_background(
                &mut src,
                clip.scene.background(),
                None,
                &clip.annotations,
                &Default::default(),
                &vsynth_core::NoProgress,
            )?;
            std::fs::write(&path, scene.to_bytes()?).expect("write scene");
            scene
        }
    };
    let t = std::time::Instant::now();
    let (fps, vis) = vsynth_bench::traffic::bench::render_speed(&scene, v, f, factor)?;
    println!(
        "{fps:.2} fps, {vis} visible, {:.2}s",
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
