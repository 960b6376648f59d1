//! Direct solve of a 2D Poisson problem whose unknowns fill a rectangle
//! ringed by fixed cells (the common seamless-cloning case, thesis §4.3.3).
//!
//! On such a domain the normal equations are `(w_x L_x + w_y L_y + ε) u = b`
//! with `L` the 1D Dirichlet second difference, which the discrete sine
//! transform (DST-I) diagonalises: eigenvalues
//! `w_x (2 − 2 cos(π k/(n_x+1))) + w_y (2 − 2 cos(π j/(n_y+1))) + ε`.
//! So `u = S_y S_x (Ŝb / λ) S_x S_y · 4/((n_x+1)(n_y+1))`, each DST computed
//! by one complex FFT of the odd extension (length `2(n+1)`), two real rows
//! packed into one transform. The cost is `O(n log n)` and the answer exact
//! up to rounding, where the iterative solver stops at its tolerance.

use rayon::prelude::*;
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

use super::{CellKind, PoissonParams, PoissonProblem};

/// The unknown cells of a 2D problem as `[x0, x1) × [y0, y1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Rect {
    pub x0: usize,
    pub x1: usize,
    pub y0: usize,
    pub y1: usize,
}

/// The rectangle of unknowns when the direct solve applies: the unknown cells
/// are exactly a rectangle, every cell of its outer ring is fixed (no edge
/// dropped, so no Neumann side), and the operator is positive definite.
pub(crate) fn rectangle(p: &PoissonProblem, params: &PoissonParams) -> Option<Rect> {
    let [nx, ny, nt] = p.dims;
    let [wx, wy, _] = params.axis_weights;
    if nt != 1 || wx <= 0.0 || wy <= 0.0 || !params.anchor_weight.is_finite() {
        return None;
    }
    let (mut x0, mut x1, mut y0, mut y1) = (usize::MAX, 0, usize::MAX, 0);
    let mut count = 0usize;
    for (i, k) in p.kind.iter().enumerate() {
        if *k == CellKind::Unknown {
            let (x, y) = (i % nx, i / nx);
            x0 = x0.min(x);
            x1 = x1.max(x + 1);
            y0 = y0.min(y);
            y1 = y1.max(y + 1);
            count += 1;
        }
    }
    if count == 0 || count != (x1 - x0) * (y1 - y0) {
        return None;
    }
    // The ring must exist inside the grid and be fixed.
    if x0 == 0 || y0 == 0 || x1 >= nx || y1 >= ny {
        return None;
    }
    let fixed = |x: usize, y: usize| p.kind[y * nx + x] == CellKind::Fixed;
    let sides = (x0..x1).all(|x| fixed(x, y0 - 1) && fixed(x, y1))
        && (y0..y1).all(|y| fixed(x0 - 1, y) && fixed(x1, y));
    sides.then_some(Rect { x0, x1, y0, y1 })
}

/// One DST-I of length `n`, applied to rows two at a time.
struct Dst {
    n: usize,
    fft: Arc<dyn Fft<f64>>,
}

impl Dst {
    fn new(n: usize, planner: &mut FftPlanner<f64>) -> Self {
        Self {
            n,
            fft: planner.plan_fft_forward(2 * (n + 1)),
        }
    }

    /// In place: `row[j] ← Σ_k row[k] sin(π (j+1)(k+1)/(n+1))` for every row
    /// of `rows` (row-major, `n` wide).
    fn rows(&self, rows: &mut [f64]) {
        let n = self.n;
        let m = 2 * (n + 1);
        rows.par_chunks_mut(2 * n).for_each_init(
            || {
                (
                    vec![Complex::new(0.0, 0.0); m],
                    vec![Complex::new(0.0, 0.0); self.fft.get_inplace_scratch_len()],
                )
            },
            |(buf, scratch), pair| {
                let (a, b) = pair.split_at_mut(n.min(pair.len()));
                let has_b = !b.is_empty();
                // Odd extension of a (real part) and b (imaginary part).
                buf[0] = Complex::new(0.0, 0.0);
                buf[n + 1] = Complex::new(0.0, 0.0);
                for k in 0..n {
                    let v = Complex::new(a[k], if has_b { b[k] } else { 0.0 });
                    buf[k + 1] = v;
                    buf[m - 1 - k] = -v;
                }
                self.fft.process_with_scratch(buf, scratch);
                // FFT of an odd real sequence is −2i·DST: a's lands in the
                // imaginary part, b's (times i) in the real part.
                for j in 0..n {
                    let z = buf[j + 1];
                    a[j] = -z.im * 0.5;
                    if has_b {
                        b[j] = z.re * 0.5;
                    }
                }
            },
        );
    }
}

/// `out[x·h + y] = a[y·w + x]`, in cache-sized tiles.
fn transpose(a: &[f64], w: usize, h: usize) -> Vec<f64> {
    const T: usize = 32;
    let mut out = vec![0.0; a.len()];
    out.par_chunks_mut(T * h)
        .enumerate()
        .for_each(|(bx, block)| {
            let xs = bx * T..((bx + 1) * T).min(w);
            for y0 in (0..h).step_by(T) {
                for y in y0..(y0 + T).min(h) {
                    let row = &a[y * w..(y + 1) * w];
                    for x in xs.clone() {
                        block[(x - bx * T) * h + y] = row[x];
                    }
                }
            }
        });
    out
}

/// Solve for the rectangle's unknowns given the right-hand side `b` of the
/// normal equations (Dirichlet neighbours already moved over); returns the
/// full field (the initial values outside the rectangle).
pub(crate) fn solve(p: &PoissonProblem, params: &PoissonParams, b: &[f32], r: Rect) -> Vec<f32> {
    let nx = p.dims[0];
    let (w, h) = (r.x1 - r.x0, r.y1 - r.y0);
    let mut rhs: Vec<f64> = Vec::with_capacity(w * h);
    for y in r.y0..r.y1 {
        rhs.extend(b[y * nx + r.x0..y * nx + r.x1].iter().map(|&v| v as f64));
    }
    let mut planner = FftPlanner::new();
    let (dx, dy) = (Dst::new(w, &mut planner), Dst::new(h, &mut planner));
    dx.rows(&mut rhs);
    let mut t = transpose(&rhs, w, h); // h wide, w rows
    dy.rows(&mut t);
    let [wx, wy, _] = params.axis_weights.map(f64::from);
    let eps = params.anchor_weight as f64;
    let scale = 4.0 / ((w + 1) * (h + 1)) as f64;
    let lx: Vec<f64> = (1..=w)
        .map(|k| wx * (2.0 - 2.0 * (std::f64::consts::PI * k as f64 / (w + 1) as f64).cos()))
        .collect();
    let ly: Vec<f64> = (1..=h)
        .map(|j| wy * (2.0 - 2.0 * (std::f64::consts::PI * j as f64 / (h + 1) as f64).cos()))
        .collect();
    t.par_chunks_mut(h)
        .zip(lx.par_iter())
        .for_each(|(col, &ax)| {
            for (v, &ay) in col.iter_mut().zip(&ly) {
                *v *= scale / (ax + ay + eps);
            }
        });
    dy.rows(&mut t);
    let mut u = transpose(&t, h, w);
    dx.rows(&mut u);
    let mut x = p.initial.to_vec();
    for (yy, y) in (r.y0..r.y1).enumerate() {
        for (v, &s) in x[y * nx + r.x0..y * nx + r.x1]
            .iter_mut()
            .zip(&u[yy * w..(yy + 1) * w])
        {
            *v = s as f32;
        }
    }
    x
}

/// ‖b − A x‖ / ‖b‖ over the rectangle (5-point operator, fixed ring).
pub(crate) fn relative_residual(
    p: &PoissonProblem,
    params: &PoissonParams,
    b: &[f32],
    x: &[f32],
    r: Rect,
) -> f64 {
    let nx = p.dims[0];
    let [wx, wy, _] = params.axis_weights.map(f64::from);
    let eps = params.anchor_weight as f64;
    let (mut rr, mut bb) = (0.0f64, 0.0f64);
    for y in r.y0..r.y1 {
        for xx in r.x0..r.x1 {
            let i = y * nx + xx;
            // Neighbours on the ring are fixed: their values are in b already.
            let v = |q: usize, inside: bool| if inside { x[q] as f64 } else { 0.0 };
            let ax = wx * (2.0 * x[i] as f64 - v(i - 1, xx > r.x0) - v(i + 1, xx + 1 < r.x1));
            let ay = wy * (2.0 * x[i] as f64 - v(i - nx, y > r.y0) - v(i + nx, y + 1 < r.y1));
            let res = b[i] as f64 - (ax + ay + eps * x[i] as f64);
            rr += res * res;
            bb += (b[i] as f64).powi(2);
        }
    }
    if bb == 0.0 {
        rr.sqrt()
    } else {
        (rr / bb).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn problem_kinds(nx: usize, ny: usize, r: Rect) -> Vec<CellKind> {
        (0..nx * ny)
            .map(|i| {
                let (x, y) = (i % nx, i / nx);
                if (r.x0..r.x1).contains(&x) && (r.y0..r.y1).contains(&y) {
                    CellKind::Unknown
                } else {
                    CellKind::Fixed
                }
            })
            .collect()
    }

    #[test]
    fn a_rectangle_ringed_by_fixed_cells_is_recognised_and_a_hole_or_open_side_is_not() {
        let (nx, ny) = (9, 7);
        let r = Rect {
            x0: 2,
            x1: 7,
            y0: 1,
            y1: 5,
        };
        let mut kind = problem_kinds(nx, ny, r);
        let z = vec![0f32; nx * ny];
        let params = PoissonParams::default();
        let p = |k: &[CellKind]| -> Option<Rect> {
            rectangle(
                &PoissonProblem {
                    dims: [nx, ny, 1],
                    kind: k,
                    guide: [&z, &z, &[]],
                    initial: &z,
                },
                &params,
            )
        };
        assert_eq!(p(&kind), Some(r));
        kind[3 * nx + 4] = CellKind::Fixed; // a hole
        assert_eq!(p(&kind), None);
        kind[3 * nx + 4] = CellKind::Unknown;
        kind[2 * nx + 1] = CellKind::Outside; // the ring opens on one side
        assert_eq!(p(&kind), None);
    }

    #[test]
    fn the_transform_solves_the_normal_equations_to_rounding() {
        let (nx, ny) = (23, 17);
        let r = Rect {
            x0: 1,
            x1: 22,
            y0: 1,
            y1: 16,
        };
        let kind = problem_kinds(nx, ny, r);
        let n = nx * ny;
        let gx: Vec<f32> = (0..n).map(|i| ((i * 37 % 11) as f32 - 5.0) * 0.3).collect();
        let gy: Vec<f32> = (0..n).map(|i| ((i * 53 % 13) as f32 - 6.0) * 0.2).collect();
        let initial: Vec<f32> = (0..n).map(|i| (i % 29) as f32).collect();
        for params in [
            PoissonParams::default(),
            PoissonParams {
                axis_weights: [2.0, 0.5, 1.0],
                anchor_weight: 0.1,
                ..Default::default()
            },
        ] {
            let p = PoissonProblem {
                dims: [nx, ny, 1],
                kind: &kind,
                guide: [&gx, &gy, &[]],
                initial: &initial,
            };
            let b = crate::poisson::grid2d::right_hand_side(&p, &params);
            let x = solve(&p, &params, &b, r);
            assert!(relative_residual(&p, &params, &b, &x, r) < 1e-5);
            // The iterative solver converges to the same field.
            let tight = PoissonParams {
                tolerance: 1e-9,
                max_iterations: 2000,
                ..params.clone()
            };
            let (it, _, _) =
                crate::poisson::grid2d::solve(&p, &tight, &b, &crate::NoProgress).expect("solves");
            let worst = x
                .iter()
                .zip(&it)
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max);
            assert!(worst < 1e-3, "direct and iterative differ by {worst}");
            // Fixed cells keep their values.
            assert_eq!(x[0], initial[0]);
            assert_eq!(x[n - 1], initial[n - 1]);
        }
    }
}
