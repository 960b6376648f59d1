//! Quick timing of `estimate_homography` on the scene of `vsynth bench peers`
//! (1 000 shuffled matches in 640×480, 40 % outliers, σ = 0.5 px noise on
//! the inliers): median of 201 runs with and without refinement, and the
//! RMS grid error against the truth. Single thread (the estimator is serial).
//!
//! `cargo run --release -p vsynth-core --example homography_bench`
//! (`LM_TOL=1e-12` overrides the refinement's stopping tolerances,
//! `LM_ROUNDS=n` its rounds).

use std::time::Instant;

use nalgebra::Matrix3;
use vsynth_core::homography::{
    apply, estimate_homography, Correspondence, HomographyParams, SplitMix64,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let h = Matrix3::new(1.04, 0.05, 18.0, -0.03, 0.97, -11.0, 8e-5, -6e-5, 1.0);
    let mut rng = SplitMix64::new(20);
    let gauss = |rng: &mut SplitMix64| {
        let u = rng.unit().max(1e-300);
        let v = rng.unit();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    };
    let mut corr: Vec<Correspondence> = (0..1000)
        .map(|i| {
            let s = [rng.unit() * 640.0, rng.unit() * 480.0];
            let dst = if i < 600 {
                let d = apply(&h, s);
                [d[0] + 0.5 * gauss(&mut rng), d[1] + 0.5 * gauss(&mut rng)]
            } else {
                [rng.unit() * 640.0, rng.unit() * 480.0]
            };
            Correspondence { src: s, dst }
        })
        .collect();
    for i in (1..corr.len()).rev() {
        let j = rng.below(i + 1);
        corr.swap(i, j);
    }
    let tol: f64 = std::env::var("LM_TOL")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0);
    let rounds: usize = std::env::var("LM_ROUNDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(4);
    for refine in [false, true] {
        let mut params = HomographyParams {
            refine,
            max_rounds: rounds,
            ..HomographyParams::default()
        };
        if tol > 0.0 {
            params.lm.cost_tolerance = tol;
            params.lm.step_tolerance = tol;
        }
        let mut times = Vec::new();
        let mut fit = None;
        for _ in 0..201 {
            let t = Instant::now();
            fit = Some(estimate_homography(&corr, &params)?);
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        times.sort_by(f64::total_cmp);
        let fit = fit.ok_or("no run")?;
        let mut e = 0.0;
        for i in 0..11 {
            for j in 0..11 {
                let p = [64.0 * i as f64, 48.0 * j as f64];
                let (a, b) = (apply(&fit.h, p), apply(&h, p));
                e += (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
            }
        }
        println!(
            "refine={refine}: {:.3} ms (median of 201), grid error {:.4} px, {} inliers, {} RANSAC iterations",
            times[100],
            (e / 121.0).sqrt(),
            fit.inlier_count,
            fit.ransac_iterations
        );
    }
    Ok(())
}
