//! Dynamic background labels by a 3D (x, y, t) MRF over the dynamic nodes
//! that the current frame does not see (thesis §4.3.5, eqs. 4.21–4.26).
//!
//! Memory stays bounded: the MRF is solved in temporal chunks, only dynamic
//! nodes (κ above threshold, eq. 4.23) outside the current view become MRF
//! nodes, and every node has `K` labels. Static nodes take the static
//! background (the limit of the λ·SSD temporal term, eq. 4.25, which makes a
//! static node keep one label); their content enters the dynamic nodes'
//! unaries as the fixed side of the spatial pairwise term (eq. 4.22).
//!
//! Label `k` of node `n` at time `t` is source frame `base_k(n) + (t − t0)`:
//! keeping `k` from `t` to `t + 1` plays the source forward in time, so the
//! temporal term of eq. 4.24 is `γ` exactly when `k` changes.

use super::AugmentParams;
use crate::background::lattice::Window;
use crate::background::{BackgroundResult, Mosaic};
use crate::error::PanoramaError;
use crate::segment::SegmentResult;
use rayon::prelude::*;
use std::collections::HashMap;
use vsynth_core::mrf::{self, Graph, Potentials};
use vsynth_core::progress::{checkpoint, Progress};
use vsynth_core::CoreError;

/// Forbidden-label cost (a source frame that does not show the node cleanly).
const FORBIDDEN: f32 = 1e3;

/// True when frame `f` covers `win` with no foreground pixel inside it.
pub(crate) fn clean(mosaic: &Mosaic, seg: &SegmentResult, f: usize, win: &Window) -> bool {
    let Some(wf) = mosaic.frames.get(f).and_then(|w| w.as_ref()) else {
        return false;
    };
    if !wf.covers(win.x0, win.y0, win.x1, win.y1) {
        return false;
    }
    let Some(m) = seg.masks.get(f).and_then(|m| m.as_ref()) else {
        return false;
    };
    for y in win.y0..win.y1 {
        for x in win.x0..win.x1 {
            if m.get(x - wf.x0, y - wf.y0) {
                return false;
            }
        }
    }
    true
}

/// Mean squared RGB difference (0..1 units) between frames `a` and `b` over
/// `region`, skipping pixels `skip` rejects; `None` without common pixels.
fn ssd(
    mosaic: &Mosaic,
    a: usize,
    b: &dyn Fn(usize, usize) -> Option<[u8; 3]>,
    region: &Window,
) -> Option<f32> {
    let fa = mosaic.frames.get(a)?.as_ref()?;
    let (mut s, mut n) = (0f32, 0usize);
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            if let (Some(p), Some(q)) = (fa.get(x, y), b(x, y)) {
                for c in 0..3 {
                    let d = (p[c] as f32 - q[c] as f32) / 255.0;
                    s += d * d;
                }
                n += 1;
            }
        }
    }
    (n > 0).then(|| s / n as f32)
}

struct ChunkProblem {
    /// Per MRF node: its unary row.
    unary: Vec<Vec<f32>>,
    /// Per edge: dense K×K table.
    tables: Vec<Vec<f32>>,
}

impl Potentials for ChunkProblem {
    fn unary(&self, node: usize, label: usize) -> f32 {
        self.unary[node][label]
    }
    fn pairwise(&self, edge: usize, a: usize, b: usize) -> f32 {
        let k = (self.tables[edge].len() as f64).sqrt() as usize;
        self.tables[edge][a * k + b]
    }
}

/// Source frame per (dynamic node, time) for times where the node is unseen.
#[allow(clippy::manual_is_multiple_of)]
pub(crate) fn dynamic_labels(
    mosaic: &Mosaic,
    bg: &BackgroundResult,
    seg: &SegmentResult,
    p: &AugmentParams,
    progress: &dyn Progress,
) -> Result<HashMap<(usize, usize), usize>, PanoramaError> {
    let lat = &bg.lattice;
    let nf = mosaic.frames.len();
    let dyn_nodes: Vec<usize> = (0..lat.len())
        .filter(|&n| seg.dynamic_nodes.get(n).copied().unwrap_or(false))
        .collect();
    let mut out = HashMap::new();
    if dyn_nodes.is_empty() {
        return Ok(out);
    }
    // Clean frames per dynamic node.
    let clean_sets: Vec<Vec<bool>> = dyn_nodes
        .par_iter()
        .map(|&n| {
            let win = lat.window(n);
            (0..nf).map(|f| clean(mosaic, seg, f, &win)).collect()
        })
        .collect();
    let k = p.dynamic_labels.max(1);
    let is_dyn: HashMap<usize, usize> =
        dyn_nodes.iter().enumerate().map(|(i, &n)| (n, i)).collect();
    let static_px = |x: usize, y: usize| {
        bg.coverage.get(x, y).then(|| {
            let q = bg.image.get_pixel(x as u32, y as u32);
            [q[0], q[1], q[2]]
        })
    };
    let chunk = p.chunk_frames.max(2);
    let mut t0 = 0;
    while t0 < nf {
        checkpoint(progress)?;
        progress.report("augment", t0 as f64 / nf as f64, "dynamic background");
        let t1 = (t0 + chunk).min(nf);
        // Bases: clean frames spread so that base + (t1 - t0 - 1) stays in range.
        let bases: Vec<Vec<usize>> = clean_sets
            .iter()
            .map(|cs| {
                let ok: Vec<usize> = (0..nf.saturating_sub(t1 - t0 - 1))
                    .filter(|&b| cs[b])
                    .collect();
                crate::background::cluster::spread(ok, k)
            })
            .collect();
        // MRF nodes: (dynamic index, t) unseen by frame t.
        let mut index = HashMap::new();
        let mut nodes = Vec::new();
        for t in t0..t1 {
            for (i, &n) in dyn_nodes.iter().enumerate() {
                let win = lat.window(n);
                let seen = mosaic.frames[t]
                    .as_ref()
                    .is_some_and(|f| f.covers(win.x0, win.y0, win.x1, win.y1));
                if !seen && !bases[i].is_empty() {
                    index.insert((i, t), nodes.len());
                    nodes.push((i, t));
                }
            }
        }
        if nodes.is_empty() {
            t0 = t1;
            continue;
        }
        let src = |i: usize, t: usize, l: usize| bases[i].get(l).map(|b| b + (t - t0));
        let unary: Vec<Vec<f32>> = nodes
            .par_iter()
            .map(|&(i, t)| {
                let n = dyn_nodes[i];
                let win = lat.window(n);
                (0..k)
                    .map(|l| {
                        let Some(s) = src(i, t, l) else {
                            return FORBIDDEN;
                        };
                        if s >= nf || !clean_sets[i][s] {
                            return FORBIDDEN;
                        }
                        // Eq. 4.21: agree with what frame t sees of the window (non-foreground).
                        let cur = |x: usize, y: usize| {
                            let wf = mosaic.frames[t].as_ref()?;
                            // `get` is None outside the frame's box, so the mask index is in range.
                            let px = wf.get(x, y)?;
                            let fg = seg.masks[t]
                                .as_ref()
                                .is_some_and(|m| m.get(x - wf.x0, y - wf.y0));
                            (!fg).then_some(px)
                        };
                        let mut u = p.alpha * ssd(mosaic, s, &cur, &win).unwrap_or(0.0);
                        // Eq. 4.22 against static neighbours (their content is fixed).
                        let (ni, nj) = (n % lat.nx, n / lat.nx);
                        for (di, dj) in [(-1isize, 0isize), (1, 0), (0, -1), (0, 1)] {
                            let (a, b) = (ni as isize + di, nj as isize + dj);
                            if a < 0 || b < 0 || a as usize >= lat.nx || b as usize >= lat.ny {
                                continue;
                            }
                            let m = a as usize + lat.nx * b as usize;
                            if is_dyn.contains_key(&m) {
                                continue;
                            }
                            if let Some(ov) = win.intersect(&lat.window(m)) {
                                u += p.beta * ssd(mosaic, s, &static_px, &ov).unwrap_or(0.0);
                            }
                        }
                        u
                    })
                    .collect()
            })
            .collect();
        let mut edges = Vec::new();
        for (a, &(i, t)) in nodes.iter().enumerate() {
            let n = dyn_nodes[i];
            for m in [n + 1, n + lat.nx] {
                if (m == n + 1 && (n + 1) % lat.nx == 0) || m >= lat.len() {
                    continue;
                }
                if let Some(&j) = is_dyn.get(&m) {
                    if let Some(&b) = index.get(&(j, t)) {
                        edges.push((a, b, true));
                    }
                }
            }
            if let Some(&b) = index.get(&(i, t + 1)) {
                edges.push((a, b, false));
            }
        }
        let tables: Vec<Vec<f32>> = edges
            .par_iter()
            .map(|&(a, b, spatial)| {
                let mut tab = vec![0f32; k * k];
                let ((ia, ta), (ib, _)) = (nodes[a], nodes[b]);
                for la in 0..k {
                    for lb in 0..k {
                        tab[la * k + lb] = if spatial {
                            let ov = lat
                                .window(dyn_nodes[ia])
                                .intersect(&lat.window(dyn_nodes[ib]));
                            match (src(ia, ta, la), src(ib, ta, lb), ov) {
                                (Some(sa), Some(sb), Some(ov)) if sa != sb => {
                                    let fb = |x: usize, y: usize| {
                                        mosaic.frames.get(sb)?.as_ref()?.get(x, y)
                                    };
                                    p.beta * ssd(mosaic, sa, &fb, &ov).unwrap_or(0.0)
                                }
                                _ => 0.0,
                            }
                        } else if la == lb {
                            0.0
                        } else {
                            p.gamma
                        };
                    }
                }
                tab
            })
            .collect();
        let graph = Graph::new(
            vec![k; nodes.len()],
            edges.iter().map(|&(a, b, _)| (a, b)).collect(),
        )
        .map_err(|e| PanoramaError::from(CoreError::from(e)))?;
        let problem = ChunkProblem { unary, tables };
        let sol = mrf::solve(&graph, &problem, &p.bp, progress)
            .map_err(|e| PanoramaError::from(CoreError::from(e)))?;
        for (node, &l) in sol.labels.iter().enumerate() {
            let (i, t) = nodes[node];
            if problem.unary[node][l] < FORBIDDEN {
                if let Some(s) = src(i, t, l) {
                    out.insert((dyn_nodes[i], t), s);
                }
            }
        }
        t0 = t1;
    }
    Ok(out)
}
