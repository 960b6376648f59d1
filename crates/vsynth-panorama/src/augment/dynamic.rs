//! Dynamic background labels by a 3D (x, y, t) MRF over the dynamic nodes
//! that the current frame does not see (thesis §4.3.5, eqs. 4.21–4.26).
//!
//! Memory stays bounded: the MRF is solved in temporal chunks, only dynamic
//! nodes (κ above threshold, eq. 4.23) outside the current view become MRF
//! nodes, and every node has `K` labels.
//!
//! Static nodes next to the dynamic region (8-neighbourhood, with
//! `lambda > 0`) join the MRF as the thesis states eq. 4.25: label 0 is the
//! static background, labels `1..K` are source frames played like a dynamic
//! node's, and their temporal pairwise term is `λ` × the mean squared
//! difference of the two contents over the node's window (0 for the static
//! background kept, small for a source playing on over static content,
//! large where a source shows motion or a switch changes the content), so
//! they stay temporally coherent but may follow a dynamic neighbour's
//! moment where the water or foliage spills into them (eq. 4.22 couples
//! them). Static nodes farther away keep the static background; their
//! content enters the MRF nodes' unaries as the fixed side of eq. 4.22.
//!
//! Label `k` of node `n` at time `t` is source frame `base_k(n) + (t − t0)`:
//! keeping `k` from `t` to `t + 1` plays the source forward in time, so the
//! temporal term of eq. 4.24 is `γ` exactly when `k` changes.
//!
//! Chunks are tied in time: a node's source frame at the last time of one
//! chunk is carried into the next, where its continuation (source `s + 1`)
//! is label 0 and any other label at the chunk's first time pays `γ` — eq.
//! 4.24 across the boundary with the previous chunk's label held fixed — so
//! a filled region plays on instead of cutting to another moment. A jump
//! costs `γ` plus the difference between the frame it leaves for and the one
//! it enters (`phase_weight`), so unavoidable jumps land on the same phase of
//! the motion. Each chunk is solved over half a chunk more than it keeps, so
//! the carried labels were chosen knowing what follows. Only one source
//! frame per node is carried, so memory stays bounded.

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

/// Mean squared RGB difference (0..1 units) of frames `a` and `b` over
/// every 4th pixel of `win` in each direction; `None` without common pixels.
fn phase_ssd(mosaic: &Mosaic, a: usize, b: usize, win: &Window) -> Option<f32> {
    let (fa, fb) = (
        mosaic.frames.get(a)?.as_ref()?,
        mosaic.frames.get(b)?.as_ref()?,
    );
    let (mut s, mut n) = (0f32, 0usize);
    for y in (win.y0..win.y1).step_by(4) {
        for x in (win.x0..win.x1).step_by(4) {
            if let (Some(p), Some(q)) = (fa.get(x, y), fb.get(x, y)) {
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

/// The frame a node showing source `s` would show next: `s + 1` when that
/// frame covers `win`, else `s` itself.
fn next_of(mosaic: &Mosaic, s: usize, win: &Window) -> usize {
    let covers = mosaic
        .frames
        .get(s + 1)
        .and_then(|f| f.as_ref())
        .is_some_and(|f| f.covers(win.x0, win.y0, win.x1, win.y1));
    if covers {
        s + 1
    } else {
        s
    }
}

/// Eq. 4.24 with the phase term: 0 when source `to` continues `from`, else
/// `γ + δ·SSD(next_of(from), to)`.
fn jump_cost(mosaic: &Mosaic, p: &AugmentParams, from: usize, to: usize, win: &Window) -> f32 {
    if to == from + 1 {
        return 0.0;
    }
    let next = next_of(mosaic, from, win);
    p.gamma + p.phase_weight * phase_ssd(mosaic, next, to, win).unwrap_or(0.0)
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

/// Up to `k` base frames for a chunk of `len` frames (label `l` plays source
/// `base_l + dt` at chunk time `dt`) over a node's clean frames `clean`:
/// `cont` (the previous chunk's continuation) first when it is clean, then
/// greedily the base playing cleanly at the most chunk times no chosen base
/// covers, then bases clean for most of the chunk, spread over the clip.
pub(crate) fn chunk_bases(clean: &[bool], len: usize, k: usize, cont: Option<usize>) -> Vec<usize> {
    let nf = clean.len();
    let valid = |b: usize, dt: usize| b + dt < nf && clean[b + dt];
    let mut chosen: Vec<usize> = Vec::with_capacity(k);
    let mut covered = vec![false; len];
    let take = |b: usize, chosen: &mut Vec<usize>, covered: &mut Vec<bool>| {
        chosen.push(b);
        for (dt, c) in covered.iter_mut().enumerate() {
            *c |= valid(b, dt);
        }
    };
    if let Some(c) = cont.filter(|&c| valid(c, 0)) {
        take(c, &mut chosen, &mut covered);
    }
    while chosen.len() < k {
        let mut best = (0usize, 0usize);
        for b in 0..nf {
            if chosen.contains(&b) {
                continue;
            }
            let gain = (0..len).filter(|&dt| !covered[dt] && valid(b, dt)).count();
            if gain > best.0 {
                best = (gain, b);
            }
        }
        if best.0 == 0 {
            break;
        }
        take(best.1, &mut chosen, &mut covered);
    }
    if chosen.len() < k {
        let full: Vec<usize> = (0..nf)
            .filter(|b| {
                !chosen.contains(b) && (0..len).filter(|&dt| valid(*b, dt)).count() * 2 >= len
            })
            .collect();
        let room = k - chosen.len();
        chosen.extend(crate::background::cluster::spread(full, room));
    }
    chosen
}

/// What a label of an MRF node shows: the static background (label 0 of a
/// static node next to the dynamic region) or a source frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Content {
    Static,
    Frame(usize),
}

/// Mean squared RGB difference (0..1 units) between contents `a` and `b`
/// over `region`; `None` without common pixels.
fn content_ssd(
    mosaic: &Mosaic,
    bg: &BackgroundResult,
    a: Content,
    b: Content,
    region: &Window,
) -> Option<f32> {
    let px = |c: Content, x: usize, y: usize| -> Option<[u8; 3]> {
        match c {
            Content::Frame(s) => mosaic.frames.get(s)?.as_ref()?.get(x, y),
            Content::Static => bg.coverage.get(x, y).then(|| {
                let q = bg.image.get_pixel(x as u32, y as u32);
                [q[0], q[1], q[2]]
            }),
        }
    };
    let (mut s, mut n) = (0f32, 0usize);
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            if let (Some(p), Some(q)) = (px(a, x, y), px(b, x, y)) {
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

/// Static nodes next to (8-neighbourhood) a dynamic node and seen by some
/// frame: the nodes near the static/dynamic boundary that eq. 4.25 governs.
fn boundary_static_nodes(bg: &BackgroundResult, is_dynamic: &[bool]) -> Vec<usize> {
    let lat = &bg.lattice;
    (0..lat.len())
        .filter(|&n| !is_dynamic.get(n).copied().unwrap_or(false))
        .filter(|&n| {
            let (i, j) = ((n % lat.nx) as isize, (n / lat.nx) as isize);
            let near = (-1isize..=1)
                .flat_map(|dj| (-1isize..=1).map(move |di| (i + di, j + dj)))
                .filter(|&(a, b)| {
                    a >= 0 && b >= 0 && (a as usize) < lat.nx && (b as usize) < lat.ny
                })
                .any(|(a, b)| {
                    is_dynamic
                        .get(a as usize + lat.nx * b as usize)
                        .copied()
                        .unwrap_or(false)
                });
            let (cx, cy) = lat.center(n % lat.nx, n / lat.nx);
            near && bg.coverage.get(cx, cy)
        })
        .collect()
}

/// Source frame per (node, time) for times where the node is unseen: every
/// dynamic node, and the static nodes next to them that take a source frame
/// instead of the static background (eq. 4.25 decides; the static
/// background is their label 0 and is not listed).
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
    let dyn_only: Vec<usize> = (0..lat.len())
        .filter(|&n| seg.dynamic_nodes.get(n).copied().unwrap_or(false))
        .collect();
    let mut out = HashMap::new();
    if dyn_only.is_empty() {
        return Ok(out);
    }
    // MRF node set: the dynamic nodes, then (with λ > 0) the static nodes
    // on the boundary; `n_dyn` separates them.
    let n_dyn = dyn_only.len();
    let mut dyn_nodes = dyn_only;
    if p.lambda > 0.0 {
        dyn_nodes.extend(boundary_static_nodes(bg, &seg.dynamic_nodes));
    }
    let is_static = |i: usize| i >= n_dyn;
    // Clean frames per node.
    let clean_sets: Vec<Vec<bool>> = dyn_nodes
        .par_iter()
        .map(|&n| {
            let win = lat.window(n);
            (0..nf).map(|f| clean(mosaic, seg, f, &win)).collect()
        })
        .collect();
    let k = p.dynamic_labels.max(1);
    // Static nodes: label 0 is the static background, so one source fewer.
    let k_src = |i: usize| if is_static(i) { k.saturating_sub(1) } else { k };
    let is_dyn: HashMap<usize, usize> =
        dyn_nodes.iter().enumerate().map(|(i, &n)| (n, i)).collect();
    let chunk = p.chunk_frames.max(2);
    // Per node index: its content at the last time of the previous chunk
    // (eq. 4.24 / 4.25 across the boundary).
    let mut carry: HashMap<usize, Content> = HashMap::new();
    let overlap = chunk / 2;
    let mut t0 = 0;
    while t0 < nf {
        checkpoint(progress)?;
        progress.report("augment", t0 as f64 / nf as f64, "dynamic background");
        let t1 = (t0 + chunk).min(nf);
        // Solved over [t0, te), kept over [t0, t1): the labels carried out
        // of the chunk were chosen knowing the next `overlap` frames.
        let te = (t1 + overlap).min(nf);
        // Bases: the continuation of the previous chunk's label first, then
        // greedily the sources that play cleanly at the most times of the
        // chunk no chosen label covers yet.
        // Without a clean continuation, the first base is the clean source
        // closest in phase to what the node showed (a re-entry).
        let bases: Vec<Vec<usize>> = clean_sets
            .par_iter()
            .enumerate()
            .map(|(i, cs)| {
                let horizon = te - t0;
                let first = match carry.get(&i) {
                    Some(&Content::Frame(s)) => {
                        if s + 1 < nf && cs[s + 1] {
                            Some(s + 1)
                        } else {
                            let win = lat.window(dyn_nodes[i]);
                            let next = next_of(mosaic, s, &win);
                            (0..nf)
                                .filter(|&b| cs[b])
                                .filter_map(|b| phase_ssd(mosaic, next, b, &win).map(|e| (e, b)))
                                .min_by(|a, b| a.0.total_cmp(&b.0))
                                .map(|(_, b)| b)
                        }
                    }
                    _ => None,
                };
                chunk_bases(cs, horizon, k_src(i), first)
            })
            .collect();
        // MRF nodes: (node index, t) unseen by frame t.
        let mut index = HashMap::new();
        let mut nodes = Vec::new();
        for t in t0..te {
            for (i, &n) in dyn_nodes.iter().enumerate() {
                let win = lat.window(n);
                let seen = mosaic.frames[t]
                    .as_ref()
                    .is_some_and(|f| f.covers(win.x0, win.y0, win.x1, win.y1));
                if !seen && (is_static(i) || !bases[i].is_empty()) {
                    index.insert((i, t), nodes.len());
                    nodes.push((i, t));
                }
            }
        }
        if nodes.is_empty() {
            t0 = t1;
            continue;
        }
        // Label `l` of node `i` at time `t`: a dynamic node's `l`-th base
        // played from `t0`; a static node's label 0 is the static background,
        // label `l ≥ 1` its `(l − 1)`-th base.
        let content = |i: usize, t: usize, l: usize| -> Option<Content> {
            if is_static(i) {
                if l == 0 {
                    return Some(Content::Static);
                }
                return bases[i].get(l - 1).map(|b| Content::Frame(b + (t - t0)));
            }
            bases[i].get(l).map(|b| Content::Frame(b + (t - t0)))
        };
        let src = |i: usize, t: usize, l: usize| match content(i, t, l) {
            Some(Content::Frame(s)) => Some(s),
            _ => None,
        };
        // The temporal pairwise term from `a` at `t` to `b` at `t + 1` of
        // node `i`: eq. 4.24 (γ unless the source plays on, plus the phase
        // term) for dynamic nodes, eq. 4.25 (λ·SSD of the two contents over
        // the node's window) for static ones.
        let temporal = |i: usize, a: Content, b: Content| -> f32 {
            let win = lat.window(dyn_nodes[i]);
            if is_static(i) {
                if a == b && a == Content::Static {
                    return 0.0;
                }
                return p.lambda * content_ssd(mosaic, bg, a, b, &win).unwrap_or(0.0);
            }
            match (a, b) {
                (Content::Frame(sa), Content::Frame(sb)) => jump_cost(mosaic, p, sa, sb, &win),
                _ => p.gamma,
            }
        };
        let unary: Vec<Vec<f32>> = nodes
            .par_iter()
            .map(|&(i, t)| {
                let n = dyn_nodes[i];
                let win = lat.window(n);
                (0..k)
                    .map(|l| {
                        let Some(c) = content(i, t, l) else {
                            return FORBIDDEN;
                        };
                        if let Content::Frame(s) = c {
                            if s >= nf || !clean_sets[i][s] {
                                return FORBIDDEN;
                            }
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
                        let mut u = match c {
                            Content::Frame(s) => {
                                p.alpha * ssd(mosaic, s, &cur, &win).unwrap_or(0.0)
                            }
                            Content::Static => {
                                let st = |x: usize, y: usize| {
                                    bg.coverage.get(x, y).then(|| {
                                        let q = bg.image.get_pixel(x as u32, y as u32);
                                        [q[0], q[1], q[2]]
                                    })
                                };
                                let (mut acc, mut cnt) = (0f32, 0usize);
                                for y in win.y0..win.y1 {
                                    for x in win.x0..win.x1 {
                                        if let (Some(a), Some(b)) = (st(x, y), cur(x, y)) {
                                            for ch in 0..3 {
                                                let d = (a[ch] as f32 - b[ch] as f32) / 255.0;
                                                acc += d * d;
                                            }
                                            cnt += 1;
                                        }
                                    }
                                }
                                p.alpha * if cnt > 0 { acc / cnt as f32 } else { 0.0 }
                            }
                        };
                        // Eq. 4.24 / 4.25 against the previous chunk's (fixed) label.
                        if t == t0 {
                            if let Some(&prev) = carry.get(&i) {
                                u += temporal(i, prev, c);
                            }
                        }
                        // Eq. 4.22 against static neighbours outside the MRF (their content is fixed).
                        let (ni, nj) = (n % lat.nx, n / lat.nx);
                        for (di, dj) in [(-1isize, 0isize), (1, 0), (0, -1), (0, 1)] {
                            let (a, b) = (ni as isize + di, nj as isize + dj);
                            if a < 0 || b < 0 || a as usize >= lat.nx || b as usize >= lat.ny {
                                continue;
                            }
                            let m = a as usize + lat.nx * b as usize;
                            // Dynamic neighbours and boundary nodes in this
                            // frame's MRF are pairwise terms (or, seen by the
                            // frame, no term); the rest show the static background.
                            if is_dyn
                                .get(&m)
                                .is_some_and(|&j| !is_static(j) || index.contains_key(&(j, t)))
                            {
                                continue;
                            }
                            if let Some(ov) = win.intersect(&lat.window(m)) {
                                u += p.beta
                                    * content_ssd(mosaic, bg, c, Content::Static, &ov)
                                        .unwrap_or(0.0);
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
                            // Eq. 4.22 over the windows' overlap.
                            let ov = lat
                                .window(dyn_nodes[ia])
                                .intersect(&lat.window(dyn_nodes[ib]));
                            match (content(ia, ta, la), content(ib, ta, lb), ov) {
                                (Some(ca), Some(cb), Some(ov)) if ca != cb => {
                                    p.beta * content_ssd(mosaic, bg, ca, cb, &ov).unwrap_or(0.0)
                                }
                                _ => 0.0,
                            }
                        } else if la == lb && !is_static(ia) {
                            0.0
                        } else {
                            match (content(ia, ta, la), content(ib, ta + 1, lb)) {
                                (Some(ca), Some(cb)) => temporal(ia, ca, cb),
                                _ => p.gamma,
                            }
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
        let mut next = HashMap::new();
        for (node, &l) in sol.labels.iter().enumerate() {
            let (i, t) = nodes[node];
            if t < t1 && problem.unary[node][l] < FORBIDDEN {
                if let Some(c) = content(i, t, l) {
                    if let Some(s) = src(i, t, l) {
                        out.insert((dyn_nodes[i], t), s);
                    }
                    if t + 1 == t1 {
                        next.insert(i, c);
                    }
                }
            }
        }
        carry = next;
        t0 = t1;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::chunk_bases;

    #[test]
    fn chunk_labels_cover_every_time_some_source_plays_cleanly_and_continue_first() {
        // Clean runs 10..20 and 40..60 of 80 frames; a chunk of 16 frames.
        let clean: Vec<bool> = (0..80)
            .map(|f| (10..20).contains(&f) || (40..60).contains(&f))
            .collect();
        let b = chunk_bases(&clean, 16, 3, None);
        for dt in 0..16 {
            assert!(
                b.iter().any(|&s| s + dt < 80 && clean[s + dt]),
                "time {dt} uncovered by {b:?}"
            );
        }
        assert_eq!(b.len(), 3);
        // The continuation comes first when clean, and is dropped when not.
        assert_eq!(chunk_bases(&clean, 16, 3, Some(12))[0], 12);
        assert!(!chunk_bases(&clean, 16, 3, Some(25)).contains(&25));
    }
}
