//! The synthesis stage (thesis §2.3.2): the frame buffer starts as the
//! background; for each vehicle, back to front by distance along the road, the
//! appearance is rebuilt from the PCA model at its fractional model time
//! (eqs. 2.3/2.4), scaled to the trajectory window at that time, the frame is
//! multiplied by the shadow map outside the soft mask and the sprite is pasted
//! with the mask; finally occluder pixels are restored from the occlusion map.
//! Only the regions touched by vehicles are recomputed per frame, so memory is
//! bounded by one frame buffer and the per-vehicle sprites of that frame.
//!
//! Reconstructions are cached per vehicle and integer model frame together with the
//! soft mask of their polygon (interpolating two masks equals rasterising the
//! interpolated polygon to well within a level: the vertices move a fraction of a
//! sprite pixel between frames). A sprite is resampled to its window separably with
//! the Catmull–Rom kernel (along x once per sprite row, along y while compositing
//! each image row, all rows in parallel, vehicles in depth order per row); bilinear
//! interpolation blurred the large, near vehicles by up to half a pixel.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vsynth_core::geometry::{polygon_area, polygon_bounds, Point};
use vsynth_core::{Frame, Progress};

use crate::annotation::Rect;
use crate::extract::WindowMap;
use crate::extract::SHADOW_MAX;
use crate::follow::{AgentState, FollowParams, Simulation};
use crate::masks::soft_mask;
use crate::model::VehicleModel;
use crate::scenario::{rng, Scenario};
use crate::scene::Scene;
use crate::truth::{FrameTruth, ObjectTruth};
use crate::TrafficError;
use vsynth_core::progress::checkpoint;

/// Parameters of [`synthesize`].
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthParams {
    #[cfg_attr(feature = "schema", schema(default))]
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

fn window_pixels(window: &Rect, w: usize, h: usize) -> Option<PixRect> {
    let r = window;
    let x0 = (r.x0 + 0.5).floor().max(0.0) as usize;
    let y0 = (r.y0 + 0.5).floor().max(0.0) as usize;
    let x1 = ((r.x1 + 0.5).ceil().max(0.0) as usize).min(w);
    let y1 = ((r.y1 + 0.5).ceil().max(0.0) as usize).min(h);
    (x1 > x0 && y1 > y0).then_some([x0, y0, x1, y1])
}

/// Catmull–Rom kernel (support ±2).
#[inline]
fn catmull_rom(x: f64) -> f64 {
    let x = x.abs();
    if x < 1.0 {
        (1.5 * x - 2.5) * x * x + 1.0
    } else if x < 2.0 {
        ((-0.5 * x + 2.5) * x - 4.0) * x + 2.0
    } else {
        0.0
    }
}

/// Resampling weights along one axis: for every output pixel of `out0..out1`, a
/// contiguous run of source indices (`start`, `len`) and their weights, or `len == 0`
/// when the pixel lies outside the sprite (beyond half a sprite pixel of its border).
/// The Catmull–Rom kernel interpolates (sharper than bilinear, which blurs by up to half
/// a pixel wherever the sample falls between sprite pixels); the border is replicated.
struct Axis {
    start: Vec<u32>,
    len: Vec<u32>,
    offset: Vec<u32>,
    weights: Vec<f32>,
    /// When the sprite has at least 4 pixels along the axis: per output pixel the first of
    /// 4 source indices and their weights (runs shortened at the border are padded).
    four: Option<Vec<(u32, [f32; 4])>>,
}

impl Axis {
    fn new(n: usize, w0: f64, w1: f64, out0: usize, out1: usize) -> Axis {
        let per = n as f64 / (w1 - w0).max(1e-9);
        // No widening when the window is smaller than the sprite: the sprite holds the
        // source window upsampled (already filtered by the camera at the window's size,
        // which is the size it is drawn at), so interpolating it is what reproduces the
        // observed pixels; a minification prefilter would blur them a second time.
        let radius = 2.0;
        let cap = out1.saturating_sub(out0);
        let mut ax = Axis {
            start: Vec::with_capacity(cap),
            len: Vec::with_capacity(cap),
            offset: Vec::with_capacity(cap),
            weights: Vec::with_capacity(4 * cap),
            four: None,
        };
        let last = n as i64 - 1;
        for o in out0..out1 {
            let s = (o as f64 - w0) * per - 0.5;
            ax.offset.push(ax.weights.len() as u32);
            if s < -0.5 || s > n as f64 - 0.5 || n == 0 {
                ax.start.push(0);
                ax.len.push(0);
                continue;
            }
            let lo = (s - radius).floor() as i64 + 1;
            let hi = (s + radius).ceil() as i64 - 1;
            let (a, b) = (lo.clamp(0, last), hi.clamp(0, last));
            let base = ax.weights.len();
            ax.weights.resize(base + (b - a + 1) as usize, 0.0);
            let mut sum = 0.0;
            for i in lo..=hi {
                let wgt = catmull_rom(i as f64 - s);
                if wgt == 0.0 {
                    continue;
                }
                let j = i.clamp(0, last);
                ax.weights[base + (j - a) as usize] += wgt as f32;
                sum += wgt;
            }
            if sum.abs() > 1e-12 {
                let inv = (1.0 / sum) as f32;
                for v in &mut ax.weights[base..] {
                    *v *= inv;
                }
            }
            ax.start.push(a as u32);
            ax.len.push((b - a + 1) as u32);
        }
        if n >= 4 {
            let four = (0..cap)
                .map(|i| {
                    let (st, wts) = ax.taps(i);
                    let s4 = st.min(n - 4);
                    let mut w4 = [0f32; 4];
                    for (k, wt) in wts.iter().enumerate() {
                        w4[st + k - s4] = *wt;
                    }
                    (s4 as u32, w4)
                })
                .collect();
            ax.four = Some(four);
        }
        ax
    }

    #[inline]
    fn taps(&self, i: usize) -> (usize, &[f32]) {
        let o = self.offset[i] as usize;
        (
            self.start[i] as usize,
            &self.weights[o..o + self.len[i] as usize],
        )
    }
}

thread_local! {
    /// Scratch buffer for one interpolated sprite row.
    static PX: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Number of planes resampled per vehicle: soft mask, sprite R, G, B and the grey shadow map.
const NP: usize = 5;
/// Values a sprite pixel is stored with (the planes padded for vector arithmetic).
const NS: usize = 8;

/// A reconstruction at an integer model frame (eq. 2.3), ready for blending: the polygon
/// vertices (vector layout) and, per sprite pixel, the soft mask of that polygon, the
/// clamped RGB sprite and the clamped grey shadow map, interleaved (`NP` values a pixel).
struct Keyed {
    vertices: Vec<f32>,
    pixels: Vec<f32>,
}

fn keyed(m: &VehicleModel, y: &[f32]) -> Keyed {
    let (sw, sh) = (m.sprite_width, m.sprite_height);
    let nv = m.n_vertices;
    let vertices = y[..2 * nv].to_vec();
    let mask = soft_mask(&sprite_polygon(m, &vertices), sw, sh, m.mask_softness);
    let wh = sw * sh;
    let off = 2 * nv;
    let mut pixels = vec![0f32; NS * wh];
    for (i, px) in pixels.chunks_exact_mut(NS).enumerate() {
        px[0] = mask.data[i].clamp(0.0, 1.0);
        px[1] = y[off + i].clamp(0.0, 1.0);
        px[2] = y[off + wh + i].clamp(0.0, 1.0);
        px[3] = y[off + 2 * wh + i].clamp(0.0, 1.0);
        px[4] = y[off + 3 * wh + i].clamp(0.0, SHADOW_MAX);
    }
    Keyed { vertices, pixels }
}

/// Mask polygon (sprite pixel coordinates) from the vertex part of an appearance vector.
fn sprite_polygon(m: &VehicleModel, v: &[f32]) -> Vec<Point> {
    let c = [
        (m.sprite_width as f64 - 1.0) / 2.0,
        (m.sprite_height as f64 - 1.0) / 2.0,
    ];
    (0..m.n_vertices)
        .map(|i| {
            [
                c[0] + (v[2 * i] / m.vertex_scale) as f64,
                c[1] + (v[2 * i + 1] / m.vertex_scale) as f64,
            ]
        })
        .collect()
}

/// One vehicle of a frame, ready to composite: its appearance at the fractional model time
/// resampled horizontally to the window's columns; rows are resampled while compositing.
struct Patch {
    window: Rect,
    polygon: Vec<Point>,
    sprite_w: usize,
    sprite_h: usize,
    rect: Option<PixRect>,
    /// Rows resampled along x: for each sprite row and rect column, `NP` values.
    rows: Vec<f32>,
    ry: Option<Axis>,
}

/// The patch of a vehicle at fractional model time: the reconstructions `a`, `b` of the
/// neighbouring integer frames interpolated with weight `f` (eq. 2.4; reconstruction is
/// linear in the coefficients, so this is the appearance of the interpolated coefficients,
/// with the soft masks of the two polygons interpolated likewise), placed in `window`.
fn make_patch(
    m: &VehicleModel,
    (a, b, f): (&Keyed, &Keyed, f32),
    window: Rect,
    (w, h): (usize, usize),
    px: &mut Vec<f32>,
    mut rows: Vec<f32>,
) -> Patch {
    let (sw, sh) = (m.sprite_width, m.sprite_height);
    let vertices: Vec<f32> = a
        .vertices
        .iter()
        .zip(&b.vertices)
        .map(|(p, q)| p + (q - p) * f)
        .collect();
    let rect = window_pixels(&window, w, h);
    let mut patch = Patch {
        window,
        polygon: sprite_polygon(m, &vertices),
        sprite_w: sw,
        sprite_h: sh,
        rect,
        rows: Vec::new(),
        ry: None,
    };
    let Some(r) = rect else {
        patch.rows = rows;
        return patch;
    };
    let rx = Axis::new(sw, window.x0, window.x1, r[0], r[2]);
    let ry = Axis::new(sh, window.y0, window.y1, r[1], r[3]);
    let rw = r[2] - r[0];
    rows.clear();
    rows.reserve(NP * sh * rw);
    for j in 0..sh {
        // Interpolate one sprite row at a time (it stays in cache for the taps).
        let o = j * sw * NS;
        px.clear();
        px.extend(
            a.pixels[o..o + sw * NS]
                .iter()
                .zip(&b.pixels[o..o + sw * NS])
                .map(|(p, q)| p + (q - p) * f),
        );
        let srow = &px[..];
        if let Some(four) = &rx.four {
            for (i, (s4, w4)) in four.iter().enumerate() {
                let mut acc = [0f32; NS];
                if rx.len[i] == 0 {
                    acc[0] = f32::NAN;
                } else {
                    let o = *s4 as usize * NS;
                    let src = &srow[o..o + 4 * NS];
                    for k in 0..4 {
                        for p in 0..NS {
                            acc[p] += w4[k] * src[k * NS + p];
                        }
                    }
                }
                rows.extend_from_slice(&acc[..NP]);
            }
            continue;
        }
        for i in 0..rw {
            let (st, wts) = rx.taps(i);
            let mut acc = [0f32; NS];
            if wts.is_empty() {
                acc[0] = f32::NAN;
            }
            for (wt, s) in wts.iter().zip(srow[st * NS..].chunks_exact(NS)) {
                for p in 0..NS {
                    acc[p] += wt * s[p];
                }
            }
            rows.extend_from_slice(&acc[..NP]);
        }
    }
    patch.rows = rows;
    patch.ry = Some(ry);
    patch
}

/// Composite the patches (far to near) over image row `y`: `mask·sprite + (1−mask)·frame·shadow`
/// (eq. 2.4 pasting with the soft mask and the shadow map), labelling pixels where the
/// mask is at least ½. Static (occluder) pixels are left alone.
fn composite_row(
    brow: &mut [f32],
    lrow: &mut [u32],
    y: usize,
    patches: &[(u32, &Patch)],
    fl: &[bool],
    tmp: &mut Vec<f32>,
) {
    let w = lrow.len();
    for &(id, p) in patches {
        let (Some(r), Some(ry)) = (p.rect, p.ry.as_ref()) else {
            continue;
        };
        if y < r[1] || y >= r[3] {
            continue;
        }
        let (st, wts) = ry.taps(y - r[1]);
        if wts.is_empty() {
            continue;
        }
        let rw = r[2] - r[0];
        let n = NP * rw;
        tmp.clear();
        tmp.extend(p.rows[st * n..(st + 1) * n].iter().map(|v| wts[0] * v));
        for (k, wt) in wts.iter().enumerate().skip(1) {
            let src = &p.rows[(st + k) * n..(st + k + 1) * n];
            for (o, v) in tmp.iter_mut().zip(src) {
                *o += wt * v;
            }
        }
        let flrow = &fl[y * w..(y + 1) * w];
        for (i, q) in tmp.chunks_exact(NP).enumerate() {
            let x = r[0] + i;
            if !flrow[x] || q[0].is_nan() {
                continue;
            }
            let m = q[0].clamp(0.0, 1.0);
            let d = (1.0 - m) * q[4].clamp(0.0, SHADOW_MAX);
            let px = &mut brow[3 * x..3 * x + 3];
            px[0] = m * q[1].clamp(0.0, 1.0) + d * px[0];
            px[1] = m * q[2].clamp(0.0, 1.0) + d * px[1];
            px[2] = m * q[3].clamp(0.0, 1.0) + d * px[2];
            if m >= 0.5 {
                lrow[x] = id;
            }
        }
    }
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
    let mut rng = rng(scenario.seed);
    let mut shown = vec![false; scenario.instances.len()];
    let mut pool: Vec<Vec<f32>> = Vec::new();
    let mut cache: std::collections::HashMap<(usize, i64), Keyed> =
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
        let fresh: Vec<((usize, i64), Keyed)> = missing
            .into_par_iter()
            .map(|(v, t)| {
                let y = decoded[v].vector_at(t as f64);
                ((v, t), keyed(&scene.vehicles[v], &y))
            })
            .collect();
        cache.extend(fresh);
        while pool.len() < states.len() {
            pool.push(Vec::new());
        }
        let bufs: Vec<Vec<f32>> = pool.drain(..states.len()).collect();
        let mut apps: Vec<(AgentState, Patch)> = states
            .into_par_iter()
            .zip(bufs)
            .map(|(st, rows)| {
                let m = &scene.vehicles[st.vehicle];
                let tau = st.tau.clamp(m.first_frame as f64, m.last_frame as f64);
                let t0 = tau.floor() as i64;
                let t1 = (t0 + 1).min(m.last_frame);
                let f = (tau - t0 as f64) as f32;
                let (a, b) = (&cache[&(st.vehicle, t0)], &cache[&(st.vehicle, t1)]);
                let patch = PX.with(|px| {
                    make_patch(
                        m,
                        (a, b, f),
                        m.trajectory.at(st.tau),
                        (w, h),
                        &mut px.borrow_mut(),
                        rows,
                    )
                });
                (st, patch)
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
        let order: Vec<(u32, &Patch)> = apps
            .iter()
            .map(|(s, p)| (s.instance as u32 + 1, p))
            .collect();
        dirty.extend(apps.iter().filter_map(|(_, p)| p.rect));
        let y0 = dirty.iter().map(|r| r[1]).min().unwrap_or(0);
        let y1 = dirty.iter().map(|r| r[3]).max().unwrap_or(0);
        let fl = &occ.fluctuating;
        buf.par_chunks_mut(3 * w)
            .zip(label.par_chunks_mut(w))
            .enumerate()
            .skip(y0)
            .take(y1.saturating_sub(y0))
            .for_each_init(Vec::new, |tmp, (y, (brow, lrow))| {
                composite_row(brow, lrow, y, &order, fl, tmp);
            });
        let rects: Vec<Option<PixRect>> = apps.iter().map(|(_, p)| p.rect).collect();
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
                            // Round half up (values are non-negative once clamped): as `round`.
                            orow[i] = ((brow[i] * 255.0).clamp(0.0, 255.0) + 0.5) as u8;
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
                w: app.sprite_w,
                h: app.sprite_h,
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
        pool.extend(apps.into_iter().map(|(_, p)| p.rows));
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resampling_weights_sum_to_one_and_interpolate_at_sprite_pixel_centres() {
        // A window of the sprite's own size: output pixel i samples sprite pixel i exactly.
        let ax = Axis::new(10, 20.5, 30.5, 18, 33);
        let four = ax.four.as_ref().unwrap();
        for (i, o) in (18..33).enumerate() {
            let inside = (21..=30).contains(&o);
            assert_eq!(ax.len[i] > 0, inside, "pixel {o}");
            if !inside {
                continue;
            }
            let (s4, w4) = four[i];
            let sum: f32 = w4.iter().sum();
            assert!((sum - 1.0).abs() < 1e-5);
            let j = o - 21;
            for (k, wt) in w4.iter().enumerate() {
                let expect = if s4 as usize + k == j { 1.0 } else { 0.0 };
                assert!((wt - expect).abs() < 1e-6, "pixel {o} tap {k}: {wt}");
            }
        }
        // Magnified 3×: a linear ramp is reproduced (Catmull–Rom is exact on lines).
        let ax = Axis::new(8, 0.0, 24.0, 0, 24);
        let ramp: Vec<f32> = (0..8).map(|i| i as f32).collect();
        for o in 6..18 {
            let (st, wts) = ax.taps(o);
            let v: f32 = wts.iter().enumerate().map(|(k, w)| w * ramp[st + k]).sum();
            let s = (o as f32) / 3.0 - 0.5;
            assert!((v - s).abs() < 1e-4, "{o}: {v} vs {s}");
        }
    }
}
