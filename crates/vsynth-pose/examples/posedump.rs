//! Write the wardrobe synthesis (MRF and average), truth and debug images to a folder.
//! `cargo run --release -p vsynth-pose --example posedump -- /tmp/pose 160 200`

use vsynth_core::NoProgress;
use vsynth_pose::{synthesize_pose, FusionMode, PoseInput, PoseParams, SpriteSource};
use vsynth_scenes::wardrobe;
use vsynth_skeleton::{human21, SkeletonFrame};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args.get(1).cloned().unwrap_or_else(|| "/tmp/pose".into());
    let w: u32 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(160);
    let h: u32 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(200);
    std::fs::create_dir_all(&dir)?;
    let s = wardrobe::scene(w, h, 3);
    let inputs: Vec<PoseInput> = s
        .inputs
        .iter()
        .map(|i| PoseInput {
            image: i.image.clone(),
            skeleton: Some(SkeletonFrame::from_points(&i.pose)),
            sprite: SpriteSource::Plate {
                plate: s.background.clone(),
                threshold: 20.0,
            },
        })
        .collect();
    for (k, i) in s.inputs.iter().enumerate() {
        i.image.save(format!("{dir}/input{k}.png"))?;
    }
    s.target.image.save(format!("{dir}/truth.png"))?;
    let t = SkeletonFrame::from_points(&s.target.pose);
    let mut sheet: Vec<image::RgbImage> = s.inputs.iter().map(|i| i.image.clone()).collect();
    sheet.push(s.target.image.clone());
    for (name, mode) in [("mrf", FusionMode::Mrf), ("avg", FusionMode::Average)] {
        let mut p = PoseParams {
            fusion: mode,
            ..PoseParams::default()
        };
        match std::env::var("SCHED").as_deref() {
            Ok("flood") => p.bp.schedule = vsynth_core::mrf::Schedule::Flooding,
            Ok("prio") => p.bp.schedule = vsynth_core::mrf::Schedule::Priority { confidence: 0.01 },
            _ => {}
        }
        if let Ok(d) = std::env::var("DAMP") {
            p.bp.damping = d.parse().unwrap_or(0.0);
        }
        p.bp.max_iterations = 200;
        p.bp.stable_iterations = 0;
        p.bp.tolerance = 0.0;
        let out = synthesize_pose(
            &inputs,
            &human21(),
            &t,
            Some(&s.background),
            &p,
            &NoProgress,
        )?;
        if let Some(c) = &out.composite {
            c.save(format!("{dir}/{name}.png"))?;
        }
        out.debug.part_map.save(format!("{dir}/{name}_parts.png"))?;
        if let Some(c) = &out.composite {
            sheet.push(c.clone());
        }
        if let Some(c) = &out.composite {
            // Error map inside the overlap region (white = 64+ levels off).
            let e = image::RgbImage::from_fn(w, h, |x, y| {
                let k = (y * w + x) as usize;
                if !out.overlap.data[k] {
                    return image::Rgb([0, 0, 60]);
                }
                let (a, b) = (c.get_pixel(x, y), s.target.image.get_pixel(x, y));
                let d: i32 = (0..3)
                    .map(|i| (a[i] as i32 - b[i] as i32).abs())
                    .max()
                    .unwrap_or(0);
                let v = (d * 4).min(255) as u8;
                image::Rgb([v, v, v])
            });
            e.save(format!("{dir}/{name}_err.png"))?;
        }
        if name == "mrf" {
            sheet.push(out.debug.part_map.clone());
            sheet.push(out.debug.fusion_labels.clone());
            sheet.extend(out.debug.meshes.iter().cloned());
        }
        out.debug
            .fusion_labels
            .save(format!("{dir}/{name}_labels.png"))?;
        for (k, m) in out.debug.meshes.iter().enumerate() {
            m.save(format!("{dir}/mesh{k}.png"))?;
        }
        println!("{name}: {:?}", out.stats);
        for c in &out.parts {
            println!("  {:?} {:?} {:?}", c.part, c.candidates, c.costs);
        }
    }
    let mut big = image::RgbImage::new(w * sheet.len() as u32, h);
    for (k, im) in sheet.iter().enumerate() {
        image::imageops::replace(&mut big, im, (k as u32 * w) as i64, 0);
    }
    // Zoomed crops of truth, MRF, average and labels around the torso.
    let (cx, cy) = (s.target.pose[1][0] as u32, s.target.pose[1][1] as u32);
    let (cw, ch) = ((w / 4).max(8), (h / 4).max(8));
    let (x0, y0) = (cx.saturating_sub(cw / 2), cy.saturating_sub(ch / 2));
    let picks = [3usize, 4, 6, 7, 8, 9];
    let mut zoom = image::RgbImage::new(cw * 4 * picks.len() as u32, ch * 4);
    for (k, &i) in picks.iter().enumerate() {
        let crop = image::imageops::crop_imm(&sheet[i], x0, y0, cw, ch).to_image();
        let z =
            image::imageops::resize(&crop, cw * 4, ch * 4, image::imageops::FilterType::Nearest);
        image::imageops::replace(&mut zoom, &z, (k as u32 * cw * 4) as i64, 0);
    }
    zoom.save(format!("{dir}/zoom.png"))?;
    big.save(format!("{dir}/sheet.png"))?;
    Ok(())
}
