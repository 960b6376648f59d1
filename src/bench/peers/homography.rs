//! Pair `homography` (thesis §4.3.2.1): 1 000 matches with 40 % outliers;
//! `vsynth_core::homography::estimate_homography` (RANSAC + LM refinement)
//! against OpenCV's `findHomography` with RANSAC and USAC_MAGSAC. Quality:
//! RMS grid error against the true homography (`homography_grid_err_px`,
//! `homography_peer_grid_err_px` for the better peer method).

use nalgebra::Matrix3;
use vsynth_core::homography::{
    apply, estimate_homography, Correspondence, HomographyParams, SplitMix64,
};

use super::{
    f64_bytes, grid_error, in_pool, matrix_from_json, scratch, skipped, speed_metrics, time_ms,
    write_raw, BenchError, Metrics, Peer, PeerOutcome, THREADS,
};

const W: f64 = 640.0;
const H: f64 = 480.0;
/// Grid points per side of the quality figure.
const GRID: usize = 11;

/// Standard normal by Box–Muller.
fn gauss(rng: &mut SplitMix64) -> f64 {
    let u = rng.unit().max(1e-300);
    let v = rng.unit();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// The scene: `n` matches of which `outlier_frac` are random, the inliers
/// with Gaussian noise of `sigma` px on the destination.
pub fn scene(
    h: &Matrix3<f64>,
    n: usize,
    outlier_frac: f64,
    sigma: f64,
    seed: u64,
) -> Vec<Correspondence> {
    let mut rng = SplitMix64::new(seed);
    let outliers = (n as f64 * outlier_frac).round() as usize;
    let mut v: Vec<Correspondence> = (0..n)
        .map(|i| {
            let s = [rng.unit() * W, rng.unit() * H];
            let dst = if i < n - outliers {
                let d = apply(h, s);
                [
                    d[0] + sigma * gauss(&mut rng),
                    d[1] + sigma * gauss(&mut rng),
                ]
            } else {
                [rng.unit() * W, rng.unit() * H]
            };
            Correspondence { src: s, dst }
        })
        .collect();
    // Matches come unordered: shuffle (Fisher–Yates).
    for i in (1..n).rev() {
        v.swap(i, rng.below(i + 1));
    }
    v
}

pub fn truth() -> Matrix3<f64> {
    Matrix3::new(1.04, 0.05, 18.0, -0.03, 0.97, -11.0, 8e-5, -6e-5, 1.0)
}

pub fn run(peer: &Peer, quick: bool) -> Result<Metrics, BenchError> {
    let reps = if quick { 5 } else { 21 };
    let h_true = truth();
    let corr = scene(&h_true, 1000, 0.4, 0.5, 20);
    let params = HomographyParams::default();
    let mut vs = [0.0; 2];
    let mut fit = None;
    for (i, &t) in THREADS.iter().enumerate() {
        let (times, f) = in_pool(t, || time_ms(reps, || estimate_homography(&corr, &params)))?;
        vs[i] = super::median_of(&times);
        fit = Some(f?);
    }
    let fit = fit.ok_or("no homography run")?;
    let mut m = Metrics::from([
        (
            "homography_grid_err_px".to_string(),
            grid_error(&fit.h, &h_true, W, H, GRID),
        ),
        ("homography_inliers".into(), fit.inlier_count as f64),
        (
            "homography_ransac_iterations".into(),
            fit.ransac_iterations as f64,
        ),
    ]);
    let dir = scratch("homography")?;
    let src: Vec<f64> = corr.iter().flat_map(|c| c.src).collect();
    let dst: Vec<f64> = corr.iter().flat_map(|c| c.dst).collect();
    // OpenCV's threshold is one-directional; ours is the symmetric squared error.
    let threshold_px = (params.ransac.threshold / 2.0).sqrt();
    let req = serde_json::json!({
        "pair": "homography",
        "reps": reps,
        "threads": THREADS,
        "inputs": {
            "src": write_raw(dir.path(), "src.f64", "f8", &[corr.len(), 2], &f64_bytes(&src))?,
            "dst": write_raw(dir.path(), "dst.f64", "f8", &[corr.len(), 2], &f64_bytes(&dst))?,
        },
        "params": {
            "threshold_px": threshold_px,
            "max_iterations": params.ransac.max_iterations,
            "confidence": params.ransac.confidence,
        },
    });
    let reply = match peer.call(dir.path(), &req)? {
        PeerOutcome::Missing(why) => {
            m.extend(skipped("homography", &why, vs));
            return Ok(m);
        }
        PeerOutcome::Ran(r) => r,
    };
    let mut best: Option<([f64; 2], f64)> = None;
    for method in ["ransac", "magsac"] {
        let t = [reply.median_ms(method, 1)?, reply.median_ms(method, 2)?];
        let err = matrix_from_json(&reply.output(method)?["h"])
            .map_or(f64::INFINITY, |h| grid_error(&h, &h_true, W, H, GRID));
        m.insert(format!("homography_peer_{method}_ms_1t"), t[0]);
        m.insert(format!("homography_peer_{method}_ms"), t[1]);
        m.insert(format!("homography_peer_{method}_grid_err_px"), err);
        if best.is_none_or(|(b, _)| t[1] < b[1]) {
            best = Some((t, err));
        }
    }
    // The faster OpenCV method is the peer of the speed figures.
    let (peer_ms, peer_err) = best.ok_or("no peer method")?;
    m.insert("homography_peer_grid_err_px".into(), peer_err);
    m.extend(speed_metrics("homography", vs, peer_ms));
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scene_has_the_requested_outliers_and_exact_inliers_without_noise() {
        let h = truth();
        let c = scene(&h, 1000, 0.4, 0.0, 1);
        assert_eq!(c.len(), 1000);
        let off = c
            .iter()
            .filter(|c| {
                let d = apply(&h, c.src);
                (d[0] - c.dst[0]).hypot(d[1] - c.dst[1]) > 1e-9
            })
            .count();
        assert!((395..=400).contains(&off), "{off}");
        // Shuffled: outliers are spread over the list, not all at its end.
        let late = c[500..]
            .iter()
            .filter(|c| {
                let d = apply(&h, c.src);
                (d[0] - c.dst[0]).hypot(d[1] - c.dst[1]) > 1e-9
            })
            .count();
        assert!(late > 100 && late < 300, "{late}");
    }
}
