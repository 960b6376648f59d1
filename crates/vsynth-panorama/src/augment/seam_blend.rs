//! Gradient-domain blending of the seams between dynamic patches from
//! different times (thesis §4.3.6 with Wang et al. 2004's 3D integration).
//!
//! The 3D MRF ([`super::dynamic`]) gives every unseen node a source frame;
//! where neighbouring nodes play different source times (a spatial seam) or
//! a node's source jumps from one time to another (a temporal seam), the
//! fill is cut. Around each seam a band (`seam_band_px` pixels either side
//! in space, `seam_band_frames` frames either side of a jump in time) is
//! re-integrated at full resolution: one 3D (x, y, t) Poisson problem per
//! connected band region and stretch of frames, solved by
//! `vsynth_core::poisson`, whose guidance is the sources' own gradients —
//! along x and y the gradient of the source(s) of the two pixels (their
//! mean across a seam), along t the source's own motion (`I_{s+1} − I_s`,
//! averaged over the source left and the source entered at a jump). Band
//! pixels are unknown, the fill next to the band is the Dirichlet boundary,
//! and pixels the frame itself sees are outside the domain (Neumann; the
//! compositing membrane matches them). The cut is spread over the band
//! instead of showing as a jump.
//!
//! Memory is bounded per solve (`MAX_CELLS` grid cells; a region whose
//! band is larger in area is left unblended). Consecutive stretches share
//! one frame: the previous stretch's blended last frame is the fixed first
//! slice of the next, so the blend does not jump between stretches. The
//! result is sparse: one correction per blended pixel and frame. Stretches
//! are offset by half a chunk from the 3D MRF's chunks, so a jump at a chunk
//! boundary is blended on both sides.

use super::{AugmentParams, AugmentedPanorama};
use crate::error::PanoramaError;
use rayon::prelude::*;
use std::collections::HashMap;
use vsynth_core::poisson::{solve, CellKind, PoissonParams, PoissonProblem};
use vsynth_core::progress::{checkpoint, Progress};

/// Largest grid (cells) of one seam solve.
const MAX_CELLS: usize = 2_000_000;

/// Per frame: `(mosaic pixel index y·width + x, RGB correction)`, sorted.
pub(crate) type SeamDeltas = Vec<Vec<(u32, [f32; 3])>>;

/// Pixel rectangle `[x0, x1) × [y0, y1)`.
#[derive(Debug, Clone, Copy)]
struct Rect {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

/// Content code of a pixel: outside the domain (seen by the frame or no
/// fill), the static background, or source frame `s`.
const OUTSIDE: i64 = -2;
const STATIC: i64 = -1;

impl AugmentedPanorama<'_> {
    /// Content code of mosaic pixel `(x, y)` at time `t` (see [`OUTSIDE`]).
    fn content_code(&self, t: usize, x: usize, y: usize) -> i64 {
        if self.from_frame(t, x, y) {
            return OUTSIDE;
        }
        let n = self.bg.lattice.owner(x, y);
        if let Some(&s) = self.labels.get(&(n, t)) {
            if self.mosaic.frames[s]
                .as_ref()
                .is_some_and(|f| f.get(x, y).is_some())
            {
                return s as i64;
            }
        }
        if self.bg.coverage.get(x, y) {
            STATIC
        } else {
            OUTSIDE
        }
    }

    /// RGB of content `code` at `(x, y)`.
    fn content_value(&self, code: i64, x: usize, y: usize) -> Option<[f32; 3]> {
        if code == STATIC {
            return self.bg.coverage.get(x, y).then(|| {
                let p = self.bg.image.get_pixel(x as u32, y as u32);
                [p[0] as f32, p[1] as f32, p[2] as f32]
            });
        }
        if code < 0 {
            return None;
        }
        let f = self.mosaic.frames.get(code as usize)?.as_ref()?;
        f.get(x, y).map(|p| p.map(|v| v as f32))
    }

    /// The seam correction of `(x, y)` at time `t` (zero off the bands).
    pub(crate) fn seam_delta(&self, t: usize, x: usize, y: usize) -> [f32; 3] {
        let Some(list) = self.seams.get(t) else {
            return [0.0; 3];
        };
        let key = (y * self.mosaic.width + x) as u32;
        match list.binary_search_by_key(&key, |e| e.0) {
            Ok(i) => list[i].1,
            Err(_) => [0.0; 3],
        }
    }
}

/// Pixels node `n` owns (those whose nearest node centre it is), grown by `r`.
fn owner_cell(pano: &AugmentedPanorama, n: usize, r: usize) -> Rect {
    let lat = &pano.bg.lattice;
    let (i, j) = (n % lat.nx, n / lat.nx);
    let (hx, hy) = (lat.step_x / 2, lat.step_y / 2);
    let x0 = (i * lat.step_x).saturating_sub(hx);
    let y0 = (j * lat.step_y).saturating_sub(hy);
    let x1 = if i + 1 == lat.nx {
        lat.width
    } else {
        ((i + 1) * lat.step_x).saturating_sub(hx)
    };
    let y1 = if j + 1 == lat.ny {
        lat.height
    } else {
        ((j + 1) * lat.step_y).saturating_sub(hy)
    };
    Rect {
        x0: x0.saturating_sub(r),
        y0: y0.saturating_sub(r),
        x1: (x1 + r).min(lat.width),
        y1: (y1 + r).min(lat.height),
    }
}

/// Band rectangles per frame around every seam between different source
/// times (spatial: neighbouring nodes; temporal: a source that does not
/// play on).
fn band_rects(pano: &AugmentedPanorama, p: &AugmentParams) -> Vec<Vec<Rect>> {
    let lat = &pano.bg.lattice;
    let nf = pano.mosaic.frames.len();
    let (rs, rt) = (p.seam_band_px, p.seam_band_frames);
    let mut rects: Vec<Vec<Rect>> = vec![Vec::new(); nf];
    for (&(n, t), &s) in &pano.labels {
        if t > 0 {
            if let Some(&prev) = pano.labels.get(&(n, t - 1)) {
                if s != prev + 1 {
                    let r = owner_cell(pano, n, rs);
                    let (lo, hi) = (t.saturating_sub(rt), (t + rt).min(nf));
                    for list in &mut rects[lo..hi] {
                        list.push(r);
                    }
                }
            }
        }
        let (i, j) = (n % lat.nx, n / lat.nx);
        let a = owner_cell(pano, n, 0);
        if i + 1 < lat.nx {
            if let Some(&s2) = pano.labels.get(&(n + 1, t)) {
                if s2 != s {
                    rects[t].push(Rect {
                        x0: a.x1.saturating_sub(rs),
                        y0: a.y0.saturating_sub(rs),
                        x1: (a.x1 + rs).min(lat.width),
                        y1: (a.y1 + rs).min(lat.height),
                    });
                }
            }
        }
        if j + 1 < lat.ny {
            if let Some(&s2) = pano.labels.get(&(n + lat.nx, t)) {
                if s2 != s {
                    rects[t].push(Rect {
                        x0: a.x0.saturating_sub(rs),
                        y0: a.y1.saturating_sub(rs),
                        x1: (a.x1 + rs).min(lat.width),
                        y1: (a.y1 + rs).min(lat.height),
                    });
                }
            }
        }
    }
    rects
}

/// Connected regions (8-connected on the node grid) of the rectangles of
/// frames `[a, b)`: per region its pixel bounding box and, per frame, its
/// rectangles.
fn regions(
    pano: &AugmentedPanorama,
    rects: &[Vec<Rect>],
    a: usize,
    b: usize,
) -> Vec<(Rect, Vec<Vec<Rect>>)> {
    let lat = &pano.bg.lattice;
    let (gw, gh) = (lat.nx, lat.ny);
    let cell = |x: usize, y: usize| {
        let o = lat.owner(x.min(lat.width - 1), y.min(lat.height - 1));
        (o % lat.nx, o / lat.nx)
    };
    let mut mark = vec![false; gw * gh];
    for r in rects[a..b].iter().flatten() {
        let (i0, j0) = cell(r.x0, r.y0);
        let (i1, j1) = cell(r.x1.saturating_sub(1), r.y1.saturating_sub(1));
        for j in j0..=j1 {
            for i in i0..=i1 {
                mark[j * gw + i] = true;
            }
        }
    }
    let mut comp = vec![usize::MAX; gw * gh];
    let mut count = 0;
    for start in 0..gw * gh {
        if !mark[start] || comp[start] != usize::MAX {
            continue;
        }
        let mut stack = vec![start];
        comp[start] = count;
        while let Some(c) = stack.pop() {
            let (i, j) = ((c % gw) as isize, (c / gw) as isize);
            for dj in -1isize..=1 {
                for di in -1isize..=1 {
                    let (x, y) = (i + di, j + dj);
                    if x < 0 || y < 0 || x as usize >= gw || y as usize >= gh {
                        continue;
                    }
                    let q = y as usize * gw + x as usize;
                    if mark[q] && comp[q] == usize::MAX {
                        comp[q] = count;
                        stack.push(q);
                    }
                }
            }
        }
        count += 1;
    }
    let mut out: Vec<(Rect, Vec<Vec<Rect>>)> = (0..count)
        .map(|_| {
            (
                Rect {
                    x0: usize::MAX,
                    y0: usize::MAX,
                    x1: 0,
                    y1: 0,
                },
                vec![Vec::new(); b - a],
            )
        })
        .collect();
    for (dt, list) in rects[a..b].iter().enumerate() {
        for r in list {
            let (i, j) = cell(r.x0, r.y0);
            let c = comp[j * gw + i];
            let Some((bb, per)) = out.get_mut(c) else {
                continue;
            };
            bb.x0 = bb.x0.min(r.x0);
            bb.y0 = bb.y0.min(r.y0);
            bb.x1 = bb.x1.max(r.x1);
            bb.y1 = bb.y1.max(r.y1);
            per[dt].push(*r);
        }
    }
    out
}

/// Mean of the available terms, or 0 without any.
fn mean_terms(terms: &[Option<[f32; 3]>]) -> [f32; 3] {
    let mut acc = [0f32; 3];
    let mut n = 0;
    for t in terms.iter().flatten() {
        for c in 0..3 {
            acc[c] += t[c];
        }
        n += 1;
    }
    if n == 0 {
        return [0.0; 3];
    }
    acc.map(|v| v / n as f32)
}

fn diff(a: Option<[f32; 3]>, b: Option<[f32; 3]>) -> Option<[f32; 3]> {
    let (a, b) = (a?, b?);
    Some([a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

/// The seam corrections of the whole clip (empty lists when disabled).
pub(crate) fn seam_deltas(
    pano: &AugmentedPanorama,
    p: &AugmentParams,
    progress: &dyn Progress,
) -> Result<SeamDeltas, PanoramaError> {
    let nf = pano.mosaic.frames.len();
    if p.seam_band_px == 0 || pano.labels.is_empty() {
        return Ok(vec![Vec::new(); nf]);
    }
    let rects = band_rects(pano, p);
    let mut acc: Vec<HashMap<u32, [f32; 3]>> = vec![HashMap::new(); nf];
    // Stretches are chunk-long but start half a chunk later than the 3D
    // MRF's chunks, so the jumps a chunk boundary may bring lie inside one
    // stretch (blended on both sides) rather than on its edge.
    let chunk = p.chunk_frames.max(2);
    let mut a = 0;
    while a < nf {
        checkpoint(progress)?;
        progress.report("augment", a as f64 / nf as f64, "seam blending");
        let b = if a == 0 { chunk / 2 } else { a + chunk }.clamp(a + 1, nf);
        for (bb, per) in regions(pano, &rects, a, b) {
            let bb = Rect {
                x0: bb.x0.saturating_sub(1),
                y0: bb.y0.saturating_sub(1),
                x1: (bb.x1 + 1).min(pano.mosaic.width),
                y1: (bb.y1 + 1).min(pano.mosaic.height),
            };
            let area = (bb.x1 - bb.x0) * (bb.y1 - bb.y0);
            if area == 0 || MAX_CELLS / area < 2 {
                continue;
            }
            let depth = (MAX_CELLS / area - 1).clamp(1, b - a);
            let mut s0 = a;
            while s0 < b {
                let s1 = (s0 + depth).min(b);
                solve_stretch(pano, &bb, &per[s0 - a..s1 - a], s0, progress, &mut acc)?;
                s0 = s1;
            }
        }
        a = b;
    }
    Ok(acc
        .into_iter()
        .map(|m| {
            let mut v: Vec<(u32, [f32; 3])> = m.into_iter().collect();
            v.sort_unstable_by_key(|e| e.0);
            v
        })
        .collect())
}

/// One 3D solve over `bb` × frames `[s0, s0 + per.len())`, with the previous
/// frame (blended) as a fixed first slice when there is one.
fn solve_stretch(
    pano: &AugmentedPanorama,
    bb: &Rect,
    per: &[Vec<Rect>],
    s0: usize,
    progress: &dyn Progress,
    acc: &mut [HashMap<u32, [f32; 3]>],
) -> Result<(), PanoramaError> {
    let (bw, bh) = (bb.x1 - bb.x0, bb.y1 - bb.y0);
    let plane = bw * bh;
    let lead = usize::from(s0 > 0);
    let depth = per.len() + lead;
    let t_of = |tl: usize| s0 + tl - lead;
    let mw = pano.mosaic.width;
    // Content code per cell, slice by slice.
    let codes: Vec<Vec<i64>> = (0..depth)
        .into_par_iter()
        .map(|tl| {
            let t = t_of(tl);
            (0..plane)
                .map(|i| pano.content_code(t, bb.x0 + i % bw, bb.y0 + i / bw))
                .collect()
        })
        .collect();
    let mut band = vec![false; plane * depth];
    for (dt, list) in per.iter().enumerate() {
        for r in list {
            for y in r.y0.max(bb.y0)..r.y1.min(bb.y1) {
                for x in r.x0.max(bb.x0)..r.x1.min(bb.x1) {
                    band[(dt + lead) * plane + (y - bb.y0) * bw + (x - bb.x0)] = true;
                }
            }
        }
    }
    let n = plane * depth;
    let mut kind = vec![CellKind::Outside; n];
    let mut unknown = 0usize;
    let mut init = [vec![0f32; n], vec![0f32; n], vec![0f32; n]];
    for (tl, slice) in codes.iter().enumerate() {
        let t = t_of(tl);
        for (i, &code) in slice.iter().enumerate() {
            let j = tl * plane + i;
            if code == OUTSIDE {
                continue;
            }
            let (x, y) = (bb.x0 + i % bw, bb.y0 + i / bw);
            let Some(mut v) = pano.content_value(code, x, y) else {
                continue;
            };
            if tl < lead {
                let d = acc[t]
                    .get(&((y * mw + x) as u32))
                    .copied()
                    .unwrap_or([0.0; 3]);
                for c in 0..3 {
                    v[c] += d[c];
                }
            }
            for c in 0..3 {
                init[c][j] = v[c];
            }
            kind[j] = if band[j] && tl >= lead {
                unknown += 1;
                CellKind::Unknown
            } else {
                CellKind::Fixed
            };
        }
    }
    if unknown == 0 {
        return Ok(());
    }
    // Guidance from the sources' gradients.
    let mut guide = [
        [vec![0f32; n], vec![0f32; n], vec![0f32; n]],
        [vec![0f32; n], vec![0f32; n], vec![0f32; n]],
        [vec![0f32; n], vec![0f32; n], vec![0f32; n]],
    ];
    let g: Vec<[[f32; 3]; 3]> = (0..n)
        .into_par_iter()
        .map(|j| {
            let mut out = [[0f32; 3]; 3];
            if kind[j] == CellKind::Outside {
                return out;
            }
            let (tl, i) = (j / plane, j % plane);
            let (lx, ly) = (i % bw, i / bw);
            let (x, y) = (bb.x0 + lx, bb.y0 + ly);
            let cp = codes[tl][i];
            // Along x and y: the mean of the two pixels' sources' gradients.
            for (axis, (dx, dy)) in [(0usize, (1usize, 0usize)), (1, (0, 1))] {
                if lx + dx >= bw || ly + dy >= bh {
                    continue;
                }
                let q = j + dx + dy * bw;
                if kind[q] == CellKind::Outside {
                    continue;
                }
                let cq = codes[tl][i + dx + dy * bw];
                let grad = |c: i64| {
                    diff(
                        pano.content_value(c, x + dx, y + dy),
                        pano.content_value(c, x, y),
                    )
                };
                out[axis] = if cp == cq {
                    mean_terms(&[grad(cp)])
                } else {
                    mean_terms(&[grad(cp), grad(cq)])
                };
            }
            // Along t: the source's own motion.
            if tl + 1 < depth && kind[j + plane] != CellKind::Outside {
                let cq = codes[tl + 1][i];
                let plays_on = (cp >= 0 && cq == cp + 1) || (cp == STATIC && cq == STATIC);
                out[2] = if plays_on {
                    mean_terms(&[diff(
                        pano.content_value(cq, x, y),
                        pano.content_value(cp, x, y),
                    )])
                } else {
                    let left = if cp >= 0 {
                        diff(
                            pano.content_value(cp + 1, x, y),
                            pano.content_value(cp, x, y),
                        )
                    } else {
                        Some([0.0; 3])
                    };
                    let entered = if cq >= 1 {
                        diff(
                            pano.content_value(cq, x, y),
                            pano.content_value(cq - 1, x, y),
                        )
                    } else if cq == STATIC {
                        Some([0.0; 3])
                    } else {
                        None
                    };
                    mean_terms(&[left, entered])
                };
            }
            out
        })
        .collect();
    for (j, gj) in g.iter().enumerate() {
        for axis in 0..3 {
            for c in 0..3 {
                guide[c][axis][j] = gj[axis][c];
            }
        }
    }
    drop(g);
    let params = PoissonParams {
        tolerance: 1e-3,
        max_iterations: 150,
        axis_weights: [1.0, 1.0, 1.0],
        anchor_weight: 0.0,
    };
    let solved: Vec<Result<Vec<f32>, PanoramaError>> = (0..3)
        .into_par_iter()
        .map(|c| {
            let prob = PoissonProblem {
                dims: [bw, bh, depth],
                kind: &kind,
                guide: [&guide[c][0], &guide[c][1], &guide[c][2]],
                initial: &init[c],
            };
            Ok(solve(&prob, &params, progress)?.values)
        })
        .collect();
    let mut planes = Vec::with_capacity(3);
    for s in solved {
        planes.push(s?);
    }
    for j in 0..n {
        if kind[j] != CellKind::Unknown {
            continue;
        }
        let (tl, i) = (j / plane, j % plane);
        let d = [0, 1, 2].map(|c| planes[c][j] - init[c][j]);
        if d.iter().all(|v| v.abs() < 0.25) {
            continue;
        }
        let (x, y) = (bb.x0 + i % bw, bb.y0 + i / bw);
        acc[t_of(tl)].insert((y * mw + x) as u32, d);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::augment::tests::staged_lingering_scene;

    #[test]
    fn a_jump_of_a_nodes_source_in_time_is_spread_over_the_band_and_nothing_else_moves() {
        let (mut m, bg, seg) = staged_lingering_scene(24);
        // Source frame s is brighter by 6·s levels (blue), so a source that
        // plays on brightens by 6 per frame and a jump back shows as a drop.
        for (s, f) in m.frames.iter_mut().enumerate().take(6) {
            if let Some(f) = f.as_mut() {
                for px in f.rgb.chunks_exact_mut(3) {
                    px[2] = px[2].saturating_add(6 * s as u8);
                }
            }
        }
        // The node owning mosaic pixel (20, 20) is unseen from frame 10 on
        // (frame t sees x ≥ 4t); it plays sources 0, 1, 2 at times 10..13
        // and again at 13..16: a jump from 2 back to 0 at time 13.
        let n = bg.lattice.owner(20, 20);
        let mut labels = HashMap::new();
        for t in 10..16 {
            labels.insert((n, t), (t - 10) % 3);
        }
        let mut pano = AugmentedPanorama {
            mosaic: &m,
            bg: &bg,
            seg: &seg,
            labels,
            seams: Vec::new(),
            correction: Vec::new(),
            cell: 1,
            cw: 1,
            ch: 1,
        };
        let cell = owner_cell(&pano, n, 0);
        let step = |pano: &AugmentedPanorama, t: usize| -> f64 {
            let (mut d, mut k) = (0f64, 0usize);
            for y in cell.y0..cell.y1 {
                for x in cell.x0..cell.x1 {
                    let (a, b) = (pano.pixel(t, x, y), pano.pixel(t - 1, x, y));
                    if let (Some(a), Some(b)) = (a, b) {
                        d += a[2] as f64 - b[2] as f64;
                        k += 1;
                    }
                }
            }
            d / k.max(1) as f64
        };
        let before = step(&pano, 13);
        assert!((before + 12.0).abs() < 1.5, "jump before blending {before}");
        let p = AugmentParams::default();
        pano.seams = seam_deltas(&pano, &p, &vsynth_core::NoProgress).unwrap();
        let after = step(&pano, 13);
        assert!(
            after.abs() < 6.0,
            "jump after blending {after} (before {before})"
        );
        // No step inside the band is as large as the jump was.
        for t in 10..17 {
            let d = step(&pano, t);
            assert!(d.abs() < 8.0, "step at {t}: {d}");
        }
        // Far from the node nothing is corrected.
        for t in 0..24 {
            assert_eq!(pano.seam_delta(t, 100, 20), [0.0; 3]);
        }
    }
}
