//! The 2D (image) solver behind [`super::solve`]: conjugate gradients
//! preconditioned by one aggregation-multigrid V-cycle, laid out on the image
//! grid (thesis §4.3.3's gradient-domain compositing is this case).
//!
//! The hierarchy is the same Galerkin `Pᵀ A P` aggregation as
//! [`super::multigrid`] (2×2 aggregates, exact for any mask), but every pass
//! works on contiguous rows: a 5-point stencil with per-edge weights, no
//! per-cell index arithmetic, rows in parallel. The smoother is red–black
//! Gauss–Seidel (red then black before the coarse correction, black then red
//! after, so the V-cycle stays symmetric), computed as half-sweeps from one
//! buffer into another so rows can be updated in parallel. All work buffers
//! are allocated once per solve.

use rayon::prelude::*;

use super::{CellKind, PoissonParams, PoissonProblem};
use crate::progress::{checkpoint, Progress};
use crate::CoreError;

const PRE_SWEEPS: usize = 1;
const COARSEST_CELLS: usize = 64;
const COARSEST_SWEEPS: usize = 40;
/// Piecewise-constant aggregation under-corrects smooth errors; a scaled
/// coarse correction restores most of the convergence.
const COARSE_SCALE: f32 = 1.6;
/// Rows per parallel task.
const MIN_ROWS: usize = 16;

/// One level: `(A x)_i = diag_i x_i − Σ_edges w x_nb` over unknown cells.
struct Level {
    w: usize,
    h: usize,
    diag: Vec<f32>,
    /// `1 / diag` at unknown cells with a positive diagonal, else 0.
    inv: Vec<f32>,
    /// 1 at unknown cells, 0 elsewhere.
    mask: Vec<f32>,
    /// Weight of the edge `(x, y) — (x+1, y)` (zero unless both are unknown).
    ex: Vec<f32>,
    /// Weight of the edge `(x, y) — (x, y+1)`.
    ey: Vec<f32>,
    /// `w` zeros (stand-in for the rows past the top and bottom).
    zero_row: Vec<f32>,
}

/// Work buffers of one level.
struct Scratch {
    x: Vec<f32>,
    t: Vec<f32>,
    b: Vec<f32>,
}

impl Level {
    fn finish(
        w: usize,
        h: usize,
        diag: Vec<f32>,
        mask: Vec<f32>,
        ex: Vec<f32>,
        ey: Vec<f32>,
    ) -> Level {
        let inv = diag
            .iter()
            .zip(&mask)
            .map(|(&d, &m)| if m > 0.0 && d > 0.0 { 1.0 / d } else { 0.0 })
            .collect();
        Level {
            w,
            h,
            diag,
            inv,
            mask,
            ex,
            ey,
            zero_row: vec![0.0; w],
        }
    }

    fn fine(p: &PoissonProblem, params: &PoissonParams) -> Level {
        let [w, h, _] = p.dims;
        let n = w * h;
        let [wx, wy, _] = params.axis_weights;
        let (wx, wy) = (if w > 1 { wx } else { 0.0 }, if h > 1 { wy } else { 0.0 });
        let mut diag = vec![0f32; n];
        let mut ex = vec![0f32; n];
        let mut ey = vec![0f32; n];
        let mask: Vec<f32> = p
            .kind
            .par_iter()
            .map(|k| if *k == CellKind::Unknown { 1.0 } else { 0.0 })
            .collect();
        let k = p.kind;
        diag.par_chunks_mut(w)
            .zip(ex.par_chunks_mut(w))
            .zip(ey.par_chunks_mut(w))
            .enumerate()
            .with_min_len(MIN_ROWS)
            .for_each(|(y, ((dr, exr), eyr))| {
                for x in 0..w {
                    let i = y * w + x;
                    if k[i] != CellKind::Unknown {
                        continue;
                    }
                    let mut d = params.anchor_weight;
                    if x + 1 < w && k[i + 1] != CellKind::Outside {
                        d += wx;
                        if k[i + 1] == CellKind::Unknown {
                            exr[x] = wx;
                        }
                    }
                    if x > 0 && k[i - 1] != CellKind::Outside {
                        d += wx;
                    }
                    if y + 1 < h && k[i + w] != CellKind::Outside {
                        d += wy;
                        if k[i + w] == CellKind::Unknown {
                            eyr[x] = wy;
                        }
                    }
                    if y > 0 && k[i - w] != CellKind::Outside {
                        d += wy;
                    }
                    // An unknown cell with no edges and no anchor is singular; a
                    // unit diagonal keeps it at its initial value.
                    dr[x] = if d > 0.0 { d } else { 1.0 };
                }
            });
        Level::finish(w, h, diag, mask, ex, ey)
    }

    /// Galerkin coarsening with 2×2 aggregates, one coarse row per task.
    fn coarsen(&self) -> Level {
        let (w, h) = (self.w, self.h);
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        let cn = cw * ch;
        let mut diag = vec![0f32; cn];
        let mut mask = vec![0f32; cn];
        let mut ex = vec![0f32; cn];
        let mut ey = vec![0f32; cn];
        diag.par_chunks_mut(cw)
            .zip(mask.par_chunks_mut(cw))
            .zip(ex.par_chunks_mut(cw).zip(ey.par_chunks_mut(cw)))
            .enumerate()
            .with_min_len(MIN_ROWS / 2)
            .for_each(|(cy, ((dr, mr), (exr, eyr)))| {
                for y in [2 * cy, 2 * cy + 1] {
                    if y >= h {
                        continue;
                    }
                    for x in 0..w {
                        let i = y * w + x;
                        if self.mask[i] == 0.0 {
                            continue;
                        }
                        let px = x / 2;
                        mr[px] = 1.0;
                        dr[px] += self.diag[i];
                        let (a, b) = (self.ex[i], self.ey[i]);
                        if x % 2 == 0 {
                            dr[px] -= 2.0 * a;
                        } else {
                            exr[px] += a;
                        }
                        if y % 2 == 0 {
                            dr[px] -= 2.0 * b;
                        } else {
                            eyr[px] += b;
                        }
                    }
                }
            });
        Level::finish(cw, ch, diag, mask, ex, ey)
    }

    fn len(&self) -> usize {
        self.w * self.h
    }

    /// `nb = Σ_edges w · x_nb` for the cells of row `y`.
    #[inline]
    fn neighbours(&self, x: &[f32], y: usize, nb: &mut [f32]) {
        let w = self.w;
        let r = y * w;
        let (xr, exr) = (&x[r..r + w], &self.ex[r..r + w]);
        nb.fill(0.0);
        if w > 1 {
            for ((o, e), v) in nb[..w - 1].iter_mut().zip(exr).zip(&xr[1..]) {
                *o += e * v;
            }
            for ((o, e), v) in nb[1..].iter_mut().zip(exr).zip(xr) {
                *o += e * v;
            }
        }
        if y + 1 < self.h {
            let (eyr, xd) = (&self.ey[r..r + w], &x[r + w..r + 2 * w]);
            for ((o, e), v) in nb.iter_mut().zip(eyr).zip(xd) {
                *o += e * v;
            }
        }
        if y > 0 {
            let (eyu, xu) = (&self.ey[r - w..r], &x[r - w..r]);
            for ((o, e), v) in nb.iter_mut().zip(eyu).zip(xu) {
                *o += e * v;
            }
        }
    }

    /// `out = A x` (zero outside the unknowns); returns `x · A x`.
    fn apply(&self, x: &[f32], out: &mut [f32]) -> f64 {
        let w = self.w;
        out.par_chunks_mut(w)
            .enumerate()
            .with_min_len(MIN_ROWS)
            .map_init(
                || vec![0f32; w],
                |nb, (y, o)| {
                    self.neighbours(x, y, nb);
                    let r = y * w;
                    let xr = &x[r..r + w];
                    let rows = self.diag[r..r + w].iter().zip(xr).zip(nb.iter());
                    for (o, ((d, v), s)) in o.iter_mut().zip(rows) {
                        *o = d * v - s;
                    }
                    dot_seq(xr, o)
                },
            )
            .sum()
    }

    /// `out = b − A x`.
    fn residual(&self, x: &[f32], b: &[f32], out: &mut [f32]) {
        let _ = self.apply(x, out);
        out.par_iter_mut().zip(b).for_each(|(o, b)| *o = b - *o);
    }

    /// Gauss–Seidel on the cells of one colour (`(x + y) % 2 == colour`),
    /// reading `src` and writing every cell of `dst` (the other colour is
    /// copied). Only cells of the other colour are read, so rows are
    /// independent.
    fn half_sweep(&self, src: &[f32], b: &[f32], dst: &mut [f32], colour: usize) {
        let (w, h) = (self.w, self.h);
        dst.par_chunks_mut(w)
            .enumerate()
            .with_min_len(MIN_ROWS)
            .for_each(|(y, o)| {
                let r = y * w;
                let (xr, exr) = (&src[r..r + w], &self.ex[r..r + w]);
                let (inv, br) = (&self.inv[r..r + w], &b[r..r + w]);
                let zero = &self.zero_row[..w];
                let (eyd, xd) = if y + 1 < h {
                    (&self.ey[r..r + w], &src[r + w..r + 2 * w])
                } else {
                    (zero, zero)
                };
                let (eyu, xu) = if y > 0 {
                    (&self.ey[r - w..r], &src[r - w..r])
                } else {
                    (zero, zero)
                };
                o.copy_from_slice(xr);
                let vertical = |k: usize| eyd[k] * xd[k] + eyu[k] * xu[k];
                let first = (colour + y) % 2;
                let mut k = first;
                if k == 0 {
                    let right = if w > 1 { exr[0] * xr[1] } else { 0.0 };
                    o[0] = inv[0] * (br[0] + right + vertical(0));
                    k = 2;
                }
                while k + 1 < w {
                    let s = exr[k] * xr[k + 1] + exr[k - 1] * xr[k - 1] + vertical(k);
                    o[k] = inv[k] * (br[k] + s);
                    k += 2;
                }
                if k < w {
                    // k == w - 1 ≥ 1: no right neighbour.
                    o[k] = inv[k] * (br[k] + exr[k - 1] * xr[k - 1] + vertical(k));
                }
            });
    }

    /// Sequential symmetric Gauss–Seidel for the (tiny) coarsest level.
    fn symmetric_gs(&self, x: &mut [f32], b: &[f32]) {
        let w = self.w;
        let n = self.len();
        let relax = |x: &mut [f32], i: usize| {
            let mut s = b[i];
            if i + 1 < n {
                s += self.ex[i] * x[i + 1];
            }
            if i >= 1 {
                s += self.ex[i - 1] * x[i - 1];
            }
            if i + w < n {
                s += self.ey[i] * x[i + w];
            }
            if i >= w {
                s += self.ey[i - w] * x[i - w];
            }
            x[i] = self.inv[i] * s;
        };
        for i in 0..n {
            relax(x, i);
        }
        for i in (0..n).rev() {
            relax(x, i);
        }
    }
}

struct Hierarchy {
    levels: Vec<Level>,
    scratch: Vec<Scratch>,
}

impl Hierarchy {
    fn build(p: &PoissonProblem, params: &PoissonParams) -> Hierarchy {
        let mut levels = vec![Level::fine(p, params)];
        loop {
            let last = &levels[levels.len() - 1];
            if last.len() <= COARSEST_CELLS || (last.w == 1 && last.h == 1) {
                break;
            }
            let next = last.coarsen();
            levels.push(next);
        }
        let scratch = levels
            .iter()
            .map(|l| Scratch {
                x: vec![0f32; l.len()],
                t: vec![0f32; l.len()],
                b: vec![0f32; l.len()],
            })
            .collect();
        Hierarchy { levels, scratch }
    }

    /// `z ≈ A⁻¹ r` by one V-cycle (the vectors are swapped in, not copied).
    fn precondition(&mut self, r: &mut Vec<f32>, z: &mut Vec<f32>) {
        std::mem::swap(r, &mut self.scratch[0].b);
        self.vcycle(0);
        std::mem::swap(r, &mut self.scratch[0].b);
        std::mem::swap(z, &mut self.scratch[0].x);
    }

    /// V-cycle on level `l`: solves into `scratch[l].x` from `scratch[l].b`.
    fn vcycle(&mut self, l: usize) {
        let lev = &self.levels[l];
        let s = &mut self.scratch[l];
        s.x.fill(0.0);
        if l + 1 == self.levels.len() {
            for _ in 0..COARSEST_SWEEPS {
                lev.symmetric_gs(&mut s.x, &s.b);
            }
            return;
        }
        for _ in 0..PRE_SWEEPS {
            lev.half_sweep(&s.x, &s.b, &mut s.t, 0);
            lev.half_sweep(&s.t, &s.b, &mut s.x, 1);
        }
        lev.residual(&s.x, &s.b, &mut s.t);
        // Restrict: the coarse right-hand side sums each 2×2 aggregate.
        let (w, h) = (lev.w, lev.h);
        let (head, tail) = self.scratch.split_at_mut(l + 1);
        let (fine, coarse) = (&mut head[l], &mut tail[0]);
        let cw = w.div_ceil(2);
        let t = &fine.t;
        coarse
            .b
            .par_chunks_mut(cw)
            .enumerate()
            .with_min_len(MIN_ROWS / 2)
            .for_each(|(cy, cb)| {
                cb.fill(0.0);
                for y in [2 * cy, 2 * cy + 1] {
                    if y >= h {
                        continue;
                    }
                    let row = &t[y * w..y * w + w];
                    for (x, v) in row.iter().enumerate() {
                        cb[x / 2] += v;
                    }
                }
            });
        self.vcycle(l + 1);
        let lev = &self.levels[l];
        let (head, tail) = self.scratch.split_at_mut(l + 1);
        let (fine, coarse) = (&mut head[l], &tail[0]);
        let cx = &coarse.x;
        fine.x
            .par_chunks_mut(w)
            .enumerate()
            .with_min_len(MIN_ROWS)
            .for_each(|(y, xr)| {
                let crow = &cx[(y / 2) * cw..(y / 2) * cw + cw];
                let m = &lev.mask[y * w..y * w + w];
                for (x, (v, m)) in xr.iter_mut().zip(m).enumerate() {
                    *v += COARSE_SCALE * m * crow[x / 2];
                }
            });
        let s = &mut self.scratch[l];
        for _ in 0..PRE_SWEEPS {
            lev.half_sweep(&s.x, &s.b, &mut s.t, 1);
            lev.half_sweep(&s.t, &s.b, &mut s.x, 0);
        }
    }
}

/// `a · b` in f64 with independent lanes so the reduction vectorises.
fn dot_seq(a: &[f32], b: &[f32]) -> f64 {
    const L: usize = 8;
    let mut acc = [0f64; L];
    for (a, b) in a.chunks_exact(L).zip(b.chunks_exact(L)) {
        for l in 0..L {
            acc[l] += a[l] as f64 * b[l] as f64;
        }
    }
    let tail = a.len() - a.len() % L;
    let rest: f64 = a[tail..]
        .iter()
        .zip(&b[tail..])
        .map(|(x, y)| *x as f64 * *y as f64)
        .sum();
    acc.iter().sum::<f64>() + rest
}

const CHUNK: usize = 1 << 14;

fn dot(a: &[f32], b: &[f32]) -> f64 {
    a.par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(a, b)| dot_seq(a, b))
        .sum()
}

/// Solve a 2D problem (`dims[2] == 1`) whose normal-equation right-hand side
/// is `b`; returns the values, the iterations and the relative residual.
pub(super) fn solve(
    problem: &PoissonProblem,
    params: &PoissonParams,
    b: &[f32],
    progress: &dyn Progress,
) -> Result<(Vec<f32>, usize, f64), CoreError> {
    let n = b.len();
    let mut hier = Hierarchy::build(problem, params);
    let mut x: Vec<f32> = problem.initial.to_vec();
    let b_norm = dot(b, b).sqrt().max(1e-30);
    let mut r = vec![0f32; n];
    // r = b − A x over the unknowns (zero elsewhere: b and A x vanish there).
    hier.levels[0].residual(&x, b, &mut r);
    let mut rel = dot(&r, &r).sqrt() / b_norm;
    let any_unknown = problem.kind.contains(&CellKind::Unknown);
    if !any_unknown || rel <= params.tolerance {
        return Ok((x, 0, rel));
    }
    let mut z = vec![0f32; n];
    hier.precondition(&mut r, &mut z);
    let mut d = z.clone();
    let mut ad = vec![0f32; n];
    let mut rz = dot(&r, &z);
    let mut iterations = 0;
    while iterations < params.max_iterations {
        iterations += 1;
        let dad = hier.levels[0].apply(&d, &mut ad);
        if dad.is_nan() || dad <= 0.0 {
            break;
        }
        let alpha = (rz / dad) as f32;
        // One pass: x += α d, r −= α A d, keep the old r in `ad` (for
        // Polak–Ribière) and accumulate ‖r‖². d and A d vanish outside the
        // unknowns, so fixed and outside cells are left untouched.
        let rr: f64 = x
            .par_chunks_mut(CHUNK)
            .zip(d.par_chunks(CHUNK))
            .zip(r.par_chunks_mut(CHUNK).zip(ad.par_chunks_mut(CHUNK)))
            .map(|((x, d), (r, a))| {
                for (x, d) in x.iter_mut().zip(d) {
                    *x += alpha * d;
                }
                for (r, a) in r.iter_mut().zip(a.iter_mut()) {
                    let old = *r;
                    *r -= alpha * *a;
                    *a = old;
                }
                dot_seq(r, r)
            })
            .sum();
        rel = rr.sqrt() / b_norm;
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
        hier.precondition(&mut r, &mut z);
        // Polak–Ribière β tolerates the float non-symmetry of the preconditioner.
        let (rz_new, rold_z) = r
            .par_chunks(CHUNK)
            .zip(ad.par_chunks(CHUNK))
            .zip(z.par_chunks(CHUNK))
            .map(|((r, a), z)| (dot_seq(r, z), dot_seq(a, z)))
            .reduce(|| (0.0, 0.0), |p, q| (p.0 + q.0, p.1 + q.1));
        let beta = ((rz_new - rold_z) / rz).max(0.0) as f32;
        rz = rz_new;
        d.par_iter_mut()
            .zip(&z)
            .for_each(|(d, z)| *d = z + beta * *d);
    }
    Ok((x, iterations, rel))
}

/// Right-hand side of the normal equations at unknown cells (Dirichlet
/// neighbours and the anchor moved over), row by row.
pub(super) fn right_hand_side(p: &PoissonProblem, params: &PoissonParams) -> Vec<f32> {
    let [w, h, _] = p.dims;
    let [wx, wy, _] = params.axis_weights;
    let (k, f0, gx, gy) = (p.kind, p.initial, p.guide[0], p.guide[1]);
    let mut b = vec![0f32; w * h];
    b.par_chunks_mut(w)
        .enumerate()
        .with_min_len(MIN_ROWS)
        .for_each(|(y, br)| {
            for (x, bi) in br.iter_mut().enumerate() {
                let i = y * w + x;
                if k[i] != CellKind::Unknown {
                    continue;
                }
                let mut acc = params.anchor_weight * f0[i];
                // Edge to the next cell wants f(q) − f(i) = v(i); edge from
                // the previous cell wants f(i) − f(r) = v(r).
                let mut edge = |q: usize, wt: f32, v: f32| {
                    if k[q] != CellKind::Outside {
                        acc += wt * v;
                        if k[q] == CellKind::Fixed {
                            acc += wt * f0[q];
                        }
                    }
                };
                if w > 1 && wx != 0.0 {
                    if x + 1 < w {
                        edge(i + 1, wx, -gx[i]);
                    }
                    if x > 0 {
                        edge(i - 1, wx, gx[i - 1]);
                    }
                }
                if h > 1 && wy != 0.0 {
                    if y + 1 < h {
                        edge(i + w, wy, -gy[i]);
                    }
                    if y > 0 {
                        edge(i - w, wy, gy[i - w]);
                    }
                }
                *bi = acc;
            }
        });
    b
}

/// Shift every 4-connected region of unknowns that touches no fixed cell to
/// the mean of its initial guess (its solution is only defined up to a
/// constant). Regions are labelled with a union–find over rows.
pub(super) fn fix_floating_means(p: &PoissonProblem, params: &PoissonParams, x: &mut [f32]) {
    let [w, h, _] = p.dims;
    let n = w * h;
    let k = p.kind;
    let along_x = w > 1 && params.axis_weights[0] != 0.0;
    let along_y = h > 1 && params.axis_weights[1] != 0.0;
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut anchored = vec![false; n];
    for i in 0..n {
        if k[i] != CellKind::Unknown {
            continue;
        }
        let (cx, cy) = (i % w, i / w);
        let mut touch_fixed = false;
        let mut neighbours = [usize::MAX; 4];
        if along_x {
            if cx > 0 {
                neighbours[0] = i - 1;
            }
            if cx + 1 < w {
                neighbours[1] = i + 1;
            }
        }
        if along_y {
            if cy > 0 {
                neighbours[2] = i - w;
            }
            if cy + 1 < h {
                neighbours[3] = i + w;
            }
        }
        for (j, &q) in neighbours.iter().enumerate() {
            if q == usize::MAX {
                continue;
            }
            match k[q] {
                CellKind::Fixed => touch_fixed = true,
                // Union with the already-visited neighbours (left, up).
                CellKind::Unknown if j % 2 == 0 => {
                    let (a, b) = (find(&mut parent, i), find(&mut parent, q));
                    if a != b {
                        let (lo, hi) = (a.min(b), a.max(b));
                        parent[hi] = lo;
                        anchored[lo] |= anchored[hi];
                    }
                }
                _ => {}
            }
        }
        if touch_fixed {
            let r = find(&mut parent, i);
            anchored[r] = true;
        }
    }
    let mut sum = vec![0f64; 0];
    let mut count = vec![0u32; 0];
    for i in 0..n {
        if k[i] != CellKind::Unknown {
            continue;
        }
        let r = find(&mut parent, i);
        if anchored[r] {
            continue;
        }
        if sum.is_empty() {
            sum = vec![0f64; n];
            count = vec![0u32; n];
        }
        sum[r] += (p.initial[i] - x[i]) as f64;
        count[r] += 1;
    }
    if sum.is_empty() {
        return;
    }
    for i in 0..n {
        if k[i] != CellKind::Unknown {
            continue;
        }
        let r = find(&mut parent, i);
        if !anchored[r] && count[r] > 0 {
            x[i] += (sum[r] / count[r] as f64) as f32;
        }
    }
}
