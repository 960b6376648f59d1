//! Pair `lk` (thesis §4.3.2.1's tracking): 500 points on a 1280×720 image
//! pair related by a known sub-pixel similarity, tracked with a 21×21
//! window and 4 pyramid levels by `vsynth_core::track::track_points`
//! (pyramids included, no forward–backward check) and by OpenCV's
//! `calcOpticalFlowPyrLK` with the same window, levels and stopping rule.
//! Quality: mean end-point error of the points both sides call tracked
//! against the true motion (`lk_epe_px`, `lk_peer_epe_px`).

use rayon::prelude::*;
use vsynth_core::homography::SplitMix64;
use vsynth_core::imgproc::Plane;
use vsynth_core::track::{track_points, LkParams, LkPyramid};

use super::{
    f32_bytes, in_pool, scratch, skipped, speed_metrics, time_ms, write_raw, BenchError, Metrics,
    Peer, PeerOutcome, THREADS,
};

/// A smooth random texture: a sum of plane waves, defined at every real point.
pub struct Texture {
    waves: Vec<([f64; 2], f64, f64)>,
}

impl Texture {
    pub fn new(seed: u64, count: usize) -> Self {
        let mut rng = SplitMix64::new(seed);
        let waves = (0..count)
            .map(|_| {
                let wavelength = 7.0 + 45.0 * rng.unit();
                let angle = std::f64::consts::TAU * rng.unit();
                let k = std::f64::consts::TAU / wavelength;
                let amp = 0.45 / count as f64 * (0.5 + rng.unit());
                (
                    [k * angle.cos(), k * angle.sin()],
                    std::f64::consts::TAU * rng.unit(),
                    amp,
                )
            })
            .collect();
        Self { waves }
    }

    /// Intensity in 0..1.
    pub fn at(&self, x: f64, y: f64) -> f64 {
        let s: f64 = self
            .waves
            .iter()
            .map(|(k, phase, amp)| amp * (k[0] * x + k[1] * y + phase).sin())
            .sum();
        (0.5 + 1.6 * s).clamp(0.0, 1.0)
    }
}

/// The motion of the pair: `p ↦ c + s·R(θ)(p − c) + t`.
#[derive(Debug, Clone, Copy)]
pub struct Motion {
    pub center: [f64; 2],
    pub scale: f64,
    pub angle: f64,
    pub shift: [f64; 2],
}

impl Motion {
    pub fn forward(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.angle.sin_cos();
        let d = [p[0] - self.center[0], p[1] - self.center[1]];
        [
            self.center[0] + self.scale * (c * d[0] - s * d[1]) + self.shift[0],
            self.center[1] + self.scale * (s * d[0] + c * d[1]) + self.shift[1],
        ]
    }

    pub fn inverse(&self, q: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.angle.sin_cos();
        let d = [
            (q[0] - self.center[0] - self.shift[0]) / self.scale,
            (q[1] - self.center[1] - self.shift[1]) / self.scale,
        ];
        [
            self.center[0] + c * d[0] + s * d[1],
            self.center[1] - s * d[0] + c * d[1],
        ]
    }
}

/// 8-bit image of `tex` seen through `warp` (output pixel → texture point).
fn render(
    tex: &Texture,
    w: usize,
    h: usize,
    warp: impl Fn([f64; 2]) -> [f64; 2] + Sync,
) -> Vec<u8> {
    let mut img = vec![0u8; w * h];
    img.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, v) in row.iter_mut().enumerate() {
            let p = warp([x as f64, y as f64]);
            *v = (tex.at(p[0], p[1]) * 255.0).round() as u8;
        }
    });
    img
}

/// Mean end-point error over the points where `ok`, and their fraction.
pub fn epe(found: &[[f64; 2]], truth: &[[f64; 2]], ok: &[bool]) -> (f64, f64) {
    let (mut sum, mut k) = (0.0, 0usize);
    for ((f, t), &o) in found.iter().zip(truth).zip(ok) {
        if o {
            sum += (f[0] - t[0]).hypot(f[1] - t[1]);
            k += 1;
        }
    }
    let frac = k as f64 / found.len().max(1) as f64;
    (
        if k == 0 {
            f64::INFINITY
        } else {
            sum / k as f64
        },
        frac,
    )
}

pub fn run(peer: &Peer, quick: bool) -> Result<Metrics, BenchError> {
    let (w, h, n, reps) = (1280usize, 720usize, 500usize, if quick { 3 } else { 9 });
    let tex = Texture::new(11, 24);
    let motion = Motion {
        center: [w as f64 / 2.0, h as f64 / 2.0],
        scale: 1.012,
        angle: 0.6f64.to_radians(),
        shift: [6.37, -4.21],
    };
    let prev = render(&tex, w, h, |p| p);
    let next = render(&tex, w, h, |q| motion.inverse(q));
    let mut rng = SplitMix64::new(5);
    let margin = 40.0;
    let points: Vec<[f32; 2]> = (0..n)
        .map(|_| {
            [
                (margin + rng.unit() * (w as f64 - 2.0 * margin)) as f32,
                (margin + rng.unit() * (h as f64 - 2.0 * margin)) as f32,
            ]
        })
        .collect();
    let truth: Vec<[f64; 2]> = points
        .iter()
        .map(|p| motion.forward([p[0] as f64, p[1] as f64]))
        .collect();
    let params = LkParams {
        window_radius: 10,
        levels: 4,
        forward_backward: false,
        ..LkParams::default()
    };
    let plane =
        |img: &[u8]| Plane::from_vec(w, h, img.iter().map(|&v| f32::from(v) / 255.0).collect());
    let (p0, p1) = (plane(&prev)?, plane(&next)?);
    let mut vs = [0.0; 2];
    let mut track_ms = [0.0; 2];
    let mut tracked = None;
    for (i, &t) in THREADS.iter().enumerate() {
        let (all, tr) = in_pool(t, || {
            let mut track_only = Vec::new();
            let (all, tr) = time_ms(reps, || {
                let a = LkPyramid::new(p0.clone(), params.levels);
                let b = LkPyramid::new(p1.clone(), params.levels);
                let t0 = std::time::Instant::now();
                let r = track_points(&a, &b, &points, None, &params);
                track_only.push(t0.elapsed().as_secs_f64() * 1e3);
                r
            });
            (all, tr.map(|r| (r, super::median_of(&track_only))))
        })?;
        let (tr, t_ms) = tr?;
        vs[i] = super::median_of(&all);
        track_ms[i] = t_ms;
        tracked = Some(tr);
    }
    let tracked = tracked.ok_or("no tracking run")?;
    let ours: Vec<[f64; 2]> = tracked
        .iter()
        .map(|t| [t.position[0] as f64, t.position[1] as f64])
        .collect();
    let ours_ok: Vec<bool> = tracked.iter().map(|t| t.is_ok()).collect();
    let (e, frac) = epe(&ours, &truth, &ours_ok);
    let mut m = Metrics::from([
        ("lk_epe_px".to_string(), e),
        ("lk_tracked_frac".into(), frac),
        ("lk_vsynth_track_ms_1t".into(), track_ms[0]),
        ("lk_vsynth_track_ms".into(), track_ms[1]),
    ]);
    let dir = scratch("lk")?;
    let pts: Vec<f32> = points.iter().flatten().copied().collect();
    let req = serde_json::json!({
        "pair": "lk",
        "reps": reps,
        "threads": THREADS,
        "inputs": {
            "prev": write_raw(dir.path(), "prev.u8", "u1", &[h, w], &prev)?,
            "next": write_raw(dir.path(), "next.u8", "u1", &[h, w], &next)?,
            "points": write_raw(dir.path(), "points.f32", "f4", &[n, 2], &f32_bytes(&pts))?,
        },
        "params": {
            "window_radius": params.window_radius,
            "levels": params.levels,
            "max_iterations": params.max_iterations,
            "epsilon": params.epsilon,
        },
    });
    let reply = match peer.call(dir.path(), &req)? {
        PeerOutcome::Missing(why) => {
            m.extend(skipped("lk", &why, vs));
            return Ok(m);
        }
        PeerOutcome::Ran(r) => r,
    };
    let out = reply.output("pyrlk")?;
    let theirs: Vec<[f64; 2]> = serde_json::from_value(out["points"].clone())?;
    let status: Vec<u8> = serde_json::from_value(out["status"].clone())?;
    if theirs.len() != n || status.len() != n {
        return Err(format!("lk peer returned {} points for {n}", theirs.len()).into());
    }
    let theirs_ok: Vec<bool> = status.iter().map(|&s| s == 1).collect();
    let (pe, pfrac) = epe(&theirs, &truth, &theirs_ok);
    // On the points both sides keep: the same set for both figures.
    let both: Vec<bool> = ours_ok
        .iter()
        .zip(&theirs_ok)
        .map(|(a, b)| *a && *b)
        .collect();
    m.insert("lk_peer_epe_px".into(), pe);
    m.insert("lk_peer_tracked_frac".into(), pfrac);
    m.insert("lk_epe_px_common".into(), epe(&ours, &truth, &both).0);
    m.insert(
        "lk_peer_epe_px_common".into(),
        epe(&theirs, &truth, &both).0,
    );
    m.extend(speed_metrics(
        "lk",
        vs,
        [reply.median_ms("pyrlk", 1)?, reply.median_ms("pyrlk", 2)?],
    ));
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_motion_inverse_undoes_the_forward_map() {
        let m = Motion {
            center: [640.0, 360.0],
            scale: 1.012,
            angle: 0.01,
            shift: [6.37, -4.21],
        };
        let p = [100.5, 600.25];
        let q = m.inverse(m.forward(p));
        assert!(
            (q[0] - p[0]).abs() < 1e-9 && (q[1] - p[1]).abs() < 1e-9,
            "{q:?}"
        );
    }

    #[test]
    fn the_end_point_error_averages_only_tracked_points() {
        let truth = [[0.0, 0.0], [10.0, 10.0], [5.0, 5.0]];
        let found = [[3.0, 4.0], [10.0, 11.0], [500.0, 5.0]];
        let (e, f) = epe(&found, &truth, &[true, true, false]);
        assert!((e - 3.0).abs() < 1e-12, "{e}");
        assert!((f - 2.0 / 3.0).abs() < 1e-12);
        assert!(epe(&found, &truth, &[false; 3]).0.is_infinite());
    }
}
