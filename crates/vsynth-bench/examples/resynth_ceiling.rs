//! The resynthesis PSNR of the bench (`sudden_stop` against the directly rendered truth)
//! next to a ceiling for any synthesis that interpolates observed frames: per vehicle and
//! frame, the noise-free truth renders of the two neighbouring integer model frames,
//! cross-faded at the fractional model time and drawn into the window at that time
//! (Catmull–Rom), compared with the truth at the fractional time. With the scene's former
//! sensor model (2×2 regular supersampling, no point-spread) the truth's edges changed by
//! quantised steps at sub-pixel shifts that no interpolation reproduces (bench 28.2 dB,
//! ceiling 28.8 dB); with 4×4 n-rooks samples and a σ = 0.5 px point-spread the bench gives
//! 34.2 dB and the ceiling 37.7 dB. `cargo run --release -p vsynth-bench --example resynth_ceiling`
use vsynth_bench::traffic::procedural::procedural_clip_with_keyframes;
use vsynth_core::imgproc::Plane;
use vsynth_core::NoProgress;
use vsynth_scenes::traffic::PlacedVehicle;
use vsynth_traffic::analyze::{psnr, sample_window};
use vsynth_traffic::extract::WindowMap;
use vsynth_traffic::{analyze_with_background, preset, synthesize, PresetParams, SynthParams};

fn cr(t: f64) -> [f64; 4] {
    let (t2, t3) = (t * t, t * t * t);
    [
        0.5 * (-t3 + 2.0 * t2 - t),
        0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
        0.5 * (-3.0 * t3 + 4.0 * t2 + t),
        0.5 * (t3 - t2),
    ]
}

fn cubic(p: &Plane, x: f64, y: f64) -> f64 {
    let (w, h) = (p.width as i64, p.height as i64);
    let (x, y) = (x.clamp(0.0, (w - 1) as f64), y.clamp(0.0, (h - 1) as f64));
    let (x0, y0) = (x.floor(), y.floor());
    let (wx, wy) = (cr(x - x0), cr(y - y0));
    let mut acc = 0.0;
    for (j, wj) in wy.iter().enumerate() {
        let yy = (y0 as i64 + j as i64 - 1).clamp(0, h - 1) as usize;
        for (i, wi) in wx.iter().enumerate() {
            let xx = (x0 as i64 + i as i64 - 1).clamp(0, w - 1) as usize;
            acc += wj * wi * p.data[yy * p.width + xx] as f64;
        }
    }
    acc
}

fn main() -> Result<(), vsynth_traffic::TrafficError> {
    let (w, h) = (320u32, 240u32);
    let clip = procedural_clip_with_keyframes(w, h, 5, 200, 7, 3);
    let mut src = clip.source(25.0)?;
    let scene = analyze_with_background(
        &mut src,
        clip.scene.background(),
        None,
        &clip.annotations,
        &Default::default(),
        &NoProgress,
    )?;
    let pp = PresetParams {
        duration_s: 8.0,
        fps: Some(25.0),
        seed: 3,
        density: 1.0,
    };
    let sc = preset(&scene, "sudden_stop", &pp)?;
    let bg = clip.scene.background().clone();
    let (mut se_s, mut n_s, mut se_o, mut n) = (0.0f64, 0usize, 0.0f64, 0usize);
    synthesize(
        &scene,
        &sc,
        &SynthParams::default(),
        &NoProgress,
        |_, frame, truth| {
            // The bench metric: the synthesised frame against the direct render of all vehicles.
            let placed: Vec<PlacedVehicle> = truth
                .objects
                .iter()
                .filter_map(|o| {
                    let m = &scene.vehicles[scene.vehicle_index(&o.vehicle)?];
                    let id: u64 = m.id.trim_start_matches("car").parse().ok()?;
                    let track = clip.tracks.iter().find(|t| t.id == id)?;
                    let t0 = o.model_time.floor();
                    let z0 = track.z_per_frame.get(t0 as usize).copied().flatten()?;
                    let z1 = track
                        .z_per_frame
                        .get(t0 as usize + 1)
                        .copied()
                        .flatten()
                        .unwrap_or(z0);
                    Some(PlacedVehicle {
                        id: o.track_id,
                        kind: track.kind.clone(),
                        lane: track.lane,
                        z_m: z0 + (z1 - z0) * (o.model_time - t0),
                    })
                })
                .collect();
            let (all, vts) = clip.scene.render(&placed, truth.frame, false);
            for b in vts.iter().filter_map(|t| t.visible_box) {
                for y in b[1].saturating_sub(2)..=(b[3] + 2).min(h - 1) {
                    for x in b[0].saturating_sub(2)..=(b[2] + 2).min(w - 1) {
                        let (s, t) = (frame.get_pixel(x, y), all.get_pixel(x, y));
                        for c in 0..3 {
                            let d = (s[c] as f64 - t[c] as f64) / 255.0;
                            se_s += d * d;
                            n_s += 1;
                        }
                    }
                }
            }
            for o in &truth.objects {
                let Some(vi) = scene.vehicle_index(&o.vehicle) else {
                    continue;
                };
                let m = &scene.vehicles[vi];
                let Ok(id) = m.id.trim_start_matches("car").parse::<u64>() else {
                    continue;
                };
                let Some(track) = clip.tracks.iter().find(|t| t.id == id) else {
                    continue;
                };
                let z = |t: f64| track.z_per_frame.get(t as usize).copied().flatten();
                let tau = o.model_time;
                let t0 = tau.floor();
                let (Some(z0), Some(z1)) = (z(t0), z(t0 + 1.0)) else {
                    continue;
                };
                let f = tau - t0;
                let place = |z_m| PlacedVehicle {
                    id,
                    kind: track.kind.clone(),
                    lane: track.lane,
                    z_m,
                };
                let (direct, vt) = clip.scene.render(&[place(z0 + (z1 - z0) * f)], 0, false);
                let Some(b) = vt[0].visible_box else { continue };
                let sprite = |zz: f64, tt: f64| {
                    let (d, _) = clip.scene.render(&[place(zz)], 0, false);
                    let map = WindowMap {
                        window: m.trajectory.at(tt),
                        w: m.sprite_width,
                        h: m.sprite_height,
                    };
                    sample_window(&d, &map)
                };
                let (s0, s1) = (sprite(z0, t0), sprite(z1, t0 + 1.0));
                let map = WindowMap {
                    window: m.trajectory.at(tau),
                    w: m.sprite_width,
                    h: m.sprite_height,
                };
                for y in b[1].saturating_sub(2)..=(b[3] + 2).min(h - 1) {
                    for x in b[0].saturating_sub(2)..=(b[2] + 2).min(w - 1) {
                        let (sx, sy) = map.to_sprite(x as f64, y as f64);
                        let inside = sx >= -0.5
                            && sy >= -0.5
                            && sx <= m.sprite_width as f64 - 0.5
                            && sy <= m.sprite_height as f64 - 0.5;
                        let (t, g) = (direct.get_pixel(x, y), bg.get_pixel(x, y));
                        for c in 0..3 {
                            let v = if inside {
                                let a = cubic(&s0[c], sx, sy);
                                let bb = cubic(&s1[c], sx, sy);
                                ((a + (bb - a) * f) * 255.0).round().clamp(0.0, 255.0)
                            } else {
                                g[c] as f64
                            };
                            let d = (v - t[c] as f64) / 255.0;
                            se_o += d * d;
                            n += 1;
                        }
                    }
                }
            }
            Ok(())
        },
    )?;
    println!(
        "resynth_psnr_db (synthesis vs direct render, vehicle regions) {:.2} dB; ceiling \
         (each vehicle alone, noise-free truth frames interpolated) {:.2} dB",
        psnr(se_s / n_s.max(1) as f64),
        psnr(se_o / n.max(1) as f64)
    );
    Ok(())
}
