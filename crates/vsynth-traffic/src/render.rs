//! The synthesis stage (thesis §2.3.2): the frame buffer starts as the
//! background; for each vehicle, back to front by distance along the road, the
//! appearance is rebuilt from the PCA model at its fractional model time
//! (eqs. 2.3/2.4), scaled to the trajectory window at that time, the frame is
//! multiplied by the shadow map outside the soft mask and the sprite is pasted
//! with the mask; finally occluder pixels are restored from the occlusion map.
//! Only the regions touched by vehicles are recomputed per frame, so memory is
//! bounded by one frame buffer and the per-vehicle sprites of that frame.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vsynth_core::geometry::{polygon_area, polygon_bounds, Point};
use vsynth_core::{Frame, Progress};

use crate::extract::WindowMap;
use crate::follow::{AgentState, FollowParams, Simulation};
use crate::model::{split_vector, Appearance};
use crate::scenario::{Rng, Scenario};
use crate::scene::Scene;
use crate::truth::{FrameTruth, ObjectTruth};
use crate::{checkpoint, TrafficError};

/// Parameters of [`synthesize`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthParams {
    pub follow: FollowParams,
    /// Std-dev of Gaussian sensor noise added to every output frame (8-bit levels; 0 = none).
    pub noise_sigma: f64,
    /// Speeds below this (m/s) count as stopped.
    pub stopped_below_mps: f64,
}

impl Default for SynthParams {
    fn default() -> Self {
        Self {
            follow: FollowParams::default(),
            noise_sigma: 0.0,
            stopped_below_mps: 0.2,
        }
    }
}

/// What a synthesis run produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynthSummary {
    pub frames: u64,
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    /// Instances that entered the road at some point.
    pub instances_shown: usize,
    pub seconds: f64,
}

/// Pixel rectangle `[x0, y0, x1, y1)` clipped to the image.
type PixRect = [usize; 4];

fn window_pixels(app: &Appearance, w: usize, h: usize) -> Option<PixRect> {
    let r = app.window;
    let x0 = (r.x0 + 0.5).floor().max(0.0) as usize;
    let y0 = (r.y0 + 0.5).floor().max(0.0) as usize;
    let x1 = ((r.x1 + 0.5).ceil().max(0.0) as usize).min(w);
    let y1 = ((r.y1 + 0.5).ceil().max(0.0) as usize).min(h);
    (x1 > x0 && y1 > y0).then_some([x0, y0, x1, y1])
}

/// Composite one vehicle into the float frame buffer and label its mask pixels
/// (rows in parallel; bilinear weights precomputed per column and row).
fn paste(
    buf: &mut [f32],
    label: &mut [u32],
    w: usize,
    app: &Appearance,
    rect: PixRect,
    id: u32,
    fl: &[bool],
) {
    let (sw, sh) = (app.mask.width, app.mask.height);
    let map = WindowMap {
        window: app.window,
        w: sw,
        h: sh,
    };
    let axis = |n: usize, s: f64| -> Option<(usize, usize, f32)> {
        if s < -0.5 || s > n as f64 - 0.5 {
            return None;
        }
        let c = s.clamp(0.0, (n - 1) as f64);
        let i0 = c.floor() as usize;
        Some((i0, (i0 + 1).min(n - 1), (c - i0 as f64) as f32))
    };
    let cols: Vec<Option<(usize, usize, f32)>> = (rect[0]..rect[2])
        .map(|x| axis(sw, map.to_sprite(x as f64, 0.0).0))
        .collect();
    let planes = [
        &app.sprite[0].data,
        &app.sprite[1].data,
        &app.sprite[2].data,
        &app.shadow[0].data,
        &app.shadow[1].data,
        &app.shadow[2].data,
    ];
    let mask = &app.mask.data;
    buf.par_chunks_mut(3 * w)
        .zip(label.par_chunks_mut(w))
        .enumerate()
        .skip(rect[1])
        .take(rect[3] - rect[1])
        .for_each(|(y, (brow, lrow))| {
            let Some((j0, j1, fy)) = axis(sh, map.to_sprite(0.0, y as f64).1) else {
                return;
            };
            let (r0, r1) = (j0 * sw, j1 * sw);
            for (ci, col) in cols.iter().enumerate() {
                let Some((i0, i1, fx)) = *col else { continue };
                let x = rect[0] + ci;
                if !fl[y * w + x] {
                    continue;
                }
                let (w00, w10, w01, w11) = (
                    (1.0 - fx) * (1.0 - fy),
                    fx * (1.0 - fy),
                    (1.0 - fx) * fy,
                    fx * fy,
                );
                let g = |d: &[f32]| {
                    d[r0 + i0] * w00 + d[r0 + i1] * w10 + d[r1 + i0] * w01 + d[r1 + i1] * w11
                };
                let m = g(mask).clamp(0.0, 1.0);
                let px = &mut brow[3 * x..3 * x + 3];
                for c in 0..3 {
                    px[c] = m * g(planes[c]) + (1.0 - m) * px[c] * g(planes[3 + c]);
                }
                if m >= 0.5 {
                    lrow[x] = id;
                }
            }
        });
}

/// Per image row, the merged column intervals covered by `rects`.
fn row_spans(rects: &[PixRect], h: usize) -> Vec<Vec<(usize, usize)>> {
    let mut rows: Vec<Vec<(usize, usize)>> = vec![Vec::new(); h];
    for r in rects {
        for row in rows.iter_mut().take(r[3]).skip(r[1]) {
            row.push((r[0], r[2]));
        }
    }
    for row in &mut rows {
        if row.len() > 1 {
            row.sort_unstable();
            let mut merged: Vec<(usize, usize)> = Vec::with_capacity(row.len());
            for &(a, b) in row.iter() {
                match merged.last_mut() {
                    Some(l) if a <= l.1 => l.1 = l.1.max(b),
                    _ => merged.push((a, b)),
                }
            }
            *row = merged;
        }
    }
    rows
}

/// Render `scenario` over `scene`, calling `sink(frame_index, frame, truth)` for every frame in order.
pub fn synthesize<F>(
    scene: &Scene,
    scenario: &Scenario,
    params: &SynthParams,
    progress: &dyn Progress,
    mut sink: F,
) -> Result<SynthSummary, TrafficError>
where
    F: FnMut(u64, &Frame, &FrameTruth) -> Result<(), TrafficError>,
{
    let started = std::time::Instant::now();
    let vehicle_of = scenario.validate(scene)?;
    if !(params.noise_sigma.is_finite() && params.noise_sigma >= 0.0) {
        return Err(TrafficError::invalid(
            "noise_sigma",
            "a non-negative number",
            params.noise_sigma,
        ));
    }
    let fp = &params.follow;
    for (name, v) in [
        ("follow.max_accel", fp.max_accel),
        ("follow.comfort_decel", fp.comfort_decel),
        ("follow.max_decel", fp.max_decel),
        ("follow.length_over_width", fp.length_over_width),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(TrafficError::invalid(name, "a positive number", v));
        }
    }
    if !(fp.min_gap_m.is_finite()
        && fp.min_gap_m >= 0.0
        && fp.headway_s.is_finite()
        && fp.headway_s >= 0.0)
    {
        return Err(TrafficError::invalid(
            "follow.min_gap_m/headway_s",
            "non-negative numbers",
            format!("{}/{}", fp.min_gap_m, fp.headway_s),
        ));
    }
    let bg = scene.background()?;
    let occ = scene.occlusion_map()?;
    let (w, h) = (scene.width as usize, scene.height as usize);
    if bg.dimensions() != (scene.width, scene.height) {
        return Err(TrafficError::CorruptScene(
            "background size differs from the scene size".into(),
        ));
    }
    let bgf: Vec<f32> = bg.as_raw().iter().map(|v| *v as f32 / 255.0).collect();
    let decoded = scene
        .vehicles
        .iter()
        .map(|m| m.decode())
        .collect::<Result<Vec<_>, _>>()?;
    let mut sim = Simulation::new(
        &scene.vehicles,
        &scene.road,
        scenario,
        &vehicle_of,
        &params.follow,
        scene.fps,
    );
    let mut buf = bgf.clone();
    let mut label = vec![0u32; w * h];
    let mut frame = bg.clone();
    let mut dirty: Vec<PixRect> = Vec::new();
    let mut rng = Rng::new(scenario.seed);
    let mut shown = vec![false; scenario.instances.len()];
    let mut cache: std::collections::HashMap<(usize, i64), Vec<f32>> =
        std::collections::HashMap::new();
    let n = scenario.frame_count();
    let prof = std::env::var_os("VSYNTH_TRAFFIC_PROFILE").is_some();
    let mut acc = [0f64; 4];
    for f in 0..n {
        checkpoint(progress)?;
        let t_a = std::time::Instant::now();
        let states = sim.step();
        let t_b = std::time::Instant::now();
        // Reconstructions at integer model frames are cached (eq. 2.4: the appearance at a
        // fractional time interpolates its neighbours), so slow or stopped vehicles cost little.
        let mut need: Vec<(usize, i64)> = Vec::new();
        for st in &states {
            let m = &scene.vehicles[st.vehicle];
            let t0 = st
                .tau
                .floor()
                .clamp(m.first_frame as f64, m.last_frame as f64) as i64;
            need.push((st.vehicle, t0));
            need.push((st.vehicle, (t0 + 1).min(m.last_frame)));
        }
        need.sort_unstable();
        need.dedup();
        cache.retain(|k, _| need.binary_search(k).is_ok());
        let missing: Vec<(usize, i64)> = need
            .iter()
            .copied()
            .filter(|k| !cache.contains_key(k))
            .collect();
        let fresh: Vec<((usize, i64), Vec<f32>)> = missing
            .into_par_iter()
            .map(|(v, t)| ((v, t), decoded[v].vector_at(t as f64)))
            .collect();
        cache.extend(fresh);
        let mut apps: Vec<(AgentState, Appearance)> = states
            .into_par_iter()
            .map(|st| {
                let m = &scene.vehicles[st.vehicle];
                let tau = st.tau.clamp(m.first_frame as f64, m.last_frame as f64);
                let t0 = tau.floor() as i64;
                let t1 = (t0 + 1).min(m.last_frame);
                let f = (tau - t0 as f64) as f32;
                let (a, b) = (&cache[&(st.vehicle, t0)], &cache[&(st.vehicle, t1)]);
                let y: Vec<f32> = a
                    .iter()
                    .zip(b.iter())
                    .map(|(p, q)| p + (q - p) * f)
                    .collect();
                let app = split_vector(m, &y, m.trajectory.at(st.tau));
                (st, app)
            })
            .collect();
        let t_c = std::time::Instant::now();
        // Far to near.
        apps.sort_by(|a, b| b.0.distance_m.total_cmp(&a.0.distance_m));
        // Undo the previous frame's vehicles.
        {
            let spans = row_spans(&dirty, h);
            let bg_raw = bg.as_raw();
            buf.par_chunks_mut(3 * w)
                .zip(label.par_chunks_mut(w))
                .zip(frame.as_mut().par_chunks_mut(3 * w))
                .zip(spans.par_iter())
                .enumerate()
                .for_each(|(y, (((brow, lrow), orow), sp))| {
                    for &(a, b) in sp {
                        let o = 3 * y * w;
                        brow[3 * a..3 * b].copy_from_slice(&bgf[o + 3 * a..o + 3 * b]);
                        orow[3 * a..3 * b].copy_from_slice(&bg_raw[o + 3 * a..o + 3 * b]);
                        lrow[a..b].fill(0);
                    }
                });
            dirty.clear();
        }
        let mut rects: Vec<Option<PixRect>> = Vec::with_capacity(apps.len());
        for (s, app) in &apps {
            let r = window_pixels(app, w, h);
            if let Some(r) = r {
                paste(
                    &mut buf,
                    &mut label,
                    w,
                    app,
                    r,
                    s.instance as u32 + 1,
                    &occ.fluctuating,
                );
                dirty.push(r);
            }
            rects.push(r);
        }
        // Static pixels (occluders) were never composited; touched pixels are quantised once
        // per row over the union of this frame's windows.
        let noisy = params.noise_sigma > 0.0;
        if !noisy {
            let spans = row_spans(&dirty, h);
            buf.par_chunks(3 * w)
                .zip(frame.as_mut().par_chunks_mut(3 * w))
                .zip(spans.par_iter())
                .for_each(|((brow, orow), sp)| {
                    for &(a, b) in sp {
                        for i in 3 * a..3 * b {
                            orow[i] = (brow[i] * 255.0).round().clamp(0.0, 255.0) as u8;
                        }
                    }
                });
        }
        if noisy {
            let sigma = params.noise_sigma as f32;
            for (o, v) in frame.as_mut().iter_mut().zip(&buf) {
                *o = (*v * 255.0 + sigma * rng.normal() as f32)
                    .round()
                    .clamp(0.0, 255.0) as u8;
            }
        }
        let t_d = std::time::Instant::now();
        // Ground truth.
        let mut objects = Vec::with_capacity(apps.len());
        let mut queue = vec![0usize; scene.road.lanes.max(1)];
        for ((s, app), r) in apps.iter().zip(&rects) {
            shown[s.instance] = true;
            let id = s.instance as u32 + 1;
            let mut count = 0u64;
            let mut bb = [usize::MAX, usize::MAX, 0, 0];
            if let Some(r) = r {
                for y in r[1]..r[3] {
                    for x in r[0]..r[2] {
                        if label[y * w + x] == id {
                            count += 1;
                            bb = [bb[0].min(x), bb[1].min(y), bb[2].max(x), bb[3].max(y)];
                        }
                    }
                }
            }
            let map = WindowMap {
                window: app.window,
                w: app.mask.width,
                h: app.mask.height,
            };
            let poly: Vec<Point> = app
                .polygon
                .iter()
                .map(|p| {
                    let (x, y) = map.to_image(p[0], p[1]);
                    [x, y]
                })
                .collect();
            let pb = polygon_bounds(&poly).unwrap_or((0.0, 0.0, 0.0, 0.0));
            let area = polygon_area(&poly).max(1e-9);
            let stopped = s.speed_mps.abs() < params.stopped_below_mps;
            if s.speed_mps < 1.0 && s.lane < queue.len() {
                queue[s.lane] += 1;
            }
            objects.push(ObjectTruth {
                track_id: s.instance as u64,
                vehicle: scene.vehicles[s.vehicle].id.clone(),
                lane: s.lane,
                bbox: (count > 0).then(|| {
                    [
                        bb[0] as f64,
                        bb[1] as f64,
                        (bb[2] - bb[0] + 1) as f64,
                        (bb[3] - bb[1] + 1) as f64,
                    ]
                }),
                full_bbox: [pb.0, pb.1, pb.2 - pb.0, pb.3 - pb.1],
                visible_fraction: (count as f64 / area).min(1.0),
                visible_pixels: count,
                model_time: s.tau,
                distance_m: s.distance_m,
                speed_mps: s.speed_mps,
                stopped,
                reversing: s.speed_mps < -0.05,
            });
        }
        objects.sort_by_key(|o| o.track_id);
        let truth = FrameTruth {
            frame: f,
            time_s: f as f64 / scenario.fps,
            objects,
            queue_length: queue,
            width: scene.width,
            height: scene.height,
            instance_mask: label.clone(),
        };
        if prof {
            let t_e = std::time::Instant::now();
            acc[0] += (t_b - t_a).as_secs_f64();
            acc[1] += (t_c - t_b).as_secs_f64();
            acc[2] += (t_d - t_c).as_secs_f64();
            acc[3] += (t_e - t_d).as_secs_f64();
        }
        sink(f, &frame, &truth)?;
        progress.report("synthesis", (f + 1) as f64 / n.max(1) as f64, "");
    }
    if prof {
        eprintln!(
            "synthesis seconds: sim {:.3} appearance {:.3} composite {:.3} truth {:.3}",
            acc[0], acc[1], acc[2], acc[3]
        );
    }
    Ok(SynthSummary {
        frames: n,
        width: scene.width,
        height: scene.height,
        fps: scenario.fps,
        instances_shown: shown.iter().filter(|s| **s).count(),
        seconds: started.elapsed().as_secs_f64(),
    })
}
