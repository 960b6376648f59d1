//! Aggregation multigrid for the masked Poisson operator, used as a CG preconditioner.
//!
//! Each level halves every grid axis longer than one. The coarse operator is
//! the Galerkin product `Pᵀ A P` with piecewise-constant `P` (2×2 or 2×2×2
//! aggregates), which is exact for any mask: coarse edge weights are the sums
//! of the fine edges between two aggregates. One V-cycle with forward
//! Gauss–Seidel before and backward Gauss–Seidel after the coarse correction
//! is a symmetric operator, as conjugate gradients needs.

use super::{CellKind, PoissonParams, PoissonProblem};

/// One grid level: `A x = diag·x − Σ_edges w·x_nb` over unknown cells.
struct Level {
    dims: [usize; 3],
    unknown: Vec<bool>,
    diag: Vec<f32>,
    /// `ew[a][p]`: weight of the edge `p — p+e_a` (zero unless both are unknown).
    ew: [Vec<f32>; 3],
}

pub(super) struct Hierarchy {
    levels: Vec<Level>,
}

const PRE_SWEEPS: usize = 2;
const COARSEST_CELLS: usize = 64;
const COARSEST_SWEEPS: usize = 40;
/// Piecewise-constant aggregation under-corrects smooth errors; a scaled
/// coarse correction (a standard remedy) restores most of the convergence.
const COARSE_SCALE: f32 = 1.6;

fn strides(d: [usize; 3]) -> [usize; 3] {
    [1, d[0], d[0] * d[1]]
}

impl Level {
    fn fine(p: &PoissonProblem, params: &PoissonParams) -> Level {
        let n = p.kind.len();
        let st = strides(p.dims);
        let unknown: Vec<bool> = p.kind.iter().map(|k| *k == CellKind::Unknown).collect();
        let mut diag = vec![0f32; n];
        let mut ew = [vec![0f32; n], vec![0f32; n], vec![0f32; n]];
        for (a, ewa) in ew.iter_mut().enumerate() {
            let w = params.axis_weights[a];
            if p.dims[a] == 1 || w == 0.0 {
                continue;
            }
            for i in 0..n {
                let c = (i / st[a]) % p.dims[a];
                if c + 1 >= p.dims[a] {
                    continue;
                }
                let q = i + st[a];
                let (ki, kq) = (p.kind[i], p.kind[q]);
                if ki == CellKind::Outside || kq == CellKind::Outside {
                    continue;
                }
                if ki == CellKind::Unknown {
                    diag[i] += w;
                }
                if kq == CellKind::Unknown {
                    diag[q] += w;
                }
                if ki == CellKind::Unknown && kq == CellKind::Unknown {
                    ewa[i] = w;
                }
            }
        }
        for i in 0..n {
            if unknown[i] {
                diag[i] += params.anchor_weight;
                // An unknown cell with no edges and no anchor is singular; a
                // unit diagonal keeps it at its initial value.
                if diag[i] <= 0.0 {
                    diag[i] = 1.0;
                }
            }
        }
        Level {
            dims: p.dims,
            unknown,
            diag,
            ew,
        }
    }

    fn coarse_dims(&self) -> [usize; 3] {
        let d = self.dims;
        [0, 1, 2].map(|a| if d[a] > 1 { d[a].div_ceil(2) } else { 1 })
    }

    fn parent(&self, i: usize, cd: [usize; 3]) -> usize {
        let d = self.dims;
        let (x, y, t) = (i % d[0], (i / d[0]) % d[1], i / (d[0] * d[1]));
        let px = if d[0] > 1 { x / 2 } else { 0 };
        let py = if d[1] > 1 { y / 2 } else { 0 };
        let pt = if d[2] > 1 { t / 2 } else { 0 };
        (pt * cd[1] + py) * cd[0] + px
    }

    fn coarsen(&self) -> Level {
        let cd = self.coarse_dims();
        let cn = cd[0] * cd[1] * cd[2];
        let st = strides(self.dims);
        let mut unknown = vec![false; cn];
        let mut diag = vec![0f32; cn];
        let mut ew = [vec![0f32; cn], vec![0f32; cn], vec![0f32; cn]];
        for i in 0..self.unknown.len() {
            if !self.unknown[i] {
                continue;
            }
            let pi = self.parent(i, cd);
            unknown[pi] = true;
            diag[pi] += self.diag[i];
            for a in 0..3 {
                let w = self.ew[a][i];
                if w == 0.0 {
                    continue;
                }
                let pq = self.parent(i + st[a], cd);
                if pq == pi {
                    diag[pi] -= 2.0 * w;
                } else {
                    ew[a][pi] += w;
                }
            }
        }
        Level {
            dims: cd,
            unknown,
            diag,
            ew,
        }
    }

    fn apply(&self, x: &[f32], out: &mut [f32]) {
        let st = strides(self.dims);
        let n = self.unknown.len();
        for i in 0..n {
            out[i] = if self.unknown[i] {
                self.diag[i] * x[i]
            } else {
                0.0
            };
        }
        for (a, ewa) in self.ew.iter().enumerate() {
            if self.dims[a] == 1 {
                continue;
            }
            for i in 0..n - st[a] {
                let w = ewa[i];
                if w != 0.0 {
                    let q = i + st[a];
                    out[i] -= w * x[q];
                    out[q] -= w * x[i];
                }
            }
        }
    }

    /// One Gauss–Seidel sweep, forward or backward.
    fn sweep(&self, x: &mut [f32], b: &[f32], forward: bool) {
        let st = strides(self.dims);
        let n = self.unknown.len();
        let mut relax = |i: usize| {
            if !self.unknown[i] {
                return;
            }
            let mut acc = b[i];
            for a in 0..3 {
                if self.dims[a] == 1 {
                    continue;
                }
                if i + st[a] < n {
                    let w = self.ew[a][i];
                    if w != 0.0 {
                        acc += w * x[i + st[a]];
                    }
                }
                if i >= st[a] {
                    let w = self.ew[a][i - st[a]];
                    if w != 0.0 {
                        acc += w * x[i - st[a]];
                    }
                }
            }
            x[i] = acc / self.diag[i];
        };
        if forward {
            (0..n).for_each(&mut relax);
        } else {
            (0..n).rev().for_each(&mut relax);
        }
    }
}

impl Hierarchy {
    pub(super) fn build(p: &PoissonProblem, params: &PoissonParams) -> Hierarchy {
        let mut levels = vec![Level::fine(p, params)];
        loop {
            let last = &levels[levels.len() - 1];
            let cells = last.unknown.len();
            if cells <= COARSEST_CELLS || last.dims.iter().all(|&d| d == 1) {
                break;
            }
            let next = last.coarsen();
            levels.push(next);
        }
        Hierarchy { levels }
    }

    /// `A x` on the finest level.
    pub(super) fn apply_fine(&self, x: &[f32]) -> Vec<f32> {
        let mut out = vec![0f32; x.len()];
        self.levels[0].apply(x, &mut out);
        out
    }

    /// `A d` for a direction that is zero outside the unknowns.
    pub(super) fn apply_masked(&self, d: &[f32]) -> Vec<f32> {
        self.apply_fine(d)
    }

    /// One V-cycle approximating `A⁻¹ r` (zero outside the unknowns).
    pub(super) fn precondition(&self, r: &[f32]) -> Vec<f32> {
        self.vcycle(0, r)
    }

    fn vcycle(&self, l: usize, b: &[f32]) -> Vec<f32> {
        let lev = &self.levels[l];
        let n = b.len();
        let mut x = vec![0f32; n];
        if l + 1 == self.levels.len() {
            for _ in 0..COARSEST_SWEEPS {
                lev.sweep(&mut x, b, true);
                lev.sweep(&mut x, b, false);
            }
            return x;
        }
        for _ in 0..PRE_SWEEPS {
            lev.sweep(&mut x, b, true);
        }
        let mut ax = vec![0f32; n];
        lev.apply(&x, &mut ax);
        let coarse = &self.levels[l + 1];
        let cd = coarse.dims;
        let mut cb = vec![0f32; coarse.unknown.len()];
        for i in 0..n {
            if lev.unknown[i] {
                cb[lev.parent(i, cd)] += b[i] - ax[i];
            }
        }
        let cx = self.vcycle(l + 1, &cb);
        for i in 0..n {
            if lev.unknown[i] {
                x[i] += COARSE_SCALE * cx[lev.parent(i, cd)];
            }
        }
        for _ in 0..PRE_SWEEPS {
            lev.sweep(&mut x, b, false);
        }
        x
    }
}
