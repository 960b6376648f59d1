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
use crate::model::Appearance;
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

#[derive(Clone, Copy)]
struct Bil {
    i00: usize,
    i10: usize,
    i01: usize,
    i11: usize,
    w00: f32,
    w10: f32,
    w01: f32,
    w11: f32,
}

#[inline]
fn bil(w: usize, h: usize, x: f64, y: f64) -> Bil {
    let xc = x.clamp(0.0, (w - 1) as f64);
    let yc = y.clamp(0.0, (h - 1) as f64);
    let x0 = xc.floor() as usize;
    let y0 = yc.floor() as usize;
    let x1 = (x0 + 1).min(w - 1);
    let y1 = (y0 + 1).min(h - 1);
    let fx = (xc - x0 as f64) as f32;
    let fy = (yc - y0 as f64) as f32;
    Bil {
        i00: y0 * w + x0,
        i10: y0 * w + x1,
        i01: y1 * w + x0,
        i11: y1 * w + x1,
        w00: (1.0 - fx) * (1.0 - fy),
        w10: fx * (1.0 - fy),
        w01: (1.0 - fx) * fy,
        w11: fx * fy,
    }
}

#[inline]
fn at(d: &[f32], b: &Bil) -> f32 {
    d[b.i00] * b.w00 + d[b.i10] * b.w10 + d[b.i01] * b.w01 + d[b.i11] * b.w11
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

/// Composite one vehicle into the float frame buffer and label its mask pixels.
fn paste(buf: &mut [f32], label: &mut [u32], w: usize, app: &Appearance, rect: PixRect, id: u32) {
    let (sw, sh) = (app.mask.width, app.mask.height);
    let map = WindowMap {
        window: app.window,
        w: sw,
        h: sh,
    };
    for y in rect[1]..rect[3] {
        for x in rect[0]..rect[2] {
            let (sx, sy) = map.to_sprite(x as f64, y as f64);
            if sx < -0.5 || sy < -0.5 || sx > sw as f64 - 0.5 || sy > sh as f64 - 0.5 {
                continue;
            }
            let b = bil(sw, sh, sx, sy);
            let m = at(&app.mask.data, &b).clamp(0.0, 1.0);
            let i = y * w + x;
            for c in 0..3 {
                let s = at(&app.sprite[c].data, &b);
                let sh_ = at(&app.shadow[c].data, &b);
                let p = &mut buf[3 * i + c];
                *p = m * s + (1.0 - m) * *p * sh_;
            }
            if m >= 0.5 {
                label[i] = id;
            }
        }
    }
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
    let decoded: Vec<_> = scene.vehicles.iter().map(|m| m.decode()).collect();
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
    let n = scenario.frame_count();
    for f in 0..n {
        checkpoint(progress)?;
        let states = sim.step();
        let mut apps: Vec<(AgentState, Appearance)> = states
            .into_par_iter()
            .map(|s| {
                let a = decoded[s.vehicle].appearance_at(s.tau);
                (s, a)
            })
            .collect();
        // Far to near.
        apps.sort_by(|a, b| b.0.distance_m.total_cmp(&a.0.distance_m));
        // Undo the previous frame's vehicles.
        for r in dirty.drain(..) {
            for y in r[1]..r[3] {
                let (a, b) = (y * w + r[0], y * w + r[2]);
                buf[3 * a..3 * b].copy_from_slice(&bgf[3 * a..3 * b]);
                label[a..b].fill(0);
                frame.as_mut()[3 * a..3 * b].copy_from_slice(&bg.as_raw()[3 * a..3 * b]);
            }
        }
        let mut rects: Vec<Option<PixRect>> = Vec::with_capacity(apps.len());
        for (s, app) in &apps {
            let r = window_pixels(app, w, h);
            if let Some(r) = r {
                paste(&mut buf, &mut label, w, app, r, s.instance as u32 + 1);
                dirty.push(r);
            }
            rects.push(r);
        }
        // Occluders and static pixels are restored from the background.
        for r in &dirty {
            for y in r[1]..r[3] {
                for x in r[0]..r[2] {
                    let i = y * w + x;
                    if !occ.fluctuating[i] {
                        buf[3 * i..3 * i + 3].copy_from_slice(&bgf[3 * i..3 * i + 3]);
                        label[i] = 0;
                    }
                }
            }
        }
        if params.noise_sigma > 0.0 {
            let sigma = params.noise_sigma as f32;
            for (o, v) in frame.as_mut().iter_mut().zip(&buf) {
                *o = (*v * 255.0 + sigma * rng.normal() as f32)
                    .round()
                    .clamp(0.0, 255.0) as u8;
            }
        } else {
            let out = frame.as_mut();
            for r in &dirty {
                for y in r[1]..r[3] {
                    for i in 3 * (y * w + r[0])..3 * (y * w + r[2]) {
                        out[i] = (buf[i] * 255.0).round().clamp(0.0, 255.0) as u8;
                    }
                }
            }
        }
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
        sink(f, &frame, &truth)?;
        progress.report("synthesis", (f + 1) as f64 / n.max(1) as f64, "");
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
