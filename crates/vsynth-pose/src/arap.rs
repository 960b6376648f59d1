//! As-Rigid-As-Possible shape manipulation (Igarashi, Moscovich & Hughes 2005),
//! used by thesis §3.4.1.2/§3.4.2 to bend selected parts onto the target
//! skeleton with the joints as handles.
//!
//! Two closed-form steps, each a sparse SPD system factorised once per mesh and
//! handle set (nalgebra-sparse `CscCholesky`) and reused for every deformation:
//! 1. similarity step: each vertex of each triangle keeps its coordinates
//!    `(x, y)` in the frame of the opposite edge, `v_k = v_i + x·e + y·R90·e`;
//! 2. scale adjustment: each triangle's step-1 shape is fitted by a rotation of
//!    its rest shape (Procrustes), then edge vectors are matched to the fitted ones.
//!
//! Handles are soft constraints with a large weight; a tiny pull towards a guide
//! shape (e.g. bone skinning) keeps handle-free mesh components well posed.

use nalgebra::DMatrix;
use nalgebra_sparse::factorization::CscCholesky;
use nalgebra_sparse::{CooMatrix, CscMatrix};

/// ARAP parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArapParams {
    /// Weight of the handle constraints relative to the shape terms.
    pub handle_weight: f64,
    /// Weight of the pull towards the guide positions (keeps the system SPD).
    pub guide_weight: f64,
}

impl Default for ArapParams {
    fn default() -> Self {
        Self {
            handle_weight: 1e4,
            guide_weight: 1e-6,
        }
    }
}

/// A mesh prepared for ARAP deformation with a fixed set of handle vertices.
pub struct Arap {
    rest: Vec<[f64; 2]>,
    triangles: Vec<[usize; 3]>,
    handles: Vec<usize>,
    params: ArapParams,
    step1: CscCholesky<f64>,
    step2: CscCholesky<f64>,
}

impl std::fmt::Debug for Arap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Arap")
            .field("vertices", &self.rest.len())
            .field("triangles", &self.triangles.len())
            .field("handles", &self.handles)
            .finish()
    }
}

const R90: [[f64; 2]; 2] = [[0.0, 1.0], [-1.0, 0.0]];

impl Arap {
    /// Factorise both systems for `rest` vertices, `triangles` and `handles` (vertex indices).
    pub fn new(
        rest: &[[f64; 2]],
        triangles: &[[usize; 3]],
        handles: &[usize],
        params: ArapParams,
    ) -> Result<Self, String> {
        let n = rest.len();
        if n == 0 || triangles.is_empty() {
            return Err("empty mesh".into());
        }
        if let Some(&h) = handles.iter().find(|&&h| h >= n) {
            return Err(format!(
                "handle vertex {h} out of range (mesh has {n} vertices)"
            ));
        }
        if let Some(t) = triangles.iter().find(|t| t.iter().any(|&i| i >= n)) {
            return Err(format!("triangle {t:?} names a missing vertex"));
        }
        // Step 1: 2n × 2n system of the similarity-invariant error.
        let mut g = CooMatrix::new(2 * n, 2 * n);
        for t in triangles {
            for (i, j, k) in [(t[0], t[1], t[2]), (t[1], t[2], t[0]), (t[2], t[0], t[1])] {
                let Some((x, y)) = local_xy(rest[i], rest[j], rest[k]) else {
                    continue;
                };
                // r = B_i v_i + B_j v_j + I v_k (2×2 blocks).
                let bi = [
                    [x - 1.0 + y * R90[0][0], y * R90[0][1]],
                    [y * R90[1][0], x - 1.0 + y * R90[1][1]],
                ];
                let bj = [
                    [-x - y * R90[0][0], -y * R90[0][1]],
                    [-y * R90[1][0], -x - y * R90[1][1]],
                ];
                let id = [[1.0, 0.0], [0.0, 1.0]];
                let blocks = [(i, bi), (j, bj), (k, id)];
                #[allow(clippy::needless_range_loop)]
                for &(a, ba) in &blocks {
                    for &(b, bb) in &blocks {
                        // (Aᵀ A) block (a, b) = B_aᵀ B_b.
                        for r in 0..2 {
                            for c in 0..2 {
                                let v = ba[0][r] * bb[0][c] + ba[1][r] * bb[1][c];
                                if v != 0.0 {
                                    g.push(2 * a + r, 2 * b + c, v);
                                }
                            }
                        }
                    }
                }
            }
        }
        let hw = params.handle_weight;
        for d in 0..2 * n {
            g.push(d, d, params.guide_weight);
        }
        for &h in handles {
            g.push(2 * h, 2 * h, hw);
            g.push(2 * h + 1, 2 * h + 1, hw);
        }
        let step1 =
            CscCholesky::factor(&CscMatrix::from(&g)).map_err(|e| format!("step 1: {e:?}"))?;
        // Step 2: n × n edge Laplacian, solved for x and y together.
        let mut l = CooMatrix::new(n, n);
        for t in triangles {
            for (i, j) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                l.push(i, i, 1.0);
                l.push(j, j, 1.0);
                l.push(i, j, -1.0);
                l.push(j, i, -1.0);
            }
        }
        for d in 0..n {
            l.push(d, d, params.guide_weight);
        }
        for &h in handles {
            l.push(h, h, hw);
        }
        let step2 =
            CscCholesky::factor(&CscMatrix::from(&l)).map_err(|e| format!("step 2: {e:?}"))?;
        Ok(Self {
            rest: rest.to_vec(),
            triangles: triangles.to_vec(),
            handles: handles.to_vec(),
            params,
            step1,
            step2,
        })
    }

    /// Deformed vertex positions for handle `targets` (one per handle, in
    /// handle order) and `guide` positions (one per vertex).
    pub fn deform(
        &self,
        targets: &[[f64; 2]],
        guide: &[[f64; 2]],
    ) -> Result<Vec<[f64; 2]>, String> {
        let n = self.rest.len();
        if targets.len() != self.handles.len() || guide.len() != n {
            return Err(format!(
                "expected {} handle targets and {n} guide points, got {} and {}",
                self.handles.len(),
                targets.len(),
                guide.len()
            ));
        }
        let (hw, gw) = (self.params.handle_weight, self.params.guide_weight);
        let mut b = DMatrix::zeros(2 * n, 1);
        for (i, g) in guide.iter().enumerate() {
            b[2 * i] += gw * g[0];
            b[2 * i + 1] += gw * g[1];
        }
        for (&h, c) in self.handles.iter().zip(targets) {
            b[2 * h] += hw * c[0];
            b[2 * h + 1] += hw * c[1];
        }
        let s1 = self.step1.solve(&b);
        let v1: Vec<[f64; 2]> = (0..n).map(|i| [s1[2 * i], s1[2 * i + 1]]).collect();
        // Step 2: rotation-only fit per triangle, then match edge vectors.
        let mut rhs = DMatrix::zeros(n, 2);
        for (i, g) in guide.iter().enumerate() {
            rhs[(i, 0)] += gw * g[0];
            rhs[(i, 1)] += gw * g[1];
        }
        for (&h, c) in self.handles.iter().zip(targets) {
            rhs[(h, 0)] += hw * c[0];
            rhs[(h, 1)] += hw * c[1];
        }
        for t in &self.triangles {
            let r = t.map(|i| self.rest[i]);
            let q = t.map(|i| v1[i]);
            let rc = centroid3(&r);
            let qc = centroid3(&q);
            let (mut dot, mut cross) = (0.0, 0.0);
            for k in 0..3 {
                let a = [r[k][0] - rc[0], r[k][1] - rc[1]];
                let b = [q[k][0] - qc[0], q[k][1] - qc[1]];
                dot += a[0] * b[0] + a[1] * b[1];
                cross += a[0] * b[1] - a[1] * b[0];
            }
            let th = cross.atan2(dot);
            let (c, s) = (th.cos(), th.sin());
            let fit: [[f64; 2]; 3] = r.map(|p| {
                let a = [p[0] - rc[0], p[1] - rc[1]];
                [c * a[0] - s * a[1], s * a[0] + c * a[1]]
            });
            for (a, b) in [(0, 1), (1, 2), (2, 0)] {
                let (i, j) = (t[a], t[b]);
                for d in 0..2 {
                    let e = fit[a][d] - fit[b][d];
                    rhs[(i, d)] += e;
                    rhs[(j, d)] -= e;
                }
            }
        }
        let s2 = self.step2.solve(&rhs);
        Ok((0..n).map(|i| [s2[(i, 0)], s2[(i, 1)]]).collect())
    }

    /// Mean distance of the handles to their targets in `deformed`.
    pub fn handle_residual(&self, deformed: &[[f64; 2]], targets: &[[f64; 2]]) -> f64 {
        if self.handles.is_empty() {
            return 0.0;
        }
        let s: f64 = self
            .handles
            .iter()
            .zip(targets)
            .map(|(&h, c)| {
                ((deformed[h][0] - c[0]).powi(2) + (deformed[h][1] - c[1]).powi(2)).sqrt()
            })
            .sum();
        s / self.handles.len() as f64
    }
}

fn centroid3(p: &[[f64; 2]; 3]) -> [f64; 2] {
    [
        (p[0][0] + p[1][0] + p[2][0]) / 3.0,
        (p[0][1] + p[1][1] + p[2][1]) / 3.0,
    ]
}

/// Coordinates of `vk` in the frame of edge `vi → vj` (`x` along, `y` along `R90·e`).
fn local_xy(vi: [f64; 2], vj: [f64; 2], vk: [f64; 2]) -> Option<(f64, f64)> {
    let e = [vj[0] - vi[0], vj[1] - vi[1]];
    let l2 = e[0] * e[0] + e[1] * e[1];
    if l2 < 1e-12 {
        return None;
    }
    let re = [
        R90[0][0] * e[0] + R90[0][1] * e[1],
        R90[1][0] * e[0] + R90[1][1] * e[1],
    ];
    let d = [vk[0] - vi[0], vk[1] - vi[1]];
    Some((
        (d[0] * e[0] + d[1] * e[1]) / l2,
        (d[0] * re[0] + d[1] * re[1]) / l2,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A `n × n` grid of unit squares split into triangles.
    fn grid(n: usize, step: f64) -> (Vec<[f64; 2]>, Vec<[usize; 3]>) {
        let mut v = Vec::new();
        for y in 0..=n {
            for x in 0..=n {
                v.push([x as f64 * step, y as f64 * step]);
            }
        }
        let mut t = Vec::new();
        let id = |x: usize, y: usize| x + (n + 1) * y;
        for y in 0..n {
            for x in 0..n {
                t.push([id(x, y), id(x + 1, y), id(x + 1, y + 1)]);
                t.push([id(x, y), id(x + 1, y + 1), id(x, y + 1)]);
            }
        }
        (v, t)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn handles_moved_by_a_rigid_motion_move_the_whole_mesh_rigidly(
            th in -3.0f64..3.0, tx in -50.0f64..50.0, ty in -50.0f64..50.0
        ) {
            let (v, t) = grid(4, 10.0);
            let handles = [0, 4, 24];
            let arap = Arap::new(&v, &t, &handles, ArapParams::default()).unwrap();
            let m = |p: [f64; 2]| [th.cos() * p[0] - th.sin() * p[1] + tx, th.sin() * p[0] + th.cos() * p[1] + ty];
            let targets: Vec<[f64; 2]> = handles.iter().map(|&h| m(v[h])).collect();
            let out = arap.deform(&targets, &v).unwrap();
            for (p, q) in v.iter().zip(&out) {
                let w = m(*p);
                prop_assert!((w[0] - q[0]).abs() < 0.05 && (w[1] - q[1]).abs() < 0.05, "{:?} vs {:?}", w, q);
            }
            prop_assert!(arap.handle_residual(&out, &targets) < 0.01);
        }
    }

    #[test]
    fn bending_a_bar_keeps_its_edge_lengths_close_to_rest() {
        // A 10×2 bar; the right end is pulled up into an L-ish bend.
        let mut v = Vec::new();
        for y in 0..=2 {
            for x in 0..=10 {
                v.push([x as f64 * 10.0, y as f64 * 10.0]);
            }
        }
        let id = |x: usize, y: usize| x + 11 * y;
        let mut t = Vec::new();
        for y in 0..2 {
            for x in 0..10 {
                t.push([id(x, y), id(x + 1, y), id(x + 1, y + 1)]);
                t.push([id(x, y), id(x + 1, y + 1), id(x, y + 1)]);
            }
        }
        let handles = [id(0, 1), id(10, 1)];
        let arap = Arap::new(&v, &t, &handles, ArapParams::default()).unwrap();
        let targets = [[0.0, 10.0], [70.0, -50.0]];
        let out = arap.deform(&targets, &v).unwrap();
        assert!(arap.handle_residual(&out, &targets) < 0.05);
        let mut worst: f64 = 0.0;
        for tr in &t {
            for (a, b) in [(0, 1), (1, 2), (2, 0)] {
                let l0 = ((v[tr[a]][0] - v[tr[b]][0]).powi(2)
                    + (v[tr[a]][1] - v[tr[b]][1]).powi(2))
                .sqrt();
                let l1 = ((out[tr[a]][0] - out[tr[b]][0]).powi(2)
                    + (out[tr[a]][1] - out[tr[b]][1]).powi(2))
                .sqrt();
                worst = worst.max((l1 / l0 - 1.0).abs());
            }
        }
        // The handles are 100 px apart at rest and ~92 px apart in the target: edges
        // stretch or shrink only a little, never collapse.
        assert!(worst < 0.35, "worst edge stretch {worst}");
    }
}
