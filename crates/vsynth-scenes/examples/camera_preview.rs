//! Preview and timing of the panning camera scene: writes a few frames and
//! the mosaic truth as PNGs, and prints the render time.
//!
//! `cargo run --release -p vsynth-scenes --example camera_preview [out_dir]`
//! (`VSYNTH_CAM_720=1` times 250 frames at 1280×720 instead).

use std::path::PathBuf;
use std::time::Instant;

use rayon::prelude::*;
use vsynth_scenes::camera::{render, CameraSceneParams, CameraWorld};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    if std::env::var("VSYNTH_CAM_720").is_ok() {
        let p = CameraSceneParams {
            width: 1280,
            height: 720,
            frames: 250,
            ..CameraSceneParams::default()
        };
        let t = Instant::now();
        let world = CameraWorld::new(&p)?;
        let bytes = (0..p.frames)
            .into_par_iter()
            .map(|i| world.frame(i).map(|f| f.len()))
            .collect::<Result<Vec<_>, _>>()?
            .into_iter()
            .sum::<usize>();
        println!("250 frames 1280x720: {:?} ({bytes} bytes)", t.elapsed());
        return Ok(());
    }
    let out = std::env::args()
        .nth(1)
        .map_or_else(std::env::temp_dir, PathBuf::from);
    let t = Instant::now();
    let scene = render(&CameraSceneParams::default())?;
    println!("300 frames 640x360: {:?}", t.elapsed());
    for i in [0usize, 40, 75, 150, 225] {
        scene.frames[i].save(out.join(format!("cam_{i}.png")))?;
    }
    scene.background.image.save(out.join("cam_mosaic.png"))?;
    println!(
        "mosaic {}x{} and frames written to {}",
        scene.background.width,
        scene.background.height,
        out.display()
    );
    Ok(())
}
