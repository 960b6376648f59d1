//! The dual-step background MRF (thesis §4.3.3.3, eqs. 4.12–4.14, 4.17–4.18),
//! solved with the shared min-sum BP of `vsynth_core::mrf` (priority schedule,
//! conservative pruning in step one, aggressive in step two, §4.3.3.4).

use super::cluster::{candidates, extract, single_linkage, variance, Patch};
use super::lattice::{Lattice, Window};
use super::mosaic::Mosaic;
use super::BackgroundParams;
use crate::error::PanoramaError;
use rayon::prelude::*;
use vsynth_core::mrf::{self, Graph, TablePotentials};
use vsynth_core::progress::{checkpoint, Progress, SubProgress};
use vsynth_core::CoreError;

/// Step-one labels of one node: its clusters (frames and mean patch).
pub(crate) struct NodeClusters {
    /// Frames of each cluster.
    pub cluster_frames: Vec<Vec<usize>>,
    /// Mean patch of each cluster.
    pub means: Vec<Patch>,
    /// Number of candidate labels `N` at the node.
    pub candidates: usize,
}

/// Mean squared difference of two patches on the overlap of their windows
/// (common valid pixels only); `None` when nothing is shared.
pub(crate) fn overlap_ssd(a: &Patch, wa: &Window, b: &Patch, wb: &Window) -> Option<f32> {
    let ov = wa.intersect(wb)?;
    let (aw, bw) = (wa.x1 - wa.x0, wb.x1 - wb.x0);
    let mut s = 0f32;
    let mut n = 0usize;
    for y in ov.y0..ov.y1 {
        for x in ov.x0..ov.x1 {
            let ka = (y - wa.y0) * aw + (x - wa.x0);
            let kb = (y - wb.y0) * bw + (x - wb.x0);
            if a.valid[ka] && b.valid[kb] {
                for c in 0..3 {
                    let d = a.rgb[3 * ka + c] - b.rgb[3 * kb + c];
                    s += d * d;
                }
                n += 1;
            }
        }
    }
    (n > 0).then(|| s / n as f32)
}

/// Mean squared difference of two frames of the mosaic over `region`.
pub(crate) fn frames_ssd(m: &Mosaic, fa: usize, fb: usize, region: &Window) -> Option<f32> {
    let (a, b) = (m.frames.get(fa)?.as_ref()?, m.frames.get(fb)?.as_ref()?);
    let mut s = 0f32;
    let mut n = 0usize;
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            if let (Some(p), Some(q)) = (a.get(x, y), b.get(x, y)) {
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

fn map_mrf(e: mrf::MrfError) -> PanoramaError {
    PanoramaError::from(CoreError::from(e))
}

/// Cluster the candidates of every node.
pub(crate) fn cluster_nodes(
    mosaic: &Mosaic,
    lat: &Lattice,
    p: &BackgroundParams,
    exclude: &(dyn Fn(usize) -> bool + Sync),
    progress: &dyn Progress,
) -> Result<Vec<NodeClusters>, PanoramaError> {
    let rows: Vec<usize> = (0..lat.ny).collect();
    let mut out = Vec::with_capacity(lat.len());
    // Row by row so cancellation is noticed quickly.
    for chunk in rows.chunks(4) {
        checkpoint(progress)?;
        progress.report(
            "background",
            chunk[0] as f64 / lat.ny as f64,
            "clustering patches",
        );
        let part: Vec<NodeClusters> = chunk
            .par_iter()
            .flat_map_iter(|&j| (0..lat.nx).map(move |i| i + lat.nx * j))
            .collect::<Vec<_>>()
            .into_par_iter()
            .map(|n| {
                let win = lat.window(n);
                let cands = candidates(mosaic, &win, p.max_labels_per_node, &|f| exclude(f));
                let patches: Vec<Patch> = cands.iter().map(|&f| extract(mosaic, f, &win)).collect();
                let mut clusters = single_linkage(&patches, p.cluster_threshold, 2);
                clusters.truncate(p.max_clusters_per_node);
                NodeClusters {
                    candidates: cands.len(),
                    cluster_frames: clusters
                        .iter()
                        .map(|c| c.members.iter().map(|&m| cands[m]).collect())
                        .collect(),
                    means: clusters.into_iter().map(|c| c.mean).collect(),
                }
            })
            .collect();
        out.extend(part);
    }
    Ok(out)
}

/// Step one: choose a cluster per node (eqs. 4.12–4.14). Returns the cluster index per node
/// (0 for nodes without candidates).
pub(crate) fn step_one(
    lat: &Lattice,
    nodes: &[NodeClusters],
    p: &BackgroundParams,
    progress: &dyn Progress,
) -> Result<(Vec<usize>, f64), PanoramaError> {
    let (graph, pot) = step_one_problem(lat, nodes, p)?;
    checkpoint(progress)?;
    let sol = mrf::solve(&graph, &pot, &p.bp_step_one, progress).map_err(map_mrf)?;
    Ok((sol.labels, sol.energy))
}

/// The step-one MRF: graph and potential tables.
pub(crate) fn step_one_problem(
    lat: &Lattice,
    nodes: &[NodeClusters],
    p: &BackgroundParams,
) -> Result<(Graph, TablePotentials), PanoramaError> {
    let graph = Graph::grid_2d(lat.nx, lat.ny, |i, j| {
        nodes[i + lat.nx * j].means.len().max(1)
    })
    .map_err(map_mrf)?;
    let unary: Vec<Vec<f32>> = nodes
        .iter()
        .map(|nc| {
            if nc.means.is_empty() {
                return vec![0.0];
            }
            // Candidate frames of the node, for the persistence prior.
            let mut all: Vec<usize> = nc.cluster_frames.iter().flatten().copied().collect();
            all.sort_unstable();
            let ramp = (0.1 * nc.candidates as f32).max(1.0);
            nc.cluster_frames
                .iter()
                .map(|f| {
                    let r = f.len() as f32 / nc.candidates.max(1) as f32;
                    let (a, b) = f
                        .iter()
                        .fold((usize::MAX, 0), |(a, b), &t| (a.min(t), b.max(t)));
                    // Interior clusters (other content seen both before and after) are transient.
                    let before = all.partition_point(|&t| t < a);
                    let after = all.len() - all.partition_point(|&t| t <= b);
                    let interior = (before.min(after) as f32 / ramp).min(1.0);
                    p.alpha * (1.0 - r * r) + p.persistence_weight * interior
                })
                .collect()
        })
        .collect();
    let tables: Vec<Vec<f32>> = graph
        .edges()
        .par_iter()
        .map(|&(a, b)| {
            let (na, nb) = (&nodes[a], &nodes[b]);
            let (wa, wb) = (lat.window(a), lat.window(b));
            let (la, lb) = (na.means.len().max(1), nb.means.len().max(1));
            let mut t = vec![0f32; la * lb];
            for (i, ma) in na.means.iter().enumerate() {
                for (j, mb) in nb.means.iter().enumerate() {
                    t[i * lb + j] = p.beta * overlap_ssd(ma, &wa, mb, &wb).unwrap_or(0.0);
                }
            }
            t
        })
        .collect();
    let pot = TablePotentials::with_tables(&graph, unary, tables).map_err(map_mrf)?;
    Ok((graph, pot))
}

/// Step two: choose one frame inside each chosen cluster (eqs. 4.17–4.18).
/// Returns the source frame per node (`None` where no frame sees the node).
pub(crate) fn step_two(
    mosaic: &Mosaic,
    lat: &Lattice,
    nodes: &[NodeClusters],
    chosen: &[usize],
    p: &BackgroundParams,
    progress: &dyn Progress,
) -> Result<(Vec<Option<usize>>, f64), PanoramaError> {
    // Labels: the sharpest members of the chosen cluster (pre-pruned to bound work).
    let labels: Vec<Vec<(usize, f32)>> = (0..lat.len())
        .into_par_iter()
        .map(|n| {
            let Some(frames) = nodes[n].cluster_frames.get(chosen[n]) else {
                return Vec::new();
            };
            let win = lat.window(n);
            let mut v: Vec<(usize, f32)> = frames
                .iter()
                .map(|&f| (f, variance(&extract(mosaic, f, &win))))
                .collect();
            v.sort_by(|a, b| b.1.total_cmp(&a.1));
            v.truncate(p.max_labels_step_two.max(1));
            v
        })
        .collect();
    checkpoint(progress)?;
    let graph = Graph::grid_2d(lat.nx, lat.ny, |i, j| labels[i + lat.nx * j].len().max(1))
        .map_err(map_mrf)?;
    let unary: Vec<Vec<f32>> = labels
        .iter()
        .map(|l| {
            if l.is_empty() {
                vec![0.0]
            } else {
                l.iter().map(|&(_, v)| -p.sharpness_weight * v).collect()
            }
        })
        .collect();
    let tables: Vec<Vec<f32>> = graph
        .edges()
        .par_iter()
        .map(|&(a, b)| {
            let (la, lb) = (&labels[a], &labels[b]);
            let (na, nb) = (la.len().max(1), lb.len().max(1));
            let mut t = vec![0f32; na * nb];
            if let Some(ov) = lat.window(a).intersect(&lat.window(b)) {
                for (i, &(fa, _)) in la.iter().enumerate() {
                    for (j, &(fb, _)) in lb.iter().enumerate() {
                        if fa != fb {
                            t[i * nb + j] =
                                p.beta_labels * frames_ssd(mosaic, fa, fb, &ov).unwrap_or(0.0);
                        }
                    }
                }
            }
            t
        })
        .collect();
    checkpoint(progress)?;
    let pot = TablePotentials::with_tables(&graph, unary, tables).map_err(map_mrf)?;
    let sub = SubProgress::new(progress, 0.0, 1.0);
    let sol = mrf::solve(&graph, &pot, &p.bp_step_two, &sub).map_err(map_mrf)?;
    let frames = sol
        .labels
        .iter()
        .zip(&labels)
        .map(|(&l, ls)| ls.get(l).map(|&(f, _)| f))
        .collect();
    Ok((frames, sol.energy))
}
