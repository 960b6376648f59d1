//! Bundle adjustment of all frame homographies (§4.3.2.4, eqs. 4.10–4.11,
//! after Marzotto et al.): for every measured link `a → b` and each point `p`
//! of a regular grid on frame `a` that lands inside frame `b`, the two routes
//! to the mosaic must agree: `π(H_b·H_ab·p) − π(H_a·p) = 0`. (Eq. 4.10 puts
//! the grid on the mosaic; putting it on frame `a` avoids an inverse per
//! residual and weighs each overlap the same to first order.) The reference
//! frame is held fixed; the others have 8 parameters each, expressed in
//! Hartley-standardised coordinates for conditioning, and the problem is
//! solved with the block-sparse Levenberg–Marquardt of `vsynth_core::optim`
//! starting from the tree solution.
//!
//! With lens estimation ([`bundle_adjust_lens`]) a pair homography is no
//! longer a fixed measurement (it depends on the lens), so the residuals are
//! the links' inlier correspondences instead of grid points: each match
//! `(p_a, p_b)` (delivered pixels) must land on the same reference point,
//! `π(H_b·u(p_b)) − π(H_a·u(p_a)) = 0` with `u` the undistortion of
//! [`crate::lens`], and the lens coefficients are one extra parameter block
//! shared by every residual.

use nalgebra::{Matrix3, Vector3};
use vsynth_core::homography::apply;
use vsynth_core::optim::{sparse_levenberg_marquardt, BlockProblem, LmParams};
use vsynth_core::Progress;

use super::align::WorkEdge;
use crate::lens::RadialDistortion;
use crate::PanoramaError;

struct Ba<'a> {
    sizes: Vec<usize>,
    /// (parameter block of a, of b) per residual block; `None` = fixed reference.
    blocks: Vec<Vec<usize>>,
    /// For each residual block: edge index and grid point.
    items: Vec<(usize, [f64; 2])>,
    /// The fixed reference's parameter block.
    reference_block: usize,
    edges: &'a [WorkEdge],
    norm: Standardisation,
}

impl Ba<'_> {
    fn h_of(&self, v: &[f64]) -> Matrix3<f64> {
        self.norm.homography(v)
    }
}

impl BlockProblem for Ba<'_> {
    fn block_sizes(&self) -> &[usize] {
        &self.sizes
    }
    fn residual_block_count(&self) -> usize {
        self.items.len()
    }
    fn blocks_of(&self, k: usize) -> &[usize] {
        &self.blocks[k]
    }
    fn residuals(&self, k: usize, values: &[&[f64]], out: &mut Vec<f64>) {
        let (e, p) = self.items[k];
        let edge = &self.edges[e];
        let ha = self.h_of(values[0]);
        let hb = self.h_of(values[1]);
        let via_b = hb * edge.fit.h * Vector3::new(p[0], p[1], 1.0);
        let direct = apply(&ha, p);
        out.clear();
        out.push(via_b.x / via_b.z - direct[0]);
        out.push(via_b.y / via_b.z - direct[1]);
    }
    fn is_fixed(&self, block: usize) -> bool {
        block == self.reference_block
    }
}

/// Outcome of the adjustment, in working pixels.
pub(crate) struct BaOutcome {
    pub homographies: Vec<Option<Matrix3<f64>>>,
    pub initial_rms: f64,
    pub final_rms: f64,
    pub iterations: usize,
}

/// Adjust `hs` (frame → reference, working coordinates) over `edges`.
pub(crate) fn bundle_adjust(
    hs: &[Option<Matrix3<f64>>],
    edges: &[WorkEdge],
    reference: usize,
    size: (usize, usize),
    grid: usize,
    max_iterations: usize,
    progress: &dyn Progress,
) -> Result<BaOutcome, PanoramaError> {
    let (w, h) = (size.0 as f64, size.1 as f64);
    let norm = Standardisation::new(w, h);
    let (frame_block, x0, nblocks, reference_block) = parameter_blocks(hs, &norm, reference)?;
    let mut items = Vec::new();
    let mut blocks = Vec::new();
    let g = grid.max(2);
    for (ei, e) in edges.iter().enumerate() {
        let (Some(ba), Some(bb)) = (frame_block[e.from], frame_block[e.to]) else {
            continue;
        };
        if ba == bb {
            continue;
        }
        for gy in 0..g {
            for gx in 0..g {
                let p = [
                    (w - 1.0) * (0.05 + 0.9 * gx as f64 / (g - 1) as f64),
                    (h - 1.0) * (0.05 + 0.9 * gy as f64 / (g - 1) as f64),
                ];
                let q = apply(&e.fit.h, p);
                if q[0] >= 0.0 && q[1] >= 0.0 && q[0] <= w - 1.0 && q[1] <= h - 1.0 {
                    items.push((ei, p));
                    blocks.push(vec![ba, bb]);
                }
            }
        }
    }
    let problem = Ba {
        sizes: vec![8; nblocks],
        blocks,
        items,
        reference_block,
        edges,
        norm,
    };
    let m = problem.items.len().max(1) as f64;
    let rep = sparse_levenberg_marquardt(&problem, x0, &lm_params(max_iterations), progress)?;
    let out = homographies_of(&rep.x, &frame_block, reference, |x| problem.h_of(x));
    Ok(BaOutcome {
        homographies: out,
        initial_rms: (2.0 * rep.initial_cost / m).sqrt(),
        final_rms: (2.0 * rep.final_cost / m).sqrt(),
        iterations: rep.iterations,
    })
}

/// Levenberg–Marquardt settings of both adjustments.
fn lm_params(max_iterations: usize) -> LmParams {
    LmParams {
        max_iterations,
        initial_lambda: 1e-4,
        cost_tolerance: 1e-9,
        step_tolerance: 1e-12,
    }
}

/// Frame → reference homographies from the solution `x` (the reference is
/// the identity; unregistered frames stay None).
fn homographies_of(
    x: &[f64],
    frame_block: &[Option<usize>],
    reference: usize,
    h_of: impl Fn(&[f64]) -> Matrix3<f64>,
) -> Vec<Option<Matrix3<f64>>> {
    let mut out: Vec<Option<Matrix3<f64>>> = frame_block
        .iter()
        .map(|fb| {
            fb.map(|b| {
                let hm = h_of(&x[8 * b..8 * b + 8]);
                hm / hm[(2, 2)]
            })
        })
        .collect();
    if let Some(r) = out.get_mut(reference) {
        *r = Some(Matrix3::identity());
    }
    out
}

/// The adjustment's unknowns for the registered frames of `hs`: each frame's
/// block index (None when unregistered), the 8 free entries of every
/// standardised `T·H·T⁻¹` scaled to h33 = 1, the block count and the
/// reference frame's block.
type Blocks = (Vec<Option<usize>>, Vec<f64>, usize, usize);

fn parameter_blocks(
    hs: &[Option<Matrix3<f64>>],
    norm: &Standardisation,
    reference: usize,
) -> Result<Blocks, PanoramaError> {
    let mut frame_block = vec![None; hs.len()];
    let mut x0 = Vec::new();
    let mut nblocks = 0;
    for (i, hm) in hs.iter().enumerate() {
        if let Some(hm) = hm {
            x0.extend_from_slice(&norm.parameters(hm));
            frame_block[i] = Some(nblocks);
            nblocks += 1;
        }
    }
    let reference_block = frame_block
        .get(reference)
        .copied()
        .flatten()
        .ok_or_else(|| PanoramaError::invalid("reference", "a registered frame", reference))?;
    Ok((frame_block, x0, nblocks, reference_block))
}

/// Hartley standardisation of a `w × h` frame, `T` and `T⁻¹`: the
/// adjustment's unknowns are the 8 free entries of `T·H·T⁻¹` (h33 = 1).
struct Standardisation {
    t: Matrix3<f64>,
    t_inv: Matrix3<f64>,
}

impl Standardisation {
    fn new(w: f64, h: f64) -> Self {
        let s = std::f64::consts::SQRT_2 / (0.5 * w.hypot(h));
        let (cx, cy) = ((w - 1.0) / 2.0, (h - 1.0) / 2.0);
        Self {
            t: Matrix3::new(s, 0.0, -s * cx, 0.0, s, -s * cy, 0.0, 0.0, 1.0),
            t_inv: Matrix3::new(1.0 / s, 0.0, cx, 0.0, 1.0 / s, cy, 0.0, 0.0, 1.0),
        }
    }

    /// The 8 parameters of homography `hm`.
    fn parameters(&self, hm: &Matrix3<f64>) -> [f64; 8] {
        let g = self.t * hm * self.t_inv;
        let g = g / g[(2, 2)];
        [
            g[(0, 0)],
            g[(0, 1)],
            g[(0, 2)],
            g[(1, 0)],
            g[(1, 1)],
            g[(1, 2)],
            g[(2, 0)],
            g[(2, 1)],
        ]
    }

    /// The homography of 8 parameters (inverse of [`Self::parameters`]).
    fn homography(&self, v: &[f64]) -> Matrix3<f64> {
        let g = Matrix3::new(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], 1.0);
        self.t_inv * g * self.t
    }
}

/// The correspondence-based adjustment with a shared lens block.
struct LensBa<'a> {
    sizes: Vec<usize>,
    blocks: Vec<[usize; 3]>,
    /// Edge index and match index per residual block.
    items: Vec<(usize, usize)>,
    reference_block: usize,
    edges: &'a [WorkEdge],
    norm: Standardisation,
    /// Centre and radius of the lens (working pixels).
    lens: RadialDistortion,
}

impl LensBa<'_> {
    fn h_of(&self, v: &[f64]) -> Matrix3<f64> {
        self.norm.homography(v)
    }
    /// The lens block stores `1 + k` so forward differences take steps of
    /// a sensible size at `k = 0`.
    fn lens_of(&self, v: &[f64]) -> RadialDistortion {
        let k1 = v[0] - 1.0;
        let k2 = v.get(1).map_or(0.0, |k| k - 1.0);
        self.lens.with_coefficients(k1, k2)
    }
}

impl BlockProblem for LensBa<'_> {
    fn block_sizes(&self) -> &[usize] {
        &self.sizes
    }
    fn residual_block_count(&self) -> usize {
        self.items.len()
    }
    fn blocks_of(&self, k: usize) -> &[usize] {
        &self.blocks[k]
    }
    fn residuals(&self, k: usize, values: &[&[f64]], out: &mut Vec<f64>) {
        let (e, m) = self.items[k];
        let (pa, pb) = self.edges[e].fit.matches[m];
        let lens = self.lens_of(values[2]);
        let (ha, hb) = (self.h_of(values[0]), self.h_of(values[1]));
        out.clear();
        // Symmetric transfer error in delivered pixels: a's point through
        // the lens, a → reference → b and back through the lens, against b's
        // point, and the other way round. (Residuals in the reference plane
        // would reward lenses that shrink the periphery.)
        let ab = hb.try_inverse().map(|hbi| hbi * ha);
        let ba = ab.and_then(|m| m.try_inverse());
        for (m, p, q) in [(ab, pa, pb), (ba, pb, pa)] {
            let Some(m) = m else {
                out.extend_from_slice(&[1e6, 1e6]);
                continue;
            };
            let t = apply(&m, lens.undistort(p));
            match lens.distort(t) {
                Some(d) => out.extend_from_slice(&[d[0] - q[0], d[1] - q[1]]),
                None => {
                    let u = lens.undistort(q);
                    out.extend_from_slice(&[t[0] - u[0], t[1] - u[1]]);
                }
            }
        }
    }
    fn is_fixed(&self, block: usize) -> bool {
        block == self.reference_block
    }
}

/// Outcome of [`bundle_adjust_lens`] (working pixels).
pub(crate) struct LensBaOutcome {
    pub homographies: Vec<Option<Matrix3<f64>>>,
    /// Estimated lens in working coordinates.
    pub lens: RadialDistortion,
    /// RMS symmetric transfer error of the matches (per direction).
    pub initial_rms: f64,
    pub final_rms: f64,
    pub iterations: usize,
}

/// Adjust `hs` (frame → reference, working coordinates, acting on pixels
/// undistorted by `lens`) and `coefficients` (1 = `k1`, 2 = `k1, k2`) of
/// `lens` jointly over the links' inlier matches.
#[allow(clippy::too_many_arguments)]
pub(crate) fn bundle_adjust_lens(
    hs: &[Option<Matrix3<f64>>],
    edges: &[WorkEdge],
    reference: usize,
    size: (usize, usize),
    lens: RadialDistortion,
    coefficients: usize,
    max_iterations: usize,
    progress: &dyn Progress,
) -> Result<LensBaOutcome, PanoramaError> {
    let norm = Standardisation::new(size.0 as f64, size.1 as f64);
    let (frame_block, mut x0, nblocks, reference_block) = parameter_blocks(hs, &norm, reference)?;
    let lens_block = nblocks;
    let nk = coefficients.clamp(1, 2);
    x0.push(1.0 + lens.k1);
    if nk == 2 {
        x0.push(1.0 + lens.k2);
    }
    let mut sizes = vec![8; nblocks];
    sizes.push(nk);
    let mut items = Vec::new();
    let mut blocks = Vec::new();
    for (ei, e) in edges.iter().enumerate() {
        let (Some(ba), Some(bb)) = (frame_block[e.from], frame_block[e.to]) else {
            continue;
        };
        if ba == bb {
            continue;
        }
        for m in 0..e.fit.matches.len() {
            items.push((ei, m));
            blocks.push([ba, bb, lens_block]);
        }
    }
    if items.is_empty() {
        return Err(PanoramaError::TooFewFrames {
            expected: 2,
            got: 1,
        });
    }
    let problem = LensBa {
        sizes,
        blocks,
        items,
        reference_block,
        edges,
        norm,
        lens,
    };
    let m = problem.items.len() as f64;
    let rep = sparse_levenberg_marquardt(&problem, x0, &lm_params(max_iterations), progress)?;
    let out = homographies_of(&rep.x, &frame_block, reference, |x| problem.h_of(x));
    let est = problem.lens_of(&rep.x[8 * lens_block..]);
    Ok(LensBaOutcome {
        homographies: out,
        lens: est,
        initial_rms: (rep.initial_cost / m).sqrt(),
        final_rms: (rep.final_cost / m).sqrt(),
        iterations: rep.iterations,
    })
}
