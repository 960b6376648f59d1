//! Pair `poisson` (thesis §4.3.3, gradient-domain compositing): seamless
//! cloning of a 1 000 × 1 000 (1 MP) region, 3 channels, by
//! `vsynth_core::poisson::integrate_image` (guide = the source's forward
//! differences, Dirichlet = the destination on the region's border ring)
//! against OpenCV's `seamlessClone` with NORMAL_CLONE (given a copy of the
//! mask each call: OpenCV 5.1 writes into it). Quality: RMS difference in
//! 8-bit levels of each 8-bit result from the exact solution of that
//! discrete Poisson problem (`poisson_err`, `poisson_peer_err`), which is
//! computed here directly, in `f64`, by the discrete sine transform that
//! diagonalises the Dirichlet Laplacian of a rectangle.

use nalgebra::DMatrix;
use vsynth_core::poisson::{integrate_image, PoissonParams};
use vsynth_core::NoProgress;

use super::lk::Texture;
use super::{
    in_pool, scratch, skipped, speed_metrics, time_ms, write_raw, BenchError, Metrics, Peer,
    PeerOutcome, THREADS,
};

/// An RGB image as three planes of `f64` values in 0..255 (row-major).
struct Rgb {
    w: usize,
    h: usize,
    planes: [Vec<f64>; 3],
}

impl Rgb {
    fn textured(w: usize, h: usize, seed: u64) -> Self {
        let planes = [0u64, 1, 2].map(|c| {
            let t = Texture::new(seed * 7 + c, 12);
            let mut v = Vec::with_capacity(w * h);
            for y in 0..h {
                for x in 0..w {
                    v.push((t.at(x as f64, y as f64) * 255.0).round());
                }
            }
            v
        });
        Self { w, h, planes }
    }

    /// Interleaved 8-bit bytes (the channel order is irrelevant to the solve).
    fn bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.w * self.h * 3);
        for i in 0..self.w * self.h {
            for p in &self.planes {
                out.push(p[i].round().clamp(0.0, 255.0) as u8);
            }
        }
        out
    }
}

/// The wanted forward differences of the region `[x0, x0+w) × [y0, y0+h)` of `src`.
fn guide(src: &[f64], stride: usize, x0: usize, y0: usize, w: usize, h: usize) -> [Vec<f32>; 2] {
    let mut gx = vec![0f32; w * h];
    let mut gy = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let s = |dx: usize, dy: usize| src[(y0 + y + dy) * stride + x0 + x + dx];
            if x + 1 < w {
                gx[y * w + x] = (s(1, 0) - s(0, 0)) as f32;
            }
            if y + 1 < h {
                gy[y * w + x] = (s(0, 1) - s(0, 0)) as f32;
            }
        }
    }
    [gx, gy]
}

/// `S[i][j] = sin(π (i+1)(j+1) / (n+1))`, the DST-I matrix (`S·S = (n+1)/2 · I`).
fn dst_matrix(n: usize) -> DMatrix<f64> {
    DMatrix::from_fn(n, n, |i, j| {
        (std::f64::consts::PI * ((i + 1) * (j + 1)) as f64 / (n + 1) as f64).sin()
    })
}

/// The exact minimiser on a `w × h` grid of `Σ_edges (f(q) − f(p) − g(p→q))²`
/// with `f` fixed to `boundary` on the outer ring: the 5-point Dirichlet
/// Poisson equation solved by the DST (values at the ring are `boundary`'s).
pub fn exact_dirichlet(w: usize, h: usize, gx: &[f32], gy: &[f32], boundary: &[f64]) -> Vec<f64> {
    let (nx, ny) = (w - 2, h - 2);
    // Right-hand side at interior (x, y): divergence of the guide plus the
    // fixed neighbours.
    let mut f = DMatrix::<f64>::zeros(ny, nx);
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let i = y * w + x;
            let mut r = -(gx[i] as f64) + gx[i - 1] as f64 - gy[i] as f64 + gy[i - w] as f64;
            for (q, on_ring) in [
                (i - 1, x == 1),
                (i + 1, x == w - 2),
                (i - w, y == 1),
                (i + w, y == h - 2),
            ] {
                if on_ring {
                    r += boundary[q];
                }
            }
            f[(y - 1, x - 1)] = r;
        }
    }
    let (sx, sy) = (dst_matrix(nx), dst_matrix(ny));
    let mut hat = &sy * f * &sx;
    for j in 0..ny {
        for k in 0..nx {
            let lambda = 4.0
                - 2.0 * (std::f64::consts::PI * (j + 1) as f64 / (ny + 1) as f64).cos()
                - 2.0 * (std::f64::consts::PI * (k + 1) as f64 / (nx + 1) as f64).cos();
            hat[(j, k)] /= lambda;
        }
    }
    let u = (&sy * hat * &sx) * (4.0 / ((nx + 1) * (ny + 1)) as f64);
    let mut out = boundary.to_vec();
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            out[y * w + x] = u[(y - 1, x - 1)];
        }
    }
    out
}

/// RMS difference of 8-bit results from the exact solutions (clamped to
/// 0..255, as any 8-bit result is) over all channels.
fn rms_vs_exact(result: &[[f64; 3]], exact: &[Vec<f64>; 3]) -> f64 {
    let mut s = 0.0;
    for (i, px) in result.iter().enumerate() {
        for c in 0..3 {
            s += (px[c] - exact[c][i].clamp(0.0, 255.0)).powi(2);
        }
    }
    (s / (3 * result.len().max(1)) as f64).sqrt()
}

pub fn run(peer: &Peer, quick: bool) -> Result<Metrics, BenchError> {
    let (side, reps) = if quick { (256usize, 3usize) } else { (1000, 3) };
    let margin = 20usize;
    let src = Rgb::textured(side + 2 * margin, side + 2 * margin, 3);
    let dst = Rgb::textured(side + 280, side + 280, 4);
    // OpenCV puts the mask's bounding box centred on `center` (integer halves).
    let center = [dst.w / 2, dst.h / 2];
    let (dx0, dy0) = (center[0] - side / 2, center[1] - side / 2);
    let n = side * side;
    let guides: Vec<[Vec<f32>; 2]> = (0..3)
        .map(|c| guide(&src.planes[c], src.w, margin, margin, side, side))
        .collect();
    let initial: Vec<Vec<f64>> = (0..3)
        .map(|c| {
            let mut v = Vec::with_capacity(n);
            for y in 0..side {
                let row = (dy0 + y) * dst.w + dx0;
                v.extend_from_slice(&dst.planes[c][row..row + side]);
            }
            v
        })
        .collect();
    let fixed: Vec<bool> = (0..n)
        .map(|i| {
            let (x, y) = (i % side, i / side);
            x == 0 || y == 0 || x == side - 1 || y == side - 1
        })
        .collect();
    let inside = vec![true; n];
    let params = PoissonParams {
        tolerance: 1e-4,
        ..PoissonParams::default()
    };
    let mut vs = [0.0; 2];
    let mut ours = None;
    for (i, &t) in THREADS.iter().enumerate() {
        let (times, out) = in_pool(t, || {
            time_ms(reps, || {
                (0..3)
                    .map(|c| {
                        let init: Vec<f32> = initial[c].iter().map(|&v| v as f32).collect();
                        integrate_image(
                            side,
                            side,
                            &guides[c][0],
                            &guides[c][1],
                            &init,
                            &fixed,
                            &inside,
                            &params,
                            &NoProgress,
                        )
                    })
                    .collect::<Result<Vec<_>, _>>()
            })
        })?;
        vs[i] = super::median_of(&times);
        ours = Some(out?);
    }
    let ours = ours.ok_or("no poisson run")?;
    let exact: [Vec<f64>; 3] =
        [0, 1, 2].map(|c| exact_dirichlet(side, side, &guides[c][0], &guides[c][1], &initial[c]));
    let ours_px: Vec<[f64; 3]> = (0..n)
        .map(|i| [0, 1, 2].map(|c| (ours[c].values[i] as f64).round().clamp(0.0, 255.0)))
        .collect();
    let mut m = Metrics::from([
        ("poisson_err".to_string(), rms_vs_exact(&ours_px, &exact)),
        (
            "poisson_cg_iterations".into(),
            ours.iter().map(|s| s.iterations).max().unwrap_or(0) as f64,
        ),
    ]);
    let dir = scratch("poisson")?;
    let mut mask = vec![0u8; src.w * src.h];
    for y in margin..margin + side {
        mask[y * src.w + margin..y * src.w + margin + side].fill(255);
    }
    let out_path = dir.path().join("clone.u8");
    let req = serde_json::json!({
        "pair": "poisson",
        "reps": reps,
        "threads": THREADS,
        "inputs": {
            "src": write_raw(dir.path(), "src.u8", "u1", &[src.h, src.w, 3], &src.bytes())?,
            "dst": write_raw(dir.path(), "dst.u8", "u1", &[dst.h, dst.w, 3], &dst.bytes())?,
            "mask": write_raw(dir.path(), "mask.u8", "u1", &[src.h, src.w], &mask)?,
        },
        "params": {"center": center},
        "out": {"image": out_path},
    });
    let reply = match peer.call(dir.path(), &req)? {
        PeerOutcome::Missing(why) => {
            m.extend(skipped("poisson", &why, vs));
            return Ok(m);
        }
        PeerOutcome::Ran(r) => r,
    };
    let img = std::fs::read(&out_path)?;
    if img.len() != dst.w * dst.h * 3 {
        return Err(format!("seamlessClone returned {} bytes", img.len()).into());
    }
    let theirs: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let (x, y) = (dx0 + i % side, dy0 + i / side);
            let o = 3 * (y * dst.w + x);
            [0, 1, 2].map(|c| img[o + c] as f64)
        })
        .collect();
    m.insert("poisson_peer_err".into(), rms_vs_exact(&theirs, &exact));
    m.extend(speed_metrics(
        "poisson",
        vs,
        [
            reply.median_ms("normal_clone", 1)?,
            reply.median_ms("normal_clone", 2)?,
        ],
    ));
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_dst_solution_satisfies_the_discrete_poisson_equation_and_the_boundary() {
        let (w, h) = (9usize, 7usize);
        // An arbitrary guide and boundary: the equation must hold at every interior cell.
        let gx: Vec<f32> = (0..w * h).map(|i| ((i * 37 % 11) as f32) - 5.0).collect();
        let gy: Vec<f32> = (0..w * h).map(|i| ((i * 53 % 7) as f32) - 3.0).collect();
        let boundary: Vec<f64> = (0..w * h).map(|i| (i * 17 % 23) as f64).collect();
        let u = exact_dirichlet(w, h, &gx, &gy, &boundary);
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if x == 0 || y == 0 || x == w - 1 || y == h - 1 {
                    assert_eq!(u[i], boundary[i]);
                    continue;
                }
                let lhs = 4.0 * u[i] - u[i - 1] - u[i + 1] - u[i - w] - u[i + w];
                let rhs = -(gx[i] as f64) + gx[i - 1] as f64 - gy[i] as f64 + gy[i - w] as f64;
                assert!((lhs - rhs).abs() < 1e-9, "({x},{y}): {lhs} vs {rhs}");
            }
        }
    }

    #[test]
    fn the_exact_solution_of_a_consistent_guide_is_the_field_itself() {
        let (w, h) = (12usize, 10usize);
        let f: Vec<f64> = (0..w * h)
            .map(|i| ((i % w) as f64).powi(2) * 0.5 + (i / w) as f64 * 3.0)
            .collect();
        let g = guide(&f, w, 0, 0, w, h);
        let u = exact_dirichlet(w, h, &g[0], &g[1], &f);
        for (a, b) in u.iter().zip(&f) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        // And vsynth's solver agrees on it (the pair compares like with like).
        let fixed: Vec<bool> = (0..w * h)
            .map(|i| i % w == 0 || i / w == 0 || i % w == w - 1 || i / w == h - 1)
            .collect();
        let init: Vec<f32> = (0..w * h)
            .map(|i| if fixed[i] { f[i] as f32 } else { 0.0 })
            .collect();
        let s = integrate_image(
            w,
            h,
            &g[0],
            &g[1],
            &init,
            &fixed,
            &vec![true; w * h],
            &PoissonParams {
                tolerance: 1e-7,
                ..PoissonParams::default()
            },
            &NoProgress,
        )
        .unwrap();
        for (a, b) in s.values.iter().zip(&f) {
            assert!((*a as f64 - b).abs() < 1e-3, "{a} vs {b}");
        }
    }
}
