//! Gradient-domain (Poisson) image and video reconstruction (thesis §4.3.3, §4.3.6).
//!
//! Given a guidance field `v` on a regular 2D (x, y) or 3D (x, y, t) grid,
//! find `f` minimising `Σ_edges w_a (f(q) − f(p) − v_a(p))²` over the grid
//! edges `p → q = p + e_a` (Pérez et al. 2003). Cells are
//! [`CellKind::Unknown`] (solved for), [`CellKind::Fixed`] (Dirichlet value
//! taken from the initial guess) or [`CellKind::Outside`] (not part of the
//! domain; edges to them and past the grid are dropped, which is the natural
//! Neumann boundary). The 3D variant with a temporal weight and Neumann
//! boundaries is Wang et al. 2004's flicker-free video integration: one solve
//! over (x, y, t) couples consecutive frames, so no per-frame constant drifts.
//!
//! A 2D problem whose unknowns fill a rectangle ringed by fixed cells (a
//! seamless-cloning region) is solved directly by the discrete sine
//! transform ([`dst`]). Otherwise the solver is conjugate gradients
//! preconditioned by one symmetric
//! aggregation-multigrid V-cycle, so iteration counts grow only slowly with
//! the grid size: images use the row-parallel [`grid2d`] layout, volumes the
//! general [`multigrid`] one.

mod dst;
mod grid2d;
mod multigrid;

use crate::progress::{checkpoint, Progress};
use crate::CoreError;
use multigrid::Hierarchy;

/// The role of one grid cell in a Poisson problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellKind {
    /// The value is solved for.
    Unknown,
    /// The value is the Dirichlet boundary value given in the initial guess.
    Fixed,
    /// The cell is not part of the domain (Neumann boundary at its edges).
    Outside,
}

/// Solver settings.
#[derive(Debug, Clone, PartialEq)]
pub struct PoissonParams {
    /// Stop when ‖residual‖ ≤ `tolerance` · ‖right-hand side‖.
    pub tolerance: f64,
    /// Upper bound on conjugate-gradient iterations.
    pub max_iterations: usize,
    /// Weight of the edges along x, y and t (Wang 2004 weights the temporal term).
    pub axis_weights: [f32; 3],
    /// Weight `ε` of a pull `ε (f − f₀)²` towards the initial guess at unknown
    /// cells. Whatever its value, a region with no fixed cell (pure Neumann,
    /// defined up to a constant) is shifted to the mean of its initial guess.
    pub anchor_weight: f32,
}

impl Default for PoissonParams {
    fn default() -> Self {
        Self {
            tolerance: 1e-5,
            max_iterations: 500,
            axis_weights: [1.0, 1.0, 1.0],
            anchor_weight: 0.0,
        }
    }
}

/// A Poisson problem on an `nx × ny × nt` grid (`nt = 1` for images), in
/// `x`-fastest order: index `(t·ny + y)·nx + x`.
#[derive(Debug, Clone, Copy)]
pub struct PoissonProblem<'a> {
    /// Grid size `[nx, ny, nt]`.
    pub dims: [usize; 3],
    /// Role of every cell.
    pub kind: &'a [CellKind],
    /// `guide[a][p]` is the wanted difference `f(p + e_a) − f(p)` along axis `a`
    /// (ignored where `p + e_a` is past the grid). For 2D problems `guide[2]`
    /// may be empty.
    pub guide: [&'a [f32]; 3],
    /// Initial guess; also the Dirichlet values at fixed cells and the
    /// anchor target.
    pub initial: &'a [f32],
}

/// The solved field and how the solve went.
#[derive(Debug, Clone)]
pub struct PoissonSolution {
    /// Values in the problem's cell order (fixed and outside cells keep the initial value).
    pub values: Vec<f32>,
    /// Conjugate-gradient iterations used (0: the direct sine-transform solve).
    pub iterations: usize,
    /// Final ‖residual‖ / ‖right-hand side‖.
    pub relative_residual: f64,
}

fn validate(p: &PoissonProblem, params: &PoissonParams) -> Result<usize, CoreError> {
    let [nx, ny, nt] = p.dims;
    if nx == 0 || ny == 0 || nt == 0 {
        return Err(CoreError::invalid(
            "dims",
            "all sizes ≥ 1",
            format!("{:?}", p.dims),
        ));
    }
    let n = nx
        .checked_mul(ny)
        .and_then(|v| v.checked_mul(nt))
        .ok_or_else(|| {
            CoreError::invalid(
                "dims",
                "a grid that fits in memory",
                format!("{:?}", p.dims),
            )
        })?;
    if p.kind.len() != n {
        return Err(CoreError::invalid(
            "kind",
            format!("{n} cells"),
            p.kind.len(),
        ));
    }
    if p.initial.len() != n {
        return Err(CoreError::invalid(
            "initial",
            format!("{n} cells"),
            p.initial.len(),
        ));
    }
    for (a, g) in p.guide.iter().enumerate() {
        let needed = p.dims[a] > 1;
        if needed && g.len() != n {
            return Err(CoreError::invalid(
                format!("guide[{a}]"),
                format!("{n} values"),
                g.len(),
            ));
        }
    }
    if params.tolerance.is_nan() || params.tolerance <= 0.0 || params.max_iterations == 0 {
        return Err(CoreError::invalid(
            "params",
            "tolerance > 0 and max_iterations ≥ 1",
            format!("{} / {}", params.tolerance, params.max_iterations),
        ));
    }
    let bad = |w: f32| w.is_nan() || w < 0.0;
    if params.axis_weights.iter().any(|&w| bad(w)) || bad(params.anchor_weight) {
        return Err(CoreError::invalid(
            "params.axis_weights/anchor_weight",
            "non-negative weights",
            format!("{:?} / {}", params.axis_weights, params.anchor_weight),
        ));
    }
    Ok(n)
}

fn strides(dims: [usize; 3]) -> [usize; 3] {
    [1, dims[0], dims[0] * dims[1]]
}

/// Right-hand side of the normal equations at unknown cells (Dirichlet
/// neighbours and the anchor moved over).
fn right_hand_side(p: &PoissonProblem, params: &PoissonParams, n: usize) -> Vec<f32> {
    let st = strides(p.dims);
    let mut b = vec![0f32; n];
    for (i, bi) in b.iter_mut().enumerate() {
        if p.kind[i] != CellKind::Unknown {
            continue;
        }
        let c = coords(i, p.dims);
        let mut acc = params.anchor_weight * p.initial[i];
        for a in 0..3 {
            let w = params.axis_weights[a];
            if w == 0.0 || p.dims[a] == 1 {
                continue;
            }
            // Edge to the next cell: wants f(q) − f(i) = v(i).
            if c[a] + 1 < p.dims[a] {
                let q = i + st[a];
                if p.kind[q] != CellKind::Outside {
                    acc -= w * p.guide[a][i];
                    if p.kind[q] == CellKind::Fixed {
                        acc += w * p.initial[q];
                    }
                }
            }
            // Edge from the previous cell: wants f(i) − f(r) = v(r).
            if c[a] > 0 {
                let r = i - st[a];
                if p.kind[r] != CellKind::Outside {
                    acc += w * p.guide[a][r];
                    if p.kind[r] == CellKind::Fixed {
                        acc += w * p.initial[r];
                    }
                }
            }
        }
        *bi = acc;
    }
    b
}

fn coords(i: usize, dims: [usize; 3]) -> [usize; 3] {
    [
        i % dims[0],
        (i / dims[0]) % dims[1],
        i / (dims[0] * dims[1]),
    ]
}

fn dot(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| *x as f64 * *y as f64).sum()
}

/// Solve a Poisson problem (2D when `dims[2] == 1`, else 3D).
///
/// Long solves report through `progress` and stop with
/// [`CoreError::Canceled`] when asked.
pub fn solve(
    problem: &PoissonProblem,
    params: &PoissonParams,
    progress: &dyn Progress,
) -> Result<PoissonSolution, CoreError> {
    let n = validate(problem, params)?;
    if problem.dims[2] == 1 {
        let b = grid2d::right_hand_side(problem, params);
        if let Some(rect) = dst::rectangle(problem, params) {
            // Unknowns filling a rectangle ringed by fixed cells: the direct
            // sine-transform solve (`iterations` = 0).
            checkpoint(progress)?;
            let x = dst::solve(problem, params, &b, rect);
            let relative_residual = dst::relative_residual(problem, params, &b, &x, rect);
            return Ok(PoissonSolution {
                values: x,
                iterations: 0,
                relative_residual,
            });
        }
        let (mut x, iterations, rel) = grid2d::solve(problem, params, &b, progress)?;
        if params.anchor_weight == 0.0 {
            grid2d::fix_floating_means(problem, params, &mut x);
        }
        return Ok(PoissonSolution {
            values: x,
            iterations,
            relative_residual: rel,
        });
    }
    solve_general(problem, params, n, progress)
}

/// The solver for any grid (volumes, and the reference for the 2D layout).
fn solve_general(
    problem: &PoissonProblem,
    params: &PoissonParams,
    n: usize,
    progress: &dyn Progress,
) -> Result<PoissonSolution, CoreError> {
    let b = right_hand_side(problem, params, n);
    let hier = Hierarchy::build(problem, params);
    let unknown: Vec<usize> = (0..n)
        .filter(|&i| problem.kind[i] == CellKind::Unknown)
        .collect();
    let mut x: Vec<f32> = problem.initial.to_vec();
    let b_norm = dot(&b, &b).sqrt().max(1e-30);
    // r = b − A x over unknowns (non-unknowns are not variables: zero there).
    let mut r = vec![0f32; n];
    let ax = hier.apply_fine(&x);
    for &i in &unknown {
        r[i] = b[i] - ax[i];
    }
    let mut rel = dot(&r, &r).sqrt() / b_norm;
    if unknown.is_empty() || rel <= params.tolerance {
        return Ok(PoissonSolution {
            values: x,
            iterations: 0,
            relative_residual: rel,
        });
    }
    let mut z = hier.precondition(&r);
    let mut d = z.clone();
    let mut rz = dot(&r, &z);
    let mut iterations = 0;
    while iterations < params.max_iterations {
        iterations += 1;
        let ad = hier.apply_masked(&d);
        let dad = dot(&d, &ad);
        if dad.is_nan() || dad <= 0.0 {
            break;
        }
        let alpha = (rz / dad) as f32;
        for &i in &unknown {
            x[i] += alpha * d[i];
        }
        let r_old = r.clone();
        for &i in &unknown {
            r[i] -= alpha * ad[i];
        }
        rel = dot(&r, &r).sqrt() / b_norm;
        if rel <= params.tolerance {
            break;
        }
        if iterations % 4 == 0 {
            checkpoint(progress)?;
            progress.report(
                "poisson",
                iterations as f64 / params.max_iterations as f64,
                "",
            );
        }
        z = hier.precondition(&r);
        // Polak–Ribière β tolerates the float non-symmetry of the preconditioner.
        let rz_new = dot(&r, &z);
        let beta = ((rz_new - dot(&r_old, &z)) / rz).max(0.0) as f32;
        rz = rz_new;
        for i in 0..n {
            d[i] = z[i] + beta * d[i];
        }
    }
    if params.anchor_weight == 0.0 {
        fix_floating_means(problem, params, &mut x);
    }
    Ok(PoissonSolution {
        values: x,
        iterations,
        relative_residual: rel,
    })
}

/// Shift every connected region of unknowns that touches no fixed cell to the
/// mean of its initial guess (its solution is only defined up to a constant).
fn fix_floating_means(p: &PoissonProblem, params: &PoissonParams, x: &mut [f32]) {
    let n = p.kind.len();
    let st = strides(p.dims);
    let mut seen = vec![false; n];
    let mut stack = Vec::new();
    let mut members = Vec::new();
    for s in 0..n {
        if seen[s] || p.kind[s] != CellKind::Unknown {
            continue;
        }
        seen[s] = true;
        stack.push(s);
        members.clear();
        let mut anchored = false;
        while let Some(i) = stack.pop() {
            members.push(i);
            let c = coords(i, p.dims);
            for a in 0..3 {
                if p.dims[a] == 1 || params.axis_weights[a] == 0.0 {
                    continue;
                }
                let mut visit = |q: usize| match p.kind[q] {
                    CellKind::Fixed => anchored = true,
                    CellKind::Unknown if !seen[q] => {
                        seen[q] = true;
                        stack.push(q);
                    }
                    _ => {}
                };
                if c[a] + 1 < p.dims[a] {
                    visit(i + st[a]);
                }
                if c[a] > 0 {
                    visit(i - st[a]);
                }
            }
        }
        if !anchored {
            let shift = members
                .iter()
                .map(|&i| (p.initial[i] - x[i]) as f64)
                .sum::<f64>()
                / members.len() as f64;
            for &i in &members {
                x[i] += shift as f32;
            }
        }
    }
}

/// Image convenience: reconstruct one channel from its target gradients with
/// Dirichlet values where `fixed[i]`, solving elsewhere inside `inside`.
///
/// `gx[i]` / `gy[i]` are the wanted `f(x+1,y) − f(x,y)` and `f(x,y+1) − f(x,y)`.
#[allow(clippy::too_many_arguments)]
pub fn integrate_image(
    width: usize,
    height: usize,
    gx: &[f32],
    gy: &[f32],
    initial: &[f32],
    fixed: &[bool],
    inside: &[bool],
    params: &PoissonParams,
    progress: &dyn Progress,
) -> Result<PoissonSolution, CoreError> {
    let n = width * height;
    if fixed.len() != n || inside.len() != n {
        return Err(CoreError::invalid(
            "fixed/inside",
            format!("{n} cells"),
            format!("{}/{}", fixed.len(), inside.len()),
        ));
    }
    let kind: Vec<CellKind> = (0..n)
        .map(|i| {
            if !inside[i] {
                CellKind::Outside
            } else if fixed[i] {
                CellKind::Fixed
            } else {
                CellKind::Unknown
            }
        })
        .collect();
    solve(
        &PoissonProblem {
            dims: [width, height, 1],
            kind: &kind,
            guide: [gx, gy, &[]],
            initial,
        },
        params,
        progress,
    )
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::NoProgress;

    /// Guidance of an analytic field: its exact forward differences.
    fn exact_guide(dims: [usize; 3], f: &dyn Fn(usize, usize, usize) -> f32) -> [Vec<f32>; 3] {
        let n = dims[0] * dims[1] * dims[2];
        let mut g = [vec![0f32; n], vec![0f32; n], vec![0f32; n]];
        for i in 0..n {
            let c = coords(i, dims);
            let v = f(c[0], c[1], c[2]);
            if c[0] + 1 < dims[0] {
                g[0][i] = f(c[0] + 1, c[1], c[2]) - v;
            }
            if c[1] + 1 < dims[1] {
                g[1][i] = f(c[0], c[1] + 1, c[2]) - v;
            }
            if c[2] + 1 < dims[2] {
                g[2][i] = f(c[0], c[1], c[2] + 1) - v;
            }
        }
        g
    }

    #[test]
    fn dirichlet_square_recovers_an_analytic_harmonic_field_exactly() {
        let (w, h) = (67usize, 45usize);
        let f = |x: usize, y: usize, _t: usize| {
            let (x, y) = (x as f32 / 10.0, y as f32 / 10.0);
            x * x - y * y + 3.0 * x * y + 2.0
        };
        let g = exact_guide([w, h, 1], &f);
        let n = w * h;
        let mut fixed = vec![false; n];
        let mut init = vec![0f32; n];
        for y in 0..h {
            for x in 0..w {
                if x == 0 || y == 0 || x == w - 1 || y == h - 1 {
                    fixed[y * w + x] = true;
                    init[y * w + x] = f(x, y, 0);
                }
            }
        }
        let params = PoissonParams {
            anchor_weight: 0.0,
            ..Default::default()
        };
        let sol = integrate_image(
            w,
            h,
            &g[0],
            &g[1],
            &init,
            &fixed,
            &vec![true; n],
            &params,
            &NoProgress,
        )
        .unwrap();
        assert!(sol.relative_residual <= 1e-5, "{}", sol.relative_residual);
        assert!(
            sol.iterations < 60,
            "multigrid preconditioning should converge fast: {}",
            sol.iterations
        );
        let err = (0..n)
            .map(|i| (sol.values[i] - f(i % w, i / w, 0)).abs())
            .fold(0f32, f32::max);
        assert!(err < 2e-3, "max error {err}");
    }

    #[test]
    fn neumann_domain_with_a_hole_recovers_the_field_up_to_the_anchor() {
        // Pure Neumann problem on an annulus-like domain: only the anchor fixes
        // the constant, so start from the right mean and check the shape.
        let (w, h) = (50usize, 40usize);
        let f = |x: usize, y: usize, _t: usize| ((x as f32) * 0.2).sin() * 5.0 + (y as f32) * 0.3;
        let g = exact_guide([w, h, 1], &f);
        let n = w * h;
        let inside: Vec<bool> = (0..n)
            .map(|i| {
                let (x, y) = ((i % w) as i32 - 25, (i / w) as i32 - 20);
                x * x + y * y > 36
            })
            .collect();
        let truth: Vec<f32> = (0..n).map(|i| f(i % w, i / w, 0)).collect();
        let mean = truth
            .iter()
            .zip(&inside)
            .filter(|(_, &m)| m)
            .map(|(v, _)| *v as f64)
            .sum::<f64>()
            / inside.iter().filter(|&&m| m).count() as f64;
        let init = vec![mean as f32; n];
        let params = PoissonParams {
            tolerance: 1e-7,
            max_iterations: 2000,
            ..Default::default()
        };
        let sol = integrate_image(
            w,
            h,
            &g[0],
            &g[1],
            &init,
            &vec![false; n],
            &inside,
            &params,
            &NoProgress,
        )
        .unwrap();
        let err = (0..n)
            .filter(|&i| inside[i])
            .map(|i| (sol.values[i] - truth[i]).abs())
            .fold(0f32, f32::max);
        assert!(
            err < 0.05,
            "max error {err} after {} iterations, residual {}",
            sol.iterations,
            sol.relative_residual
        );
        // Outside cells keep their initial value.
        assert!(sol
            .values
            .iter()
            .zip(&inside)
            .all(|(v, &m)| m || *v == mean as f32));
    }

    #[test]
    fn video_solve_in_three_dimensions_matches_an_analytic_volume() {
        let dims = [24usize, 20, 9];
        let f =
            |x: usize, y: usize, t: usize| x as f32 * 0.5 - y as f32 * 0.25 + (t * t) as f32 * 0.1;
        let g = exact_guide(dims, &f);
        let n = dims.iter().product::<usize>();
        // Dirichlet only on frame 0; the rest is Neumann-bounded and must
        // follow through the temporal guidance.
        let mut kind = vec![CellKind::Unknown; n];
        let mut init = vec![0f32; n];
        for i in 0..dims[0] * dims[1] {
            kind[i] = CellKind::Fixed;
            init[i] = f(i % dims[0], i / dims[0], 0);
        }
        let params = PoissonParams {
            anchor_weight: 0.0,
            axis_weights: [1.0, 1.0, 2.0],
            tolerance: 1e-7,
            max_iterations: 1000,
        };
        let sol = solve(
            &PoissonProblem {
                dims,
                kind: &kind,
                guide: [&g[0], &g[1], &g[2]],
                initial: &init,
            },
            &params,
            &NoProgress,
        )
        .unwrap();
        let err = (0..n)
            .map(|i| {
                let c = coords(i, dims);
                (sol.values[i] - f(c[0], c[1], c[2])).abs()
            })
            .fold(0f32, f32::max);
        assert!(err < 5e-3, "max error {err}");
    }

    /// A 2D problem with a ragged mask, fixed cells scattered inside, two
    /// separate regions (floating unless `anchored`) and uneven weights.
    fn ragged_problem(
        w: usize,
        h: usize,
        anchored: bool,
    ) -> (Vec<CellKind>, [Vec<f32>; 2], Vec<f32>) {
        let n = w * h;
        let mut s = 99u32;
        let mut rnd = || {
            s = s.wrapping_mul(1664525).wrapping_add(1013904223);
            (s >> 8) as f32 / (1u32 << 24) as f32
        };
        let kind: Vec<CellKind> = (0..n)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                let blob = ((x - 20.0).powi(2) + (y - 18.0).powi(2)).sqrt() < 15.0;
                let island = x > 45.0 && x < 60.0 && y > 5.0 && y < 20.0;
                let island2 = x > 45.0 && x < 60.0 && y > 25.0 && y < 35.0;
                if !(blob || island || island2) {
                    CellKind::Outside
                } else if (blob && (x as usize * 7 + y as usize * 3).is_multiple_of(29))
                    || (anchored && !blob && x as usize == 50 && (y as usize).is_multiple_of(7))
                {
                    CellKind::Fixed
                } else {
                    CellKind::Unknown
                }
            })
            .collect();
        let g = [
            (0..n).map(|_| rnd() - 0.5).collect(),
            (0..n).map(|_| rnd() - 0.5).collect(),
        ];
        let init = (0..n)
            .map(|i| if i % w > 45 { 3.0 + rnd() } else { rnd() })
            .collect();
        (kind, g, init)
    }

    #[test]
    fn the_row_parallel_image_solver_matches_the_general_solver_on_a_ragged_mask() {
        let (w, h) = (67usize, 41usize);
        let (kind, g, init) = ragged_problem(w, h, true);
        let problem = PoissonProblem {
            dims: [w, h, 1],
            kind: &kind,
            guide: [&g[0], &g[1], &[]],
            initial: &init,
        };
        for params in [
            PoissonParams {
                tolerance: 1e-7,
                max_iterations: 2000,
                axis_weights: [1.0, 0.5, 1.0],
                anchor_weight: 0.0,
            },
            PoissonParams {
                tolerance: 1e-7,
                max_iterations: 2000,
                axis_weights: [2.0, 1.0, 1.0],
                anchor_weight: 0.05,
            },
        ] {
            // The same right-hand side from both implementations.
            let b_fast = grid2d::right_hand_side(&problem, &params);
            let b_ref = right_hand_side(&problem, &params, w * h);
            assert!(b_fast.iter().zip(&b_ref).all(|(a, b)| (a - b).abs() < 1e-5));
            let fast = solve(&problem, &params, &NoProgress).unwrap();
            let reference = solve_general(&problem, &params, w * h, &NoProgress).unwrap();
            assert!(
                fast.relative_residual <= 1e-7,
                "{} after {} (reference {} after {}) {params:?}",
                fast.relative_residual,
                fast.iterations,
                reference.relative_residual,
                reference.iterations
            );
            let err = fast
                .values
                .iter()
                .zip(&reference.values)
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max);
            assert!(err < 1e-3, "max difference {err} ({params:?})");
            // Fixed and outside cells keep their values.
            for i in 0..w * h {
                if kind[i] != CellKind::Unknown {
                    assert_eq!(fast.values[i], init[i]);
                }
            }
        }
    }

    #[test]
    fn each_floating_region_keeps_the_mean_of_its_own_initial_guess() {
        let (w, h) = (67usize, 41usize);
        let (kind, g, init) = ragged_problem(w, h, false);
        let params = PoissonParams {
            tolerance: 1e-7,
            max_iterations: 2000,
            ..Default::default()
        };
        let sol = solve(
            &PoissonProblem {
                dims: [w, h, 1],
                kind: &kind,
                guide: [&g[0], &g[1], &[]],
                initial: &init,
            },
            &params,
            &NoProgress,
        )
        .unwrap();
        for upper in [true, false] {
            let cells: Vec<usize> = (0..w * h)
                .filter(|&i| kind[i] == CellKind::Unknown && i % w > 45 && ((i / w) < 22) == upper)
                .collect();
            let mean =
                |v: &[f32]| cells.iter().map(|&i| v[i] as f64).sum::<f64>() / cells.len() as f64;
            let (m0, m1) = (mean(&init), mean(&sol.values));
            assert!((m0 - m1).abs() < 1e-4, "region mean {m1} vs initial {m0}");
        }
    }

    #[test]
    fn mismatched_sizes_are_reported_not_panicked() {
        let kind = vec![CellKind::Unknown; 4];
        let e = solve(
            &PoissonProblem {
                dims: [2, 2, 1],
                kind: &kind,
                guide: [&[0.0; 3], &[0.0; 4], &[]],
                initial: &[0.0; 4],
            },
            &PoissonParams::default(),
            &NoProgress,
        )
        .unwrap_err();
        assert!(e.to_string().contains("guide[0]"), "{e}");
        let e = solve(
            &PoissonProblem {
                dims: [0, 2, 1],
                kind: &[],
                guide: [&[], &[], &[]],
                initial: &[],
            },
            &PoissonParams::default(),
            &NoProgress,
        )
        .unwrap_err();
        assert!(e.to_string().contains("dims"));
    }
}
