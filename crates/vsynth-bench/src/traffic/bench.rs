//! Benchmark metrics on the procedural traffic scene (for `vsynth bench traffic`):
//! reconstruction and extrapolation quality, resynthesis against directly
//! rendered truth, ground-truth box accuracy, analysis and rendering speed and
//! model compression; and ([`long_analysis_metrics`]) the analysis of a
//! 10-minute 1080p clip streamed from a generator, with its time and peak memory.

use std::collections::BTreeMap;
use std::time::Instant;

use vsynth_core::background::MedianParams;
use vsynth_core::video::FrameSource;
use vsynth_core::NoProgress;
use vsynth_scenes::traffic::{PlacedVehicle, ScriptTrack};

use super::long_clip::LongClip;
use super::procedural::{procedural_clip, procedural_clip_with_keyframes, ProceduralClip};
use vsynth_traffic::analyze::{
    analyze, analyze_with_background, composite_se, psnr, sample_window, AnalyzeParams,
};
use vsynth_traffic::extract::WindowMap;
use vsynth_traffic::propose::{propose, ProposeParams};
use vsynth_traffic::render::{synthesize, SynthParams};
use vsynth_traffic::scenario::{preset, PresetParams, Scenario, SpeedProfile, VehicleInstance};
use vsynth_traffic::scene::Scene;
use vsynth_traffic::truth::FrameTruth;
use vsynth_traffic::TrafficError;

fn z_at(track: &ScriptTrack, tau: f64) -> Option<f64> {
    let n = track.z_per_frame.len();
    if n == 0 {
        return None;
    }
    let t = tau.clamp(0.0, (n - 1) as f64);
    let i0 = t.floor() as usize;
    let i1 = (i0 + 1).min(n - 1);
    let f = t - i0 as f64;
    // Constant speed: extrapolate linearly from neighbouring known frames.
    let (a, b) = (
        track.z_per_frame[i0]?,
        track.z_per_frame[i1].unwrap_or(track.z_per_frame[i0]?),
    );
    Some(a + (b - a) * f)
}

/// Direct render of the vehicles of a synthesised frame; returns the image and truth boxes by track id.
fn direct_truth(
    clip: &ProceduralClip,
    scene: &Scene,
    truth: &FrameTruth,
) -> (vsynth_core::Frame, BTreeMap<u64, Option<[u32; 4]>>) {
    let placed: Vec<PlacedVehicle> = truth
        .objects
        .iter()
        .filter_map(|o| {
            let vi = scene.vehicle_index(&o.vehicle)?;
            let id: u64 = scene.vehicles[vi]
                .id
                .trim_start_matches("car")
                .parse()
                .ok()?;
            let track = clip.tracks.iter().find(|t| t.id == id)?;
            Some(PlacedVehicle {
                id: o.track_id,
                kind: track.kind.clone(),
                lane: track.lane,
                z_m: z_at(track, o.model_time)?,
            })
        })
        .collect();
    let (img, vt) = clip.scene.render(&placed, truth.frame, false);
    (img, vt.into_iter().map(|t| (t.id, t.visible_box)).collect())
}

fn iou(a: [f64; 4], b: [u32; 4]) -> f64 {
    // a: x, y, w, h; b: inclusive x0, y0, x1, y1.
    let (ax0, ay0, ax1, ay1) = (a[0], a[1], a[0] + a[2], a[1] + a[3]);
    let (bx0, by0, bx1, by1) = (
        b[0] as f64,
        b[1] as f64,
        b[2] as f64 + 1.0,
        b[3] as f64 + 1.0,
    );
    let ix = (ax1.min(bx1) - ax0.max(bx0)).max(0.0);
    let iy = (ay1.min(by1) - ay0.max(by0)).max(0.0);
    let inter = ix * iy;
    let uni = (ax1 - ax0) * (ay1 - ay0) + (bx1 - bx0) * (by1 - by0) - inter;
    if uni > 0.0 {
        inter / uni
    } else {
        0.0
    }
}

/// Hold out the last 20 % of each vehicle's observed frames, extrapolate their PCA
/// coefficients by AR from the rest and compare the composited appearance with the
/// PCA reconstruction from the true coefficients. Returns the PSNR in dB.
pub fn extrapolation_psnr(scene: &Scene, params: &AnalyzeParams) -> Result<f64, TrafficError> {
    let bg = scene.background()?;
    let (mut se, mut n) = (0.0, 0usize);
    for m in &scene.vehicles {
        let k = m.k();
        let obs: Vec<usize> = (0..m.frames()).filter(|i| m.observed[*i]).collect();
        let cut = obs.len() * 4 / 5;
        if cut < 8 || k == 0 {
            continue;
        }
        let held: Vec<usize> = obs[cut..].to_vec();
        let mut model = m.clone();
        for comp in 0..k {
            let series: Vec<Option<f64>> = (0..m.frames())
                .map(|i| {
                    (m.observed[i] && !held.contains(&i)).then(|| m.coeffs[i * k + comp] as f64)
                })
                .collect();
            let filled =
                vsynth_traffic::ar::fill_gaps(&series, params.ar_max_order, params.ar_slack);
            for &i in &held {
                model.coeffs[i * k + comp] = filled[i] as f32;
            }
        }
        let dt = m.decode()?;
        let de = model.decode()?;
        for &i in &held {
            let t = (m.first_frame + i as i64) as f64;
            let a = dt.appearance_at(t);
            let b = de.appearance_at(t);
            let map = WindowMap {
                window: a.window,
                w: m.sprite_width,
                h: m.sprite_height,
            };
            se += composite_se(&a, &b, &sample_window(&bg, &map));
            n += 3 * m.sprite_width * m.sprite_height;
        }
    }
    Ok(psnr(se / n.max(1) as f64))
}

/// Render `frames` frames with `vehicles` instances spread along every lane, all driving at
/// speed `factor`; returns frames per second and the vehicles visible in the middle frame.
/// (Slow vehicles reuse cached reconstructions; at factor ≥ 1 every frame needs new ones.)
pub fn render_speed(
    scene: &Scene,
    vehicles: usize,
    frames: u64,
    factor: f64,
) -> Result<(f64, usize), TrafficError> {
    let lanes = scene.road.lanes.max(1);
    let per_lane = vehicles.div_ceil(lanes);
    let mut instances = Vec::new();
    for i in 0..vehicles {
        let lane = i % lanes;
        let models: Vec<&vsynth_traffic::model::VehicleModel> =
            scene.vehicles.iter().filter(|m| m.lane == lane).collect();
        let m = match models.get(i / lanes % models.len().max(1)) {
            Some(m) => m,
            None => &scene.vehicles[i % scene.vehicles.len()],
        };
        instances.push(VehicleInstance {
            vehicle: m.id.clone(),
            entry_s: 0.0,
            profile: SpeedProfile::constant(factor),
            // Spread along the visible part of each lane (the models start just below the bridge).
            start_fraction: 0.05 + ((i / lanes) as f64 + 0.5) / per_lane as f64 * 0.65,
        });
    }
    let fps = scene.fps;
    let sc = Scenario {
        duration_s: frames as f64 / fps,
        fps,
        instances,
        seed: 1,
        allow_overlap: true,
    };
    let mut visible = 0usize;
    let t0 = Instant::now();
    let s = synthesize(
        scene,
        &sc,
        &SynthParams::default(),
        &NoProgress,
        |f, _, t| {
            if f == frames / 2 {
                visible = t.objects.iter().filter(|o| o.bbox.is_some()).count();
            }
            Ok(())
        },
    )?;
    Ok((s.frames as f64 / t0.elapsed().as_secs_f64(), visible))
}

/// All traffic metrics; `quick` uses small sizes for CI. With the environment variable
/// `VSYNTH_BENCH_LONG` set, the long analysis ([`long_analysis_metrics`]) is added.
pub fn bench_metrics(quick: bool) -> Result<BTreeMap<String, f64>, TrafficError> {
    let mut m = bench_metrics_with(quick, 3)?;
    m.extend(proposal_metrics(quick)?);
    m.extend(super::checks_bench::input_check_metrics(quick)?);
    if std::env::var_os("VSYNTH_BENCH_LONG").is_some() {
        m.extend(long_analysis_metrics(quick)?);
    }
    Ok(m)
}

/// Proposals of `source` that a (lenient) analysis of all of them does not take as
/// given (skipped, or moved to the keyframe fallback path), and the proposal count.
fn refused_by_analyze(
    source: &mut dyn FrameSource,
    params: &ProposeParams,
) -> Result<(usize, usize), TrafficError> {
    let props = propose(source, params, &NoProgress)?;
    if props.is_empty() {
        return Ok((0, 0));
    }
    let vehicles: Vec<_> = props.iter().map(|p| p.annotation.clone()).collect();
    let scene = analyze(source, &vehicles, &AnalyzeParams::default(), &NoProgress)?;
    let fine = scene
        .vehicles
        .iter()
        .filter(|v| !v.trajectory.is_fallback())
        .count();
    Ok((vehicles.len() - fine, vehicles.len()))
}

/// The shared real clip `traffic_overpass.avi` (`../shared/data` next to the repository,
/// else `/work/shared/data`), when present.
fn shared_overpass_clip() -> Option<std::path::PathBuf> {
    let rel = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/video/traffic_overpass.avi");
    [
        rel,
        std::path::PathBuf::from("/work/shared/data/video/traffic_overpass.avi"),
    ]
    .into_iter()
    .find(|p| p.exists())
}

/// Issue #16's walkthrough, propose → analyze every proposal: `proposals_refused_by_analyze`
/// (goal 0) over procedural scenes and, when present, the shared real clip (its part also
/// as `..._real`; absent: a notice on stderr and no `_real` metrics).
pub fn proposal_metrics(quick: bool) -> Result<BTreeMap<String, f64>, TrafficError> {
    let mut out = BTreeMap::new();
    let scenes: &[(usize, usize, u64)] = if quick {
        &[(3, 110, 3), (4, 150, 11)]
    } else {
        &[(3, 110, 3), (5, 200, 7), (4, 150, 11), (6, 240, 19)]
    };
    let params = ProposeParams {
        min_area: 30,
        ..ProposeParams::default()
    };
    let (mut refused, mut total) = (0, 0);
    for &(n, frames, seed) in scenes {
        let clip = procedural_clip(240, 180, n, frames, seed);
        let mut src = clip.source(25.0)?;
        let (r, t) = refused_by_analyze(&mut src, &params)?;
        refused += r;
        total += t;
    }
    out.insert(
        "proposals_refused_by_analyze_procedural".into(),
        refused as f64,
    );
    out.insert("proposals_procedural".into(), total as f64);
    match shared_overpass_clip() {
        Some(path) => {
            let cache = std::env::temp_dir().join(format!("vsynth_bench_{}", std::process::id()));
            std::fs::create_dir_all(&cache).map_err(vsynth_core::CoreError::from)?;
            let opened = vsynth_core::video::open(
                &path,
                &vsynth_core::video::MediaLimits::default(),
                &cache,
            );
            match opened {
                Ok(mut src) => {
                    let (r, t) = refused_by_analyze(src.as_mut(), &ProposeParams::default())?;
                    out.insert("proposals_refused_by_analyze_real".into(), r as f64);
                    out.insert("proposals_real".into(), t as f64);
                    refused += r;
                }
                Err(e) => eprintln!("notice: cannot decode {} ({e}); no _real metrics", path.display()),
            }
            let _ = std::fs::remove_dir_all(&cache);
        }
        None => eprintln!("notice: shared/data/video/traffic_overpass.avi not found; proposals_refused_by_analyze covers the procedural scenes only"),
    }
    out.insert("proposals_refused_by_analyze".into(), refused as f64);
    Ok(out)
}

/// Peak resident set size of this process (Linux `VmHWM`), in MB.
pub fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb / 1024.0)
}

/// The long-footage analysis goal of issue #3: 10 minutes of 1920×1080 at 25 fps with 5
/// vehicles (`quick`: 40 s of 320×180), generated frame by frame and streamed through
/// [`analyze`]: the background median over 100 frames spread over the clip, the occlusion
/// map over every frame, then the vehicles' spans. Reports the wall time (generation
/// included, and separately), frames, vehicles, quality and the process' peak RSS
/// (meaningful when nothing bigger ran before in the same process).
pub fn long_analysis_metrics(quick: bool) -> Result<BTreeMap<String, f64>, TrafficError> {
    let (w, h, secs) = if quick {
        (320, 180, 40.0)
    } else {
        (1920, 1080, 600.0)
    };
    let mut clip = LongClip::new(w, h, 25.0, secs, 5, 6.0, 21);
    let ann = clip.annotations.clone();
    let frames = clip.info().frame_count;
    let params = AnalyzeParams {
        background: MedianParams {
            step: (frames / 100).max(1),
            max_frames: Some(100),
            ..MedianParams::default()
        },
        ..AnalyzeParams::default()
    };
    let t0 = Instant::now();
    let scene = analyze(&mut clip, &ann, &params, &NoProgress)?;
    let total = t0.elapsed().as_secs_f64();
    let mut out = BTreeMap::new();
    out.insert("long_analysis_s".into(), total);
    out.insert("long_analysis_generate_s".into(), clip.generate_seconds);
    out.insert("long_analysis_frames".into(), frames as f64);
    out.insert(
        "long_analysis_frames_generated".into(),
        clip.generated as f64,
    );
    out.insert("long_analysis_width".into(), w as f64);
    out.insert("long_analysis_height".into(), h as f64);
    out.insert("long_analysis_vehicles".into(), scene.vehicles.len() as f64);
    out.insert(
        "long_analysis_recon_psnr_db".into(),
        scene.stats.mean_recon_psnr_db,
    );
    out.insert(
        "long_analysis_compression_ratio".into(),
        scene.stats.compression_ratio,
    );
    if let Some(mb) = peak_rss_mb() {
        out.insert("long_analysis_peak_rss_mb".into(), mb);
    }
    Ok(out)
}

/// [`bench_metrics`] with `keyframes` annotated keyframes per vehicle.
pub fn bench_metrics_with(
    quick: bool,
    keyframes: usize,
) -> Result<BTreeMap<String, f64>, TrafficError> {
    bench_metrics_params(quick, keyframes, &AnalyzeParams::default())
}

/// [`bench_metrics_with`] with the given analysis settings.
pub fn bench_metrics_params(
    quick: bool,
    keyframes: usize,
    params: &AnalyzeParams,
) -> Result<BTreeMap<String, f64>, TrafficError> {
    let mut out = BTreeMap::new();
    let (w, h, n, frames) = if quick {
        (240, 180, 3, 110)
    } else {
        (320, 240, 5, 200)
    };
    let clip = procedural_clip_with_keyframes(w, h, n, frames, 7, keyframes);
    let params = params.clone();
    let mut src = clip.source(25.0)?;
    let t0 = Instant::now();
    let scene = analyze_with_background(
        &mut src,
        clip.scene.background(),
        None,
        &clip.annotations,
        &params,
        &NoProgress,
    )?;
    out.insert(
        "analyze_s_per_vehicle".into(),
        t0.elapsed().as_secs_f64() / scene.vehicles.len().max(1) as f64,
    );
    out.insert("recon_psnr_db".into(), scene.stats.mean_recon_psnr_db);
    out.insert("compression_ratio".into(), scene.stats.compression_ratio);
    out.insert("vehicles_analysed".into(), scene.vehicles.len() as f64);
    out.insert(
        "extrapolation_psnr_db".into(),
        extrapolation_psnr(&scene, &params)?,
    );

    // Resynthesis of `sudden_stop` against the directly rendered truth.
    let pp = PresetParams {
        duration_s: if quick { 4.0 } else { 8.0 },
        fps: Some(25.0),
        seed: 3,
        density: 1.0,
    };
    let sc = preset(&scene, "sudden_stop", &pp)?;
    let (mut se, mut cnt) = (0.0f64, 0usize);
    let (mut se_o, mut cnt_o) = (0.0f64, 0usize);
    let (mut iou_sum, mut iou_n) = (0.0, 0usize);
    let (mut stopped_frames, mut max_queue) = (0usize, 0usize);
    synthesize(
        &scene,
        &sc,
        &SynthParams::default(),
        &NoProgress,
        |_, frame, truth| {
            let (direct, boxes) = direct_truth(&clip, &scene, truth);
            for o in &truth.objects {
                if o.stopped {
                    stopped_frames += 1;
                }
                let Some(Some(tb)) = boxes.get(&o.track_id) else {
                    continue;
                };
                if o.track_id == truth.objects[0].track_id && truth.frame % 10 == 0 {
                    if let Some(d) = std::env::var_os("VSYNTH_TRAFFIC_DUMP") {
                        let d = std::path::PathBuf::from(d);
                        let _ = frame.save(d.join(format!("synth_{:03}.png", truth.frame)));
                        let _ = direct.save(d.join(format!("direct_{:03}.png", truth.frame)));
                    }
                }
                let observed = scene.vehicle_index(&o.vehicle).is_some_and(|vi| {
                    let m = &scene.vehicles[vi];
                    let i = (o.model_time.round() as i64 - m.first_frame)
                        .clamp(0, m.frames() as i64 - 1) as usize;
                    m.observed[i]
                });
                if let Some(b) = o.bbox {
                    iou_sum += iou(b, *tb);
                    iou_n += 1;
                }
                // Vehicle region: the true visible box grown by 2 pixels.
                let (x0, y0) = (tb[0].saturating_sub(2), tb[1].saturating_sub(2));
                let (x1, y1) = ((tb[2] + 2).min(w - 1), (tb[3] + 2).min(h - 1));
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        let (a, b) = (frame.get_pixel(x, y), direct.get_pixel(x, y));
                        for c in 0..3 {
                            let d = (a[c] as f64 - b[c] as f64) / 255.0;
                            se += d * d;
                            if observed {
                                se_o += d * d;
                            }
                        }
                        cnt += 3;
                        if observed {
                            cnt_o += 3;
                        }
                    }
                }
            }
            max_queue = max_queue.max(truth.queue_length.iter().copied().max().unwrap_or(0));
            Ok(())
        },
    )?;
    out.insert("resynth_psnr_db".into(), psnr(se / cnt.max(1) as f64));
    out.insert(
        "resynth_psnr_observed_frames_db".into(),
        psnr(se_o / cnt_o.max(1) as f64),
    );
    out.insert("gt_box_iou".into(), iou_sum / iou_n.max(1) as f64);
    out.insert(
        "sudden_stop_stopped_vehicle_frames".into(),
        stopped_frames as f64,
    );
    out.insert("sudden_stop_max_queue".into(), max_queue as f64);

    // Rendering speed.
    let (rw, rh, rv, rf) = if quick {
        (640, 360, 10, 30)
    } else {
        (1280, 720, 20, 120)
    };
    let big = procedural_clip(rw, rh, 4, if quick { 90 } else { 120 }, 11);
    let mut bsrc = big.source(25.0)?;
    let bscene = analyze_with_background(
        &mut bsrc,
        big.scene.background(),
        None,
        &big.annotations,
        &params,
        &NoProgress,
    )?;
    let (fps, visible) = render_speed(&bscene, rv, rf, 0.15)?;
    let (fps_full, _) = render_speed(&bscene, rv, rf.min(40), 1.0)?;
    let key = if quick {
        "render_fps_360p_10_vehicles"
    } else {
        "render_fps_720p_20_vehicles"
    };
    out.insert(key.into(), fps);
    out.insert(format!("{key}_at_full_speed"), fps_full);
    out.insert("render_vehicles_visible".into(), visible as f64);
    out.insert("render_threads".into(), rayon::current_num_threads() as f64);
    Ok(out)
}
