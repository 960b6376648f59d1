//! Block-sparse Levenberg–Marquardt for bundle-adjustment-like problems
//! (thesis §4.3.2.4, eq. 4.11): residual blocks each depend on a few
//! parameter blocks; the damped normal equations are assembled block-sparse
//! (in parallel) and solved by preconditioned conjugate gradients.

use std::collections::HashMap;

use nalgebra::DMatrix;
use rayon::prelude::*;

use super::LmParams;
use crate::progress::{checkpoint, Progress};
use crate::CoreError;

/// A least-squares problem made of residual blocks over parameter blocks.
pub trait BlockProblem: Sync {
    /// Size of every parameter block.
    fn block_sizes(&self) -> &[usize];
    /// Number of residual blocks.
    fn residual_block_count(&self) -> usize;
    /// The parameter blocks residual block `k` depends on (distinct indices).
    fn blocks_of(&self, k: usize) -> &[usize];
    /// Residuals of block `k`; `values[i]` holds parameter block `blocks_of(k)[i]`.
    fn residuals(&self, k: usize, values: &[&[f64]], out: &mut Vec<f64>);
    /// Jacobians of block `k`: `out[i]` receives the row-major
    /// `residuals × block size` derivative with respect to `blocks_of(k)[i]`.
    /// Return `false` (the default) to use forward differences.
    fn jacobians(&self, _k: usize, _values: &[&[f64]], _out: &mut [Vec<f64>]) -> bool {
        false
    }
    /// Parameter blocks held constant (gauge fixing, e.g. the reference frame).
    fn is_fixed(&self, _block: usize) -> bool {
        false
    }
}

/// One evaluated residual block (returned for inspection by callers).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ResidualBlock {
    pub blocks: Vec<usize>,
    pub residuals: Vec<f64>,
    pub jacobians: Vec<Vec<f64>>,
}

/// Result of [`sparse_levenberg_marquardt`].
#[derive(Debug, Clone, PartialEq)]
pub struct SparseLmReport {
    /// All parameter blocks concatenated.
    pub x: Vec<f64>,
    pub initial_cost: f64,
    pub final_cost: f64,
    pub iterations: usize,
    /// Conjugate-gradient iterations over all LM steps.
    pub cg_iterations: usize,
    pub converged: bool,
}

struct Layout {
    offsets: Vec<usize>,
    sizes: Vec<usize>,
    /// Index of each block among the free blocks (None when fixed).
    free: Vec<Option<usize>>,
    free_blocks: Vec<usize>,
    /// Unique off-diagonal pairs (a < b, both free) and where their data starts.
    pairs: Vec<(usize, usize)>,
    pair_index: HashMap<(usize, usize), usize>,
    pair_offsets: Vec<usize>,
    diag_offsets: Vec<usize>,
    total: usize,
}

impl Layout {
    fn new(problem: &dyn BlockProblem) -> Result<Self, CoreError> {
        let sizes = problem.block_sizes().to_vec();
        let mut offsets = Vec::with_capacity(sizes.len());
        let mut acc = 0;
        for s in &sizes {
            offsets.push(acc);
            acc += s;
        }
        let mut free = vec![None; sizes.len()];
        let mut free_blocks = Vec::new();
        for (b, slot) in free.iter_mut().enumerate() {
            if !problem.is_fixed(b) {
                *slot = Some(free_blocks.len());
                free_blocks.push(b);
            }
        }
        let mut pair_index = HashMap::new();
        let mut pairs = Vec::new();
        for k in 0..problem.residual_block_count() {
            let bl = problem.blocks_of(k);
            for &b in bl {
                if b >= sizes.len() {
                    return Err(CoreError::invalid(
                        format!("blocks_of({k})"),
                        format!("indices < {}", sizes.len()),
                        b,
                    ));
                }
            }
            for (i, &a) in bl.iter().enumerate() {
                for &b in &bl[i + 1..] {
                    if free[a].is_none() || free[b].is_none() || a == b {
                        continue;
                    }
                    let key = (a.min(b), a.max(b));
                    if let std::collections::hash_map::Entry::Vacant(e) = pair_index.entry(key) {
                        e.insert(pairs.len());
                        pairs.push(key);
                    }
                }
            }
        }
        let mut total = 0;
        let mut diag_offsets = vec![0; sizes.len()];
        for &b in &free_blocks {
            diag_offsets[b] = total;
            total += sizes[b] * sizes[b];
        }
        let mut pair_offsets = Vec::with_capacity(pairs.len());
        for &(a, b) in &pairs {
            pair_offsets.push(total);
            total += sizes[a] * sizes[b];
        }
        Ok(Self {
            offsets,
            sizes,
            free,
            free_blocks,
            pairs,
            pair_index,
            pair_offsets,
            diag_offsets,
            total,
        })
    }

    fn n(&self) -> usize {
        self.offsets
            .last()
            .map_or(0, |o| o + self.sizes[self.sizes.len() - 1])
    }
}

/// Evaluate residual block `k` (and its Jacobians when asked).
fn eval_block(
    problem: &dyn BlockProblem,
    layout: &Layout,
    x: &[f64],
    k: usize,
    with_jac: bool,
    out: &mut ResidualBlock,
) {
    let bl = problem.blocks_of(k);
    let values: Vec<&[f64]> = bl
        .iter()
        .map(|&b| &x[layout.offsets[b]..layout.offsets[b] + layout.sizes[b]])
        .collect();
    out.blocks.clear();
    out.blocks.extend_from_slice(bl);
    problem.residuals(k, &values, &mut out.residuals);
    if !with_jac {
        return;
    }
    let m = out.residuals.len();
    out.jacobians.resize(bl.len(), Vec::new());
    for (i, &b) in bl.iter().enumerate() {
        out.jacobians[i].clear();
        out.jacobians[i].resize(m * layout.sizes[b], 0.0);
    }
    if problem.jacobians(k, &values, &mut out.jacobians) {
        return;
    }
    // Forward differences, perturbing one parameter of one block at a time.
    let mut owned: Vec<Vec<f64>> = values.iter().map(|v| v.to_vec()).collect();
    let mut rp = Vec::with_capacity(m);
    for i in 0..bl.len() {
        let s = layout.sizes[bl[i]];
        for j in 0..s {
            let orig = owned[i][j];
            let h = 1e-7 * orig.abs().max(1e-3);
            owned[i][j] = orig + h;
            let refs: Vec<&[f64]> = owned.iter().map(|v| v.as_slice()).collect();
            problem.residuals(k, &refs, &mut rp);
            owned[i][j] = orig;
            for (r, (a, b)) in rp.iter().zip(&out.residuals).enumerate().take(m) {
                out.jacobians[i][r * s + j] = (a - b) / h;
            }
        }
    }
}

fn total_cost(problem: &dyn BlockProblem, layout: &Layout, x: &[f64]) -> f64 {
    (0..problem.residual_block_count())
        .into_par_iter()
        .map_init(ResidualBlock::default, |rb, k| {
            eval_block(problem, layout, x, k, false, rb);
            rb.residuals.iter().map(|r| r * r).sum::<f64>()
        })
        .sum::<f64>()
        * 0.5
}

/// `JᵀJ` (block data laid out as in `Layout`), `Jᵀr` and the cost.
fn assemble(problem: &dyn BlockProblem, layout: &Layout, x: &[f64]) -> (Vec<f64>, Vec<f64>, f64) {
    let nb = problem.residual_block_count();
    let n = layout.n();
    let chunk = (nb / (4 * rayon::current_num_threads().max(1))).max(64);
    let ks: Vec<usize> = (0..nb).collect();
    let parts: Vec<(Vec<f64>, Vec<f64>, f64)> = ks
        .par_chunks(chunk)
        .map(|ks| {
            let mut h = vec![0.0; layout.total];
            let mut g = vec![0.0; n];
            let mut cost = 0.0;
            let mut rb = ResidualBlock::default();
            for &k in ks {
                eval_block(problem, layout, x, k, true, &mut rb);
                let m = rb.residuals.len();
                cost += rb.residuals.iter().map(|r| r * r).sum::<f64>();
                for (i, &a) in rb.blocks.iter().enumerate() {
                    if layout.free[a].is_none() {
                        continue;
                    }
                    let sa = layout.sizes[a];
                    let ja = &rb.jacobians[i];
                    let ga = &mut g[layout.offsets[a]..layout.offsets[a] + sa];
                    for r in 0..m {
                        for p in 0..sa {
                            ga[p] += ja[r * sa + p] * rb.residuals[r];
                        }
                    }
                    let d = layout.diag_offsets[a];
                    for p in 0..sa {
                        for q in 0..sa {
                            let mut s = 0.0;
                            for r in 0..m {
                                s += ja[r * sa + p] * ja[r * sa + q];
                            }
                            h[d + p * sa + q] += s;
                        }
                    }
                    for (jdx, &b) in rb.blocks.iter().enumerate() {
                        if b <= a || layout.free[b].is_none() {
                            continue;
                        }
                        let Some(&pi) = layout.pair_index.get(&(a, b)) else {
                            continue;
                        };
                        let sb = layout.sizes[b];
                        let jb = &rb.jacobians[jdx];
                        let o = layout.pair_offsets[pi];
                        for p in 0..sa {
                            for q in 0..sb {
                                let mut s = 0.0;
                                for r in 0..m {
                                    s += ja[r * sa + p] * jb[r * sb + q];
                                }
                                h[o + p * sb + q] += s;
                            }
                        }
                    }
                }
            }
            (h, g, cost)
        })
        .collect();
    let mut h = vec![0.0; layout.total];
    let mut g = vec![0.0; n];
    let mut cost = 0.0;
    for (ph, pg, pc) in parts {
        for (a, b) in h.iter_mut().zip(&ph) {
            *a += b;
        }
        for (a, b) in g.iter_mut().zip(&pg) {
            *a += b;
        }
        cost += pc;
    }
    (h, g, 0.5 * cost)
}

/// `y = (JᵀJ + λ·diag(JᵀJ)) v` over the free blocks.
fn apply_normal(layout: &Layout, h: &[f64], lambda: f64, v: &[f64], y: &mut [f64]) {
    y.iter_mut().for_each(|e| *e = 0.0);
    for &a in &layout.free_blocks {
        let (s, o, d) = (layout.sizes[a], layout.offsets[a], layout.diag_offsets[a]);
        for p in 0..s {
            let mut acc = 0.0;
            for q in 0..s {
                acc += h[d + p * s + q] * v[o + q];
            }
            acc += lambda * h[d + p * s + p].max(1e-12) * v[o + p];
            y[o + p] += acc;
        }
    }
    for (pi, &(a, b)) in layout.pairs.iter().enumerate() {
        let (sa, sb) = (layout.sizes[a], layout.sizes[b]);
        let (oa, ob) = (layout.offsets[a], layout.offsets[b]);
        let m = &h[layout.pair_offsets[pi]..layout.pair_offsets[pi] + sa * sb];
        for p in 0..sa {
            let mut acc = 0.0;
            for q in 0..sb {
                acc += m[p * sb + q] * v[ob + q];
                y[ob + q] += m[p * sb + q] * v[oa + p];
            }
            y[oa + p] += acc;
        }
    }
}

/// Solve the damped normal equations by block-Jacobi preconditioned CG.
fn solve_pcg(
    layout: &Layout,
    h: &[f64],
    g: &[f64],
    lambda: f64,
    max_iter: usize,
) -> (Vec<f64>, usize) {
    let n = g.len();
    // Preconditioner: inverse of each damped diagonal block.
    let precond: Vec<Option<DMatrix<f64>>> = layout
        .free_blocks
        .iter()
        .map(|&a| {
            let (s, d) = (layout.sizes[a], layout.diag_offsets[a]);
            let mut m = DMatrix::from_row_slice(s, s, &h[d..d + s * s]);
            for p in 0..s {
                m[(p, p)] += lambda * m[(p, p)].max(1e-12) + 1e-12;
            }
            m.cholesky().map(|c| c.inverse())
        })
        .collect();
    let apply_prec = |r: &[f64], z: &mut [f64]| {
        z.iter_mut().for_each(|e| *e = 0.0);
        for (fi, &a) in layout.free_blocks.iter().enumerate() {
            let (s, o) = (layout.sizes[a], layout.offsets[a]);
            match &precond[fi] {
                Some(inv) => {
                    for p in 0..s {
                        let mut acc = 0.0;
                        for q in 0..s {
                            acc += inv[(p, q)] * r[o + q];
                        }
                        z[o + p] = acc;
                    }
                }
                None => z[o..o + s].copy_from_slice(&r[o..o + s]),
            }
        }
    };
    let mut x = vec![0.0; n];
    // Right-hand side -g restricted to free blocks.
    let mut r = vec![0.0; n];
    for &a in &layout.free_blocks {
        let (s, o) = (layout.sizes[a], layout.offsets[a]);
        for p in o..o + s {
            r[p] = -g[p];
        }
    }
    let b_norm = r.iter().map(|v| v * v).sum::<f64>().sqrt();
    if b_norm == 0.0 {
        return (x, 0);
    }
    let mut z = vec![0.0; n];
    apply_prec(&r, &mut z);
    let mut p = z.clone();
    let mut rz: f64 = r.iter().zip(&z).map(|(a, b)| a * b).sum();
    let mut ap = vec![0.0; n];
    let mut it = 0;
    while it < max_iter {
        it += 1;
        apply_normal(layout, h, lambda, &p, &mut ap);
        let pap: f64 = p.iter().zip(&ap).map(|(a, b)| a * b).sum();
        if pap <= 0.0 || !pap.is_finite() {
            break;
        }
        let alpha = rz / pap;
        for i in 0..n {
            x[i] += alpha * p[i];
            r[i] -= alpha * ap[i];
        }
        let rn = r.iter().map(|v| v * v).sum::<f64>().sqrt();
        if rn <= 1e-10 * b_norm {
            break;
        }
        apply_prec(&r, &mut z);
        let rz_new: f64 = r.iter().zip(&z).map(|(a, b)| a * b).sum();
        let beta = rz_new / rz;
        rz = rz_new;
        for i in 0..n {
            p[i] = z[i] + beta * p[i];
        }
    }
    (x, it)
}

/// Minimise `½ Σ_k ‖r_k‖²` over all non-fixed parameter blocks from `x0`
/// (all blocks concatenated). Reports progress per LM iteration and honours
/// cancellation.
pub fn sparse_levenberg_marquardt(
    problem: &dyn BlockProblem,
    x0: Vec<f64>,
    params: &LmParams,
    progress: &dyn Progress,
) -> Result<SparseLmReport, CoreError> {
    params.validate()?;
    let layout = Layout::new(problem)?;
    let n = layout.n();
    if x0.len() != n {
        return Err(CoreError::invalid("x0.len()", n.to_string(), x0.len()));
    }
    if x0.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::invalid("x0", "finite values", "NaN or infinity"));
    }
    let mut x = x0;
    let (mut h, mut g, mut cost) = assemble(problem, &layout, &x);
    if !cost.is_finite() {
        return Err(CoreError::invalid(
            "x0",
            "a point with finite residuals",
            "NaN/inf residuals",
        ));
    }
    let initial_cost = cost;
    let mut lambda = params.initial_lambda.max(1e-9);
    let mut nu = 2.0;
    let mut iterations = 0;
    let mut cg_total = 0;
    let mut converged = false;
    let cg_max = (2 * n).clamp(50, 2000);
    while iterations < params.max_iterations {
        checkpoint(progress)?;
        iterations += 1;
        progress.report(
            "bundle adjustment",
            iterations as f64 / params.max_iterations as f64,
            &format!("cost {cost:.4e}"),
        );
        let (step, cg) = solve_pcg(&layout, &h, &g, lambda, cg_max);
        cg_total += cg;
        let x_try: Vec<f64> = x.iter().zip(&step).map(|(a, b)| a + b).collect();
        let cost_try = total_cost(problem, &layout, &x_try);
        if cost_try.is_finite() && cost_try < cost {
            let rel = (cost - cost_try) / cost.max(1e-300);
            let step_norm = step.iter().map(|v| v * v).sum::<f64>().sqrt();
            let x_norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
            x = x_try;
            let (h2, g2, c2) = assemble(problem, &layout, &x);
            h = h2;
            g = g2;
            cost = c2;
            lambda = (lambda / 3.0).max(1e-12);
            nu = 2.0;
            if rel < params.cost_tolerance
                || step_norm <= params.step_tolerance * (x_norm + params.step_tolerance)
            {
                converged = true;
                break;
            }
        } else {
            lambda *= nu;
            nu *= 2.0;
            if lambda > 1e16 {
                converged = true;
                break;
            }
        }
    }
    Ok(SparseLmReport {
        x,
        initial_cost,
        final_cost: cost,
        iterations,
        cg_iterations: cg_total,
        converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::NoProgress;

    /// Points on a line connected by springs: x_i - x_j = d_ij, x_0 fixed.
    struct Chain {
        sizes: Vec<usize>,
        edges: Vec<[usize; 2]>,
        target: Vec<f64>,
        analytic: bool,
    }

    impl BlockProblem for Chain {
        fn block_sizes(&self) -> &[usize] {
            &self.sizes
        }
        fn residual_block_count(&self) -> usize {
            self.edges.len()
        }
        fn blocks_of(&self, k: usize) -> &[usize] {
            &self.edges[k]
        }
        fn residuals(&self, k: usize, v: &[&[f64]], out: &mut Vec<f64>) {
            let [i, j] = self.edges[k];
            out.clear();
            // Non-linear: a quadratic in the difference.
            let d = v[0][0] - v[1][0];
            let t = self.target[i] - self.target[j];
            out.push(d * d * d - t * t * t);
            out.push(v[0][1] - v[1][1] - (self.target[i] - self.target[j]) * 2.0);
        }
        fn jacobians(&self, _k: usize, v: &[&[f64]], out: &mut [Vec<f64>]) -> bool {
            if !self.analytic {
                return false;
            }
            let d = v[0][0] - v[1][0];
            out[0].copy_from_slice(&[3.0 * d * d, 0.0, 0.0, 1.0]);
            out[1].copy_from_slice(&[-3.0 * d * d, 0.0, 0.0, -1.0]);
            true
        }
        fn is_fixed(&self, b: usize) -> bool {
            b == 0
        }
    }

    #[test]
    fn a_loop_of_constraints_is_solved_to_the_exact_configuration() {
        let n = 30;
        let target: Vec<f64> = (0..n)
            .map(|i| (i as f64 * 0.7).sin() * 3.0 + i as f64)
            .collect();
        let mut edges: Vec<[usize; 2]> = (1..n).map(|i| [i, i - 1]).collect();
        edges.push([n - 1, 0]);
        edges.push([15, 3]);
        for analytic in [true, false] {
            let p = Chain {
                sizes: vec![2; n],
                edges: edges.clone(),
                target: target.clone(),
                analytic,
            };
            // Start: block 0 at the truth (it is fixed), others perturbed.
            let mut x0 = Vec::new();
            for (i, t) in target.iter().enumerate() {
                let e = if i == 0 {
                    0.0
                } else {
                    0.3 * ((i * 7) % 5) as f64 - 0.6
                };
                x0.push(t + e);
                x0.push(2.0 * t - e);
            }
            let rep =
                sparse_levenberg_marquardt(&p, x0, &LmParams::default(), &NoProgress).unwrap();
            for (i, t) in target.iter().enumerate() {
                assert!(
                    (rep.x[2 * i] - t).abs() < 1e-6,
                    "{analytic} {i}: {} vs {t}",
                    rep.x[2 * i]
                );
                assert!((rep.x[2 * i + 1] - 2.0 * t).abs() < 1e-6);
            }
            assert!(rep.final_cost < 1e-12);
        }
    }

    #[test]
    fn wrong_start_length_is_rejected() {
        let p = Chain {
            sizes: vec![2; 3],
            edges: vec![[1, 0]],
            target: vec![0.0; 3],
            analytic: true,
        };
        assert!(
            sparse_levenberg_marquardt(&p, vec![0.0; 5], &LmParams::default(), &NoProgress)
                .is_err()
        );
    }
}
