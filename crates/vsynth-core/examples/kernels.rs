//! Timing of the two kernels compared with OpenCV in `vsynth bench peers`:
//! pyramidal Lucas–Kanade (500 points on 720p, 21×21 window, 4 levels, no
//! forward–backward check; pyramids of both images included) and the Poisson
//! solve of a seamless clone on a 1 MP rectangle (3 channels, tolerance 1e-4).
//! Inputs are generated analytically, so the true flow is known exactly.
//!
//! `cargo run --release -p vsynth-core --example kernels [lk|poisson|all] [reps]`
//! (`KERNELS_MASK=ellipse` solves on an elliptical mask instead of the rectangle).

use std::time::Instant;

use vsynth_core::imgproc::Plane;
use vsynth_core::poisson::{integrate_image, PoissonParams};
use vsynth_core::track::{track_points, LkParams, LkPyramid};
use vsynth_core::NoProgress;

/// A smooth band-limited texture, exact at any sub-pixel position.
fn texture(x: f32, y: f32) -> f32 {
    let mut v = 0.5;
    let waves = [
        (0.071, 0.113, 0.0, 0.12),
        (-0.153, 0.092, 1.3, 0.09),
        (0.211, -0.187, 2.1, 0.07),
        (0.037, 0.029, 0.4, 0.1),
        (0.301, 0.257, 0.9, 0.04),
        (-0.083, -0.241, 2.7, 0.05),
    ];
    for (a, b, p, amp) in waves {
        v += amp * (a * x + b * y + p).sin();
    }
    v
}

/// CPU time of every thread of this process so far (ns, Linux schedstat),
/// which stays meaningful when the machine is shared.
fn cpu_ms() -> f64 {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return f64::NAN;
    };
    let ns: u64 = dir
        .filter_map(|e| e.ok())
        .filter_map(|e| std::fs::read_to_string(e.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .sum();
    ns as f64 / 1e6
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn lk(reps: usize) {
    let (w, h) = (1280usize, 720usize);
    // Known flow: a small rotation + translation about the centre.
    let flow = |x: f32, y: f32| {
        let (cx, cy) = (640.0, 360.0);
        let th = 0.01f32;
        let (dx, dy) = (x - cx, y - cy);
        let nx = cx + th.cos() * dx - th.sin() * dy + 3.3;
        let ny = cy + th.sin() * dx + th.cos() * dy - 2.6;
        [nx - x, ny - y]
    };
    let a = Plane::from_vec(
        w,
        h,
        (0..w * h)
            .map(|i| texture((i % w) as f32, (i / w) as f32))
            .collect(),
    )
    .expect("size");
    // b(x + u(x)) = a(x): for a rigid motion, b(q) = a(inverse(q)).
    let b = Plane::from_vec(
        w,
        h,
        (0..w * h)
            .map(|i| {
                let (qx, qy) = ((i % w) as f32 - 3.3 - 640.0, (i / w) as f32 + 2.6 - 360.0);
                let th = -0.01f32;
                let x = 640.0 + th.cos() * qx - th.sin() * qy;
                let y = 360.0 + th.sin() * qx + th.cos() * qy;
                texture(x, y)
            })
            .collect(),
    )
    .expect("size");
    let mut s = 12345u32;
    let mut rnd = || {
        s = s.wrapping_mul(1664525).wrapping_add(1013904223);
        (s >> 8) as f32 / (1u32 << 24) as f32
    };
    let pts: Vec<[f32; 2]> = (0..500)
        .map(|_| {
            [
                40.0 + rnd() * (w as f32 - 80.0),
                40.0 + rnd() * (h as f32 - 80.0),
            ]
        })
        .collect();
    let params = LkParams {
        window_radius: 10,
        levels: 4,
        forward_backward: false,
        ..LkParams::default()
    };
    let (mut tp, mut tt, mut cp, mut ct) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut epe = 0.0;
    for _ in 0..reps {
        let (a, b) = (a.clone(), b.clone());
        let (c0, t0) = (cpu_ms(), Instant::now());
        let pa = LkPyramid::new(a, params.levels);
        let pb = LkPyramid::new(b, params.levels);
        let (c1, t1) = (cpu_ms(), Instant::now());
        let res = track_points(&pa, &pb, &pts, None, &params).expect("track");
        let (c2, t2) = (cpu_ms(), Instant::now());
        cp.push(c1 - c0);
        ct.push(c2 - c1);
        tp.push((t1 - t0).as_secs_f64() * 1e3);
        tt.push((t2 - t1).as_secs_f64() * 1e3);
        let mut sum = 0.0;
        for (p, r) in pts.iter().zip(&res) {
            let f = flow(p[0], p[1]);
            sum += (((r.position[0] - p[0] - f[0]).powi(2) + (r.position[1] - p[1] - f[1]).powi(2))
                as f64)
                .sqrt();
        }
        epe = sum / pts.len() as f64;
    }
    let (mp, mt) = (median(tp), median(tt));
    let (cpm, ctm) = (median(cp), median(ct));
    println!(
        "lk: wall pyramids {mp:.2} ms + track {mt:.2} ms = {:.2} ms; CPU {cpm:.2} + {ctm:.2} = {:.2} ms; EPE {epe:.4} px ({} threads)",
        mp + mt,
        cpm + ctm,
        rayon::current_num_threads()
    );
}

fn poisson(reps: usize) {
    // A 1000×1000 region (plus its fixed one-pixel ring) of `src` cloned into `dst`.
    let (w, h) = (1002usize, 1002usize);
    let n = w * h;
    let ellipse = std::env::var("KERNELS_MASK").is_ok_and(|m| m == "ellipse");
    let inside: Vec<bool> = (0..n)
        .map(|i| {
            if !ellipse {
                return true;
            }
            let (x, y) = ((i % w) as f32 - 500.5, (i / w) as f32 - 500.5);
            (x / 500.0).powi(2) + (y / 420.0).powi(2) <= 1.0
        })
        .collect();
    let fixed: Vec<bool> = (0..n)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let border = x == 0 || y == 0 || x == w - 1 || y == h - 1;
            let edge = inside[i]
                && [(1isize, 0isize), (-1, 0), (0, 1), (0, -1)]
                    .iter()
                    .any(|(dx, dy)| {
                        let (qx, qy) = (x as isize + dx, y as isize + dy);
                        qx < 0
                            || qy < 0
                            || qx >= w as isize
                            || qy >= h as isize
                            || !inside[qy as usize * w + qx as usize]
                    });
            inside[i] && (border || edge)
        })
        .collect();
    let params = PoissonParams {
        tolerance: 1e-4,
        ..PoissonParams::default()
    };
    let (mut times, mut cpu) = (Vec::new(), Vec::new());
    let mut report = String::new();
    for _ in 0..reps {
        let (mut solve_ms, mut solve_cpu) = (0.0, 0.0);
        report.clear();
        for c in 0..3 {
            let src =
                |x: usize, y: usize| texture(x as f32 * (1.0 + c as f32 * 0.3), y as f32) * 255.0;
            let dst =
                |x: usize, y: usize| 60.0 + 40.0 * c as f32 + 0.05 * x as f32 + 0.03 * y as f32;
            let mut gx = vec![0f32; n];
            let mut gy = vec![0f32; n];
            let mut init = vec![0f32; n];
            for y in 0..h {
                for x in 0..w {
                    let i = y * w + x;
                    if x + 1 < w {
                        gx[i] = src(x + 1, y) - src(x, y);
                    }
                    if y + 1 < h {
                        gy[i] = src(x, y + 1) - src(x, y);
                    }
                    init[i] = dst(x, y);
                }
            }
            let (c0, t0) = (cpu_ms(), Instant::now());
            let sol = integrate_image(w, h, &gx, &gy, &init, &fixed, &inside, &params, &NoProgress)
                .expect("solve");
            solve_ms += t0.elapsed().as_secs_f64() * 1e3;
            solve_cpu += cpu_ms() - c0;
            report.push_str(&format!(
                " c{c}: {} it, rel {:.2e};",
                sol.iterations, sol.relative_residual
            ));
        }
        times.push(solve_ms);
        cpu.push(solve_cpu);
    }
    println!(
        "poisson ({}): wall {:.1} ms, CPU {:.1} ms for 3 channel solves;{report}",
        if ellipse { "ellipse" } else { "rectangle" },
        median(times),
        median(cpu)
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let which = args.first().map_or("all", |s| s.as_str()).to_string();
    let reps = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(5);
    if which == "lk" || which == "all" {
        lk(reps);
    }
    if which == "poisson" || which == "all" {
        poisson(reps);
    }
}
