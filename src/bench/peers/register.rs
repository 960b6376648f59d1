//! Pair `register` (thesis §4.3.2): the `panorama.register` pipeline
//! (`vsynth_panorama::register::register_frames`, default parameters) on
//! every frame of a pan over real footage against OpenCV's `Stitcher`
//! (PANORAMA mode) on its first 12 and 30 frames. The shared sample data
//! holds no panning clip, so the pan is simulated over the static-camera
//! `pedestrians_vtest.avi` (real pixels, real moving people): 480×360 crops
//! along a known pan/zoom path that goes out and comes back to its start,
//! so the crop homographies are the truth and the last frame measures the
//! loop's drift. Figures are seconds per frame; `register_speedup_per_frame`
//! compares with the Stitcher's cheapest per-frame figure (12 frames).

use std::io::Write;

use nalgebra::Matrix3;
use vsynth_core::homography::apply;
use vsynth_core::video::{self, MediaLimits};
use vsynth_core::{Frame, NoProgress};
use vsynth_panorama::register::{register_frames, RegisterParams};

use super::{
    grid_error, in_pool, scratch, time_ms, BenchError, Metrics, Peer, PeerOutcome, THREADS,
};

const CROP_W: u32 = 480;
const CROP_H: u32 = 360;

/// Crop `i` of `n` → source pixels: out along the path and back, closing
/// the loop at the last frame.
pub fn crop_transform(i: usize, n: usize) -> Matrix3<f64> {
    let t = i as f64 / (n.max(2) - 1) as f64;
    let out_and_back = 1.0 - (2.0 * t - 1.0).abs();
    let z = 1.0 + 0.12 * out_and_back;
    let ox = 20.0 + 170.0 * out_and_back;
    let oy = 60.0 + 40.0 * (std::f64::consts::TAU * t).sin();
    Matrix3::new(z, 0.0, ox, 0.0, z, oy, 0.0, 0.0, 1.0)
}

/// Frame `i` → frame 0 (the registration's reference), exactly.
pub fn truth(i: usize, n: usize) -> Matrix3<f64> {
    crop_transform(0, n)
        .try_inverse()
        .unwrap_or_else(Matrix3::identity)
        * crop_transform(i, n)
}

/// The crops of the first `n` frames of the pedestrians video; `None` when
/// the file or ffmpeg is missing.
fn pan(n: usize) -> Result<Option<Vec<Frame>>, BenchError> {
    let Some(path) = vsynth_bench::panorama::register_bench::find_pedestrians_video() else {
        return Ok(None);
    };
    let limits = MediaLimits::default();
    if !video::ffmpeg_available(&limits) {
        return Ok(None);
    }
    let cache = std::env::temp_dir().join("vsynth-peers-register-cache");
    let mut src = video::open(&path, &limits, &cache)?;
    let count = (src.info().frame_count as usize).min(n);
    let mut crops = Vec::with_capacity(count);
    for i in 0..count {
        let f = src.frame(i as u64)?;
        let a = crop_transform(i, count);
        let planes = vsynth_core::imgproc::planes_from_rgb(&f);
        crops.push(Frame::from_fn(CROP_W, CROP_H, |x, y| {
            let s = apply(&a, [x as f64, y as f64]);
            image::Rgb([0, 1, 2].map(|c| {
                (planes[c].sample(s[0] as f32, s[1] as f32) * 255.0)
                    .round()
                    .clamp(0.0, 255.0) as u8
            }))
        }));
    }
    Ok(Some(crops))
}

pub fn run(peer: &Peer, quick: bool) -> Result<Metrics, BenchError> {
    let (n, reps) = if quick { (24usize, 1usize) } else { (60, 3) };
    let Some(crops) = pan(n)? else {
        eprintln!(
            "notice: peers/register: pedestrians_vtest.avi or ffmpeg not found; pair skipped"
        );
        return Ok(Metrics::from([("register_skipped".to_string(), 1.0)]));
    };
    let n = crops.len();
    let params = RegisterParams::default();
    let mut per_frame = [0.0; 2];
    let mut reg = None;
    for (i, &t) in THREADS.iter().enumerate() {
        let (times, r) = in_pool(t, || {
            time_ms(reps, || register_frames(&crops, &params, &NoProgress))
        })?;
        per_frame[i] = super::median_of(&times) / 1e3 / n as f64;
        reg = Some(r?);
    }
    let reg = reg.ok_or("no registration run")?;
    let (w, h) = (CROP_W as f64, CROP_H as f64);
    let err_of = |hs: &[Option<Matrix3<f64>>], i: usize| {
        hs[i].map_or(f64::INFINITY, |e| grid_error(&e, &truth(i, n), w, h, 11))
    };
    let mean_err = (0..n).map(|i| err_of(&reg.homographies, i)).sum::<f64>() / n as f64;
    let mut m = Metrics::from([
        ("register_frames".to_string(), n as f64),
        ("register_vsynth_s_per_frame_1t".into(), per_frame[0]),
        ("register_vsynth_s_per_frame".into(), per_frame[1]),
        ("register_grid_err_px".into(), mean_err),
        // The loop closes at the last frame: its error is the drift.
        (
            "register_loop_drift_px".into(),
            err_of(&reg.homographies, n - 1),
        ),
        (
            "register_loop_drift_px_sequential".into(),
            err_of(&reg.sequential_homographies, n - 1),
        ),
        ("register_unlinked".into(), reg.unlinked.len() as f64),
    ]);
    let dir = scratch("register")?;
    let path = dir.path().join("frames.u8");
    {
        // OpenCV wants BGR.
        let mut f = std::io::BufWriter::new(std::fs::File::create(&path)?);
        for c in &crops {
            for p in c.pixels() {
                f.write_all(&[p[2], p[1], p[0]])?;
            }
        }
        f.flush()?;
    }
    let runs = if quick {
        serde_json::json!([{"frames": 12, "reps": 1, "threads": THREADS}])
    } else {
        serde_json::json!([
            {"frames": 12, "reps": 3, "threads": THREADS},
            {"frames": 30, "reps": 1, "threads": [2]},
        ])
    };
    let req = serde_json::json!({
        "pair": "register",
        "reps": 1,
        "threads": THREADS,
        "inputs": {"frames": {"path": path, "dtype": "u1", "shape": [n, CROP_H, CROP_W, 3]}},
        "params": {"runs": runs},
    });
    let reply = match peer.call(dir.path(), &req)? {
        PeerOutcome::Missing(why) => {
            eprintln!("notice: peers/register: peer unavailable ({why}); pair skipped");
            m.insert("register_skipped".into(), 1.0);
            return Ok(m);
        }
        PeerOutcome::Ran(r) => r,
    };
    for k in [12usize, 30] {
        let name = format!("stitcher_{k}");
        let Ok(out) = reply.output(&name) else {
            continue;
        };
        let frames = out["frames"].as_f64().unwrap_or(k as f64);
        m.insert(
            format!("register_peer_status_{k}"),
            out["status"].as_f64().unwrap_or(-1.0),
        );
        for (t, suffix) in [(1usize, "_1t"), (2, "")] {
            if let Ok(ms) = reply.median_ms(&name, t) {
                m.insert(
                    format!("register_peer_s_per_frame_{k}{suffix}"),
                    ms / 1e3 / frames,
                );
            }
        }
    }
    for suffix in ["_1t", ""] {
        let ours = m[&format!("register_vsynth_s_per_frame{suffix}")];
        if let Some(theirs) = m
            .get(&format!("register_peer_s_per_frame_12{suffix}"))
            .copied()
        {
            m.insert(format!("register_peer_s_per_frame{suffix}"), theirs);
            m.insert(format!("register_speedup_per_frame{suffix}"), theirs / ours);
        }
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pan_path_closes_its_loop_and_moves_in_between() {
        let n = 60;
        assert!((truth(n - 1, n) - Matrix3::identity()).norm() < 1e-12);
        assert!((truth(0, n) - Matrix3::identity()).norm() < 1e-12);
        let mid = truth(n / 2, n);
        assert!(grid_error(&mid, &Matrix3::identity(), 480.0, 360.0, 11) > 100.0);
        // Every crop stays inside the 768×576 source.
        for i in 0..n {
            let a = crop_transform(i, n);
            for p in [[0.0, 0.0], [480.0, 360.0]] {
                let q = apply(&a, p);
                assert!(
                    q[0] >= 0.0 && q[0] <= 767.0 && q[1] >= 0.0 && q[1] <= 575.0,
                    "{q:?}"
                );
            }
        }
    }
}
