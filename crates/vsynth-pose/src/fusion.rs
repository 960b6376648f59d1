//! Fusing overlapping body parts (thesis §3.4.2, eqs. 3.4–3.8): a regular grid
//! of overlapping square patches over the region to fuse; each node's labels are
//! the candidate inputs whose placed layer covers the patch (same position,
//! the thesis' `(x_i, y_i, t)` labels); the unary (eq. 3.4) is α × the mean
//! squared difference with the fixed confident content in the window, the
//! pairwise (eq. 3.5) β × the normalised SSD over the patches' overlap; the
//! energy (eq. 3.6) is minimised with the shared min-sum BP solver
//! (`vsynth_core::mrf`, eqs. 3.7–3.8). The averaging baseline the thesis
//! argues against is [`FusionMode::Average`].

use crate::PoseError;
use rayon::prelude::*;
use vsynth_core::mrf::{solve, BpParams, Graph, Potentials};
use vsynth_core::Progress;

/// How overlapping uncertain regions are combined.
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FusionMode {
    /// MRF patch fusion (the thesis method).
    Mrf,
    /// Per-pixel average of all candidates (baseline; ghosts).
    Average,
}

/// Fusion parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct FusionParams {
    /// Patch side (pixels, >= 2).
    pub patch: usize,
    /// Overlap of neighbouring patches (pixels, < patch).
    pub overlap: usize,
    /// α of eq. 3.4.
    pub alpha: f32,
    /// β of eq. 3.5.
    pub beta: f32,
    /// Cost (per pixel, colours in 0–1) of a pixel a label cannot supply where
    /// content is needed or fixed; stands in for the thesis' "invalid label" rule.
    pub miss_cost: f32,
    /// BP settings.
    pub bp: BpParams,
    pub mode: FusionMode,
}

impl Default for FusionParams {
    fn default() -> Self {
        Self {
            patch: 12,
            overlap: 4,
            alpha: 1.0,
            beta: 1.0,
            miss_cost: 0.05,
            bp: BpParams::default(),
            mode: FusionMode::Mrf,
        }
    }
}

/// What the fusion works on (all `width × height`, colours 0–1).
pub struct FusionInput<'a> {
    pub width: usize,
    pub height: usize,
    /// Fixed (confident) content.
    pub fixed: &'a [Option<[f32; 3]>],
    /// Per candidate input: its content where it may fill the fused region.
    pub pool: Vec<Vec<Option<[f32; 3]>>>,
    /// Per candidate input: everything it rendered (compared with fixed content).
    pub full: Vec<&'a [Option<[f32; 3]>]>,
}

/// Result of [`fuse`].
#[derive(Debug, Clone)]
pub struct FusionResult {
    /// Fused colour where the region needed filling.
    pub colour: Vec<Option<[f32; 3]>>,
    /// Pool index that supplied each fused pixel (`u8::MAX` elsewhere or when averaged).
    pub source: Vec<u8>,
    /// Pixels covered by at least two pool entries (the overlaps).
    pub overlap: Vec<bool>,
    pub nodes: usize,
    pub iterations: usize,
    pub energy: f64,
}

fn sq(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)) / 3.0
}

struct Node {
    x0: usize,
    y0: usize,
    labels: Vec<usize>,
}

struct PatchPotentials {
    unary: Vec<Vec<f32>>,
    pair: Vec<Vec<f32>>,
    stride: Vec<usize>,
}

impl Potentials for PatchPotentials {
    fn unary(&self, node: usize, label: usize) -> f32 {
        self.unary[node][label]
    }
    fn pairwise(&self, edge: usize, a: usize, b: usize) -> f32 {
        self.pair[edge][a * self.stride[edge] + b]
    }
}

/// Fuse the pool into the region where no fixed content exists but some pool entry does.
pub fn fuse(
    inp: &FusionInput,
    params: &FusionParams,
    progress: &dyn Progress,
) -> Result<FusionResult, PoseError> {
    if params.patch < 2 || params.overlap >= params.patch {
        return Err(PoseError::invalid(
            "patch_size/overlap",
            "patch_size >= 2 and overlap < patch_size",
            format!("{}/{}", params.patch, params.overlap),
        ));
    }
    let (w, h) = (inp.width, inp.height);
    let np = inp.pool.len();
    let need: Vec<bool> = (0..w * h)
        .map(|k| inp.fixed[k].is_none() && inp.pool.iter().any(|p| p[k].is_some()))
        .collect();
    let overlap: Vec<bool> = (0..w * h)
        .map(|k| need[k] && inp.pool.iter().filter(|p| p[k].is_some()).count() >= 2)
        .collect();
    let mut colour = vec![None; w * h];
    let mut source = vec![u8::MAX; w * h];
    if params.mode == FusionMode::Average || np <= 1 {
        for k in 0..w * h {
            if need[k] {
                let (mut s, mut n) = ([0f32; 3], 0f32);
                for (t, p) in inp.pool.iter().enumerate() {
                    if let Some(c) = p[k] {
                        for i in 0..3 {
                            s[i] += c[i];
                        }
                        n += 1.0;
                        source[k] = if np == 1 { t as u8 } else { u8::MAX };
                    }
                }
                colour[k] = Some([s[0] / n, s[1] / n, s[2] / n]);
            }
        }
        return Ok(FusionResult {
            colour,
            source,
            overlap,
            nodes: 0,
            iterations: 0,
            energy: 0.0,
        });
    }
    // Patch grid over the bounding box of the region to fill.
    let (mut bx0, mut by0, mut bx1, mut by1) = (usize::MAX, usize::MAX, 0usize, 0usize);
    for (k, _) in need.iter().enumerate().filter(|(_, n)| **n) {
        {
            let (x, y) = (k % w, k / w);
            bx0 = bx0.min(x);
            by0 = by0.min(y);
            bx1 = bx1.max(x);
            by1 = by1.max(y);
        }
    }
    if bx0 == usize::MAX {
        return Ok(FusionResult {
            colour,
            source,
            overlap,
            nodes: 0,
            iterations: 0,
            energy: 0.0,
        });
    }
    let (p, step) = (params.patch, params.patch - params.overlap);
    // Extend the grid by half a patch so border patches see the fixed content
    // around the region (that is what the unary of eq. 3.4 compares with).
    let m = p / 2;
    let (bx0, by0) = (bx0.saturating_sub(m), by0.saturating_sub(m));
    let (bx1, by1) = ((bx1 + m).min(w - 1), (by1 + m).min(h - 1));
    let gx = (bx1 + 1 - bx0)
        .saturating_sub(params.overlap)
        .div_ceil(step)
        .max(1);
    let gy = (by1 + 1 - by0)
        .saturating_sub(params.overlap)
        .div_ceil(step)
        .max(1);
    let mut grid_node = vec![usize::MAX; gx * gy];
    let mut nodes: Vec<Node> = Vec::new();
    for j in 0..gy {
        for i in 0..gx {
            let (x0, y0) = (bx0 + i * step, by0 + j * step);
            let mut cover = vec![0usize; np];
            let mut any = false;
            for y in y0..(y0 + p).min(h) {
                for x in x0..(x0 + p).min(w) {
                    let k = y * w + x;
                    if need[k] {
                        any = true;
                        for (t, pl) in inp.pool.iter().enumerate() {
                            cover[t] += usize::from(pl[k].is_some());
                        }
                    }
                }
            }
            if !any {
                continue;
            }
            let labels: Vec<usize> = (0..np).filter(|&t| cover[t] > 0).collect();
            grid_node[i + gx * j] = nodes.len();
            nodes.push(Node { x0, y0, labels });
        }
    }
    let mut edges = Vec::new();
    for j in 0..gy {
        for i in 0..gx {
            let a = grid_node[i + gx * j];
            if a == usize::MAX {
                continue;
            }
            if i + 1 < gx && grid_node[i + 1 + gx * j] != usize::MAX {
                edges.push((a, grid_node[i + 1 + gx * j]));
            }
            if j + 1 < gy && grid_node[i + gx * (j + 1)] != usize::MAX {
                edges.push((a, grid_node[i + gx * (j + 1)]));
            }
        }
    }
    let graph = Graph::new(
        nodes.iter().map(|n| n.labels.len()).collect(),
        edges.clone(),
    )?;
    let area = (p * p) as f32;
    // Eq. 3.4 plus the coverage term.
    let unary: Vec<Vec<f32>> = nodes
        .par_iter()
        .map(|n| {
            n.labels
                .iter()
                .map(|&t| {
                    let mut s = 0f32;
                    for y in n.y0..(n.y0 + p).min(h) {
                        for x in n.x0..(n.x0 + p).min(w) {
                            let k = y * w + x;
                            if let Some(f) = inp.fixed[k] {
                                s += params.alpha
                                    * inp.full[t][k].map_or(params.miss_cost, |c| sq(c, f));
                            } else if need[k] && inp.pool[t][k].is_none() {
                                s += params.miss_cost;
                            }
                        }
                    }
                    s / area
                })
                .collect()
        })
        .collect();
    // Eq. 3.5 over each edge's overlap rectangle.
    let pair: Vec<Vec<f32>> = edges
        .par_iter()
        .map(|&(a, b)| {
            let (na, nb) = (&nodes[a], &nodes[b]);
            let (x0, y0) = (na.x0.max(nb.x0), na.y0.max(nb.y0));
            let (x1, y1) = (
                (na.x0 + p).min(nb.x0 + p).min(w),
                (na.y0 + p).min(nb.y0 + p).min(h),
            );
            let n = ((x1.saturating_sub(x0)) * (y1.saturating_sub(y0))).max(1) as f32;
            let mut table = Vec::with_capacity(na.labels.len() * nb.labels.len());
            for &ta in &na.labels {
                for &tb in &nb.labels {
                    if ta == tb {
                        table.push(0.0);
                        continue;
                    }
                    let mut s = 0f32;
                    for y in y0..y1 {
                        for x in x0..x1 {
                            let k = y * w + x;
                            if !need[k] {
                                continue;
                            }
                            s += match (inp.pool[ta][k], inp.pool[tb][k]) {
                                (Some(c), Some(d)) => sq(c, d),
                                (None, None) => 0.0,
                                _ => params.miss_cost,
                            };
                        }
                    }
                    table.push(params.beta * s / n);
                }
            }
            table
        })
        .collect();
    let stride = edges.iter().map(|&(_, b)| nodes[b].labels.len()).collect();
    let pot = PatchPotentials {
        unary,
        pair,
        stride,
    };
    let sol = solve(&graph, &pot, &params.bp, progress)?;
    // Each pixel takes the label of the node whose patch centre cell holds it.
    let half = params.overlap / 2;
    for y in by0..=by1 {
        for x in bx0..=bx1 {
            let k = y * w + x;
            if !need[k] {
                continue;
            }
            let i = ((x - bx0).saturating_sub(half) / step).min(gx - 1);
            let j = ((y - by0).saturating_sub(half) / step).min(gy - 1);
            let mut pick = None;
            let nid = grid_node[i + gx * j];
            if nid != usize::MAX {
                let t = nodes[nid].labels[sol.labels[nid]];
                if inp.pool[t][k].is_some() {
                    pick = Some(t);
                }
            }
            // Fall back to a neighbouring node's choice, then to any candidate.
            if pick.is_none() {
                'n: for (di, dj) in [
                    (-1i64, 0i64),
                    (1, 0),
                    (0, -1),
                    (0, 1),
                    (-1, -1),
                    (1, 1),
                    (-1, 1),
                    (1, -1),
                ] {
                    let (ii, jj) = (i as i64 + di, j as i64 + dj);
                    if ii < 0 || jj < 0 || ii >= gx as i64 || jj >= gy as i64 {
                        continue;
                    }
                    let nid = grid_node[ii as usize + gx * jj as usize];
                    if nid != usize::MAX {
                        let t = nodes[nid].labels[sol.labels[nid]];
                        if inp.pool[t][k].is_some() {
                            pick = Some(t);
                            break 'n;
                        }
                    }
                }
            }
            let t = pick.or_else(|| (0..np).find(|&t| inp.pool[t][k].is_some()));
            if let Some(t) = t {
                colour[k] = inp.pool[t][k];
                source[k] = t as u8;
            }
        }
    }
    Ok(FusionResult {
        colour,
        source,
        overlap,
        nodes: nodes.len(),
        iterations: sol.iterations,
        energy: sol.energy,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use vsynth_core::NoProgress;

    /// Two candidates over a 40×20 region: a fixed strip on the left matches
    /// candidate 0, one on the right matches candidate 1; the fusion must take
    /// each side from the candidate that continues its fixed neighbour.
    #[test]
    fn fusion_follows_the_fixed_content_at_each_side_and_beats_averaging() {
        let (w, h) = (48usize, 20usize);
        let tex = |t: usize, x: usize, y: usize| -> [f32; 3] {
            let v = 0.5 + 0.4 * (((x + 2 * y) as f32) * if t == 0 { 0.7 } else { 1.3 }).sin();
            [v, v, v]
        };
        let mut fixed = vec![None; w * h];
        let truth = |x: usize, y: usize| tex(usize::from(x >= w / 2), x, y);
        for y in 0..h {
            for x in (0..4).chain(w - 4..w) {
                fixed[y * w + x] = Some(truth(x, y));
            }
        }
        let pool: Vec<Vec<Option<[f32; 3]>>> = (0..2)
            .map(|t| (0..w * h).map(|k| Some(tex(t, k % w, k / w))).collect())
            .collect();
        let full: Vec<&[Option<[f32; 3]>]> = pool.iter().map(|p| p.as_slice()).collect();
        let inp = FusionInput {
            width: w,
            height: h,
            fixed: &fixed,
            pool: pool.clone(),
            full,
        };
        let r = fuse(
            &inp,
            &FusionParams {
                patch: 8,
                overlap: 2,
                ..FusionParams::default()
            },
            &NoProgress,
        )
        .unwrap();
        let avg = fuse(
            &inp,
            &FusionParams {
                mode: FusionMode::Average,
                ..FusionParams::default()
            },
            &NoProgress,
        )
        .unwrap();
        let err = |res: &FusionResult| -> f32 {
            let mut e = 0.0;
            for y in 0..h {
                for x in 4..w - 4 {
                    e += sq(res.colour[y * w + x].unwrap(), truth(x, y));
                }
            }
            e
        };
        assert_eq!(r.source[5 * w + 6], 0);
        assert_eq!(r.source[5 * w + w - 6], 1);
        assert!(err(&r) < 0.7 * err(&avg), "{} vs {}", err(&r), err(&avg));
        assert!(r.overlap[5 * w + 10]);
    }
}
