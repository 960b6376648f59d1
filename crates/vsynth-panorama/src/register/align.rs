//! Topology-independent alignment (§4.3.2.2: sliding window of committed
//! candidates, eq. 4.8 chaining) and topology-dependent re-linking
//! (§4.3.2.3, Table 4.1, overlap test eq. 4.9), in working coordinates.

use nalgebra::Matrix3;
use rayon::prelude::*;
use vsynth_core::progress::{checkpoint, Progress};
use vsynth_core::track::LkPyramid;

use super::features::{overlap_distance, FeatureStore, PairFit};
use super::{EdgeKind, RegisterParams};
use crate::PanoramaError;

/// A measured link, frame `from` → frame `to` (working coordinates).
#[derive(Debug, Clone)]
pub(crate) struct WorkEdge {
    pub from: usize,
    pub to: usize,
    pub fit: PairFit,
    pub kind: EdgeKind,
}

/// Pyramids of one re-linking round's target frames kept at once at most
/// (beyond that they are built per pair, bounding memory on long clips).
const MAX_SHARED_PYRAMIDS: usize = 48;

/// A frame, its confident link (if found) and its best attempt otherwise.
type Attempt = (usize, Option<(usize, PairFit)>, Option<(usize, PairFit)>);

fn inv(m: &Matrix3<f64>) -> Matrix3<f64> {
    m.try_inverse().unwrap_or_else(Matrix3::identity)
}

/// §4.3.2.2: link frames outward from the reference, each to the nearest
/// committed frame in a window whose match has enough inliers.
pub(crate) fn sequential(
    store: &FeatureStore,
    params: &RegisterParams,
    reference: usize,
    progress: &dyn Progress,
    edges: &mut Vec<WorkEdge>,
) -> Result<Vec<Option<Matrix3<f64>>>, PanoramaError> {
    let n = store.frames.len();
    let mut hs: Vec<Option<Matrix3<f64>>> = vec![None; n];
    hs[reference] = Some(Matrix3::identity());
    let order: Vec<(usize, isize)> = (reference + 1..n)
        .map(|i| (i, 1isize))
        .chain((0..reference).rev().map(|i| (i, -1isize)))
        .collect();
    let levels = params.pyramid_levels;
    let mut cache: Vec<(usize, vsynth_core::track::LkPyramid)> = Vec::new();
    for (done, &(i, dir)) in order.iter().enumerate() {
        checkpoint(progress)?;
        progress.report(
            "registration: sequential",
            done as f64 / order.len().max(1) as f64,
            "",
        );
        // Constant-velocity prediction of frame i's warp.
        let prev = i as isize - dir;
        let prev2 = i as isize - 2 * dir;
        let get = |k: isize| {
            if k >= 0 && (k as usize) < n {
                hs[k as usize]
            } else {
                None
            }
        };
        let pred = match (get(prev), get(prev2)) {
            (Some(a), Some(b)) => a * (inv(&b) * a),
            (Some(a), None) => a,
            _ => {
                // Nearest committed frame.
                let Some(k) = (0..n)
                    .filter(|&k| hs[k].is_some())
                    .min_by_key(|&k| k.abs_diff(i))
                else {
                    continue;
                };
                hs[k].unwrap_or_else(Matrix3::identity)
            }
        };
        let d = params.window as isize;
        let mut cands: Vec<usize> = (i as isize - d..=i as isize + d)
            .filter(|&k| k >= 0 && (k as usize) < n && k as usize != i)
            .map(|k| k as usize)
            .filter(|&k| hs[k].is_some())
            .collect();
        cands.sort_by_key(|&k| k.abs_diff(i));
        let pyr_i = store.pyramid(i, levels);
        let mut best: Option<(usize, PairFit)> = None;
        for &j in &cands {
            let hj = hs[j].unwrap_or_else(Matrix3::identity);
            let guess = inv(&hj) * pred;
            if !cache.iter().any(|(k, _)| *k == j) {
                cache.push((j, store.pyramid(j, levels)));
                if cache.len() > 4 {
                    cache.remove(0);
                }
            }
            let Some((_, pyr_j)) = cache.iter().find(|(k, _)| *k == j) else {
                continue;
            };
            if let Some(fit) = store.match_pair(i, j, &guess, &pyr_i, pyr_j, params) {
                let good = fit.inliers >= params.min_inliers;
                if best.as_ref().is_none_or(|(_, b)| fit.inliers > b.inliers) {
                    best = Some((j, fit));
                }
                if good {
                    break;
                }
            }
        }
        cache.push((i, pyr_i));
        if cache.len() > 4 {
            cache.remove(0);
        }
        // Fall back to the most confident candidate when none passed the threshold.
        if let Some((j, fit)) = best.filter(|(_, f)| f.inliers >= params.min_link_inliers) {
            let hj = hs[j].unwrap_or_else(Matrix3::identity);
            hs[i] = Some(hj * fit.h);
            edges.push(WorkEdge {
                from: i,
                to: j,
                fit,
                kind: EdgeKind::Sequential,
            });
        }
    }
    Ok(hs)
}

/// §4.3.2.3 (Table 4.1): re-link every frame to the frames connected in the
/// previous round, closest in time first among those that overlap (eq. 4.9),
/// so frames that revisit the reference's view link to it directly.
pub(crate) fn relink(
    store: &FeatureStore,
    params: &RegisterParams,
    reference: usize,
    tree: &[Option<Matrix3<f64>>],
    seq_edges: &[WorkEdge],
    progress: &dyn Progress,
    edges: &mut Vec<WorkEdge>,
) -> Result<Vec<Option<Matrix3<f64>>>, PanoramaError> {
    let n = store.frames.len();
    let (w, h) = (store.width as f64, store.height as f64);
    let mut hs: Vec<Option<Matrix3<f64>>> = vec![None; n];
    hs[reference] = Some(Matrix3::identity());
    let mut unconnected: Vec<usize> = (0..n)
        .filter(|&i| i != reference && tree[i].is_some())
        .collect();
    let total = unconnected.len().max(1);
    let mut connected_prev: Vec<usize> = vec![reference];
    let mut widened = false;
    while !unconnected.is_empty() {
        checkpoint(progress)?;
        progress.report(
            "registration: re-linking",
            1.0 - unconnected.len() as f64 / total as f64,
            "",
        );
        // Candidates first (cheap), then the pyramids of every frame some
        // candidate list names, built once per round in parallel instead of
        // once per (frame, candidate) pair.
        let cand_lists: Vec<(usize, Option<Matrix3<f64>>, Vec<usize>)> = unconnected
            .par_iter()
            .map(|&i| {
                let Some(ti) = tree[i] else {
                    return (i, None, Vec::new());
                };
                let mut cands: Vec<usize> = connected_prev
                    .iter()
                    .copied()
                    .filter(|&j| {
                        tree[j].is_some_and(|tj| {
                            overlap_distance(&ti, &tj, w, h) <= params.max_overlap_distance
                        })
                    })
                    .collect();
                cands.sort_by_key(|&j| j.abs_diff(i));
                cands.truncate(params.max_candidates);
                (i, Some(ti), cands)
            })
            .collect();
        let mut targets: Vec<usize> = cand_lists
            .iter()
            .flat_map(|(_, _, c)| c.iter().copied())
            .collect();
        targets.sort_unstable();
        targets.dedup();
        let shared: Vec<(usize, LkPyramid)> = if targets.len() <= MAX_SHARED_PYRAMIDS {
            targets
                .par_iter()
                .map(|&j| (j, store.pyramid(j, params.pyramid_levels)))
                .collect()
        } else {
            Vec::new()
        };
        let results: Vec<Attempt> = cand_lists
            .par_iter()
            .map(|(i, ti, cands)| {
                let i = *i;
                let Some(ti) = *ti else {
                    return (i, None, None);
                };
                let mut best: Option<(usize, PairFit)> = None;
                if cands.is_empty() {
                    return (i, None, None);
                }
                let pyr_i = store.pyramid(i, params.pyramid_levels);
                for &j in cands {
                    let tj = tree[j].unwrap_or_else(Matrix3::identity);
                    let guess = inv(&tj) * ti;
                    let own;
                    let pyr_j = match shared.binary_search_by_key(&j, |(k, _)| *k) {
                        Ok(at) => &shared[at].1,
                        Err(_) => {
                            own = store.pyramid(j, params.pyramid_levels);
                            &own
                        }
                    };
                    if let Some(fit) = store.match_pair(i, j, &guess, &pyr_i, pyr_j, params) {
                        if fit.inliers >= params.min_inliers {
                            return (i, Some((j, fit)), None);
                        }
                        if best.as_ref().is_none_or(|(_, b)| fit.inliers > b.inliers) {
                            best = Some((j, fit));
                        }
                    }
                }
                (i, None, best)
            })
            .collect();
        let mut newly = Vec::new();
        for (i, found, _) in &results {
            if let Some((j, fit)) = found {
                let hj = hs[*j].unwrap_or_else(Matrix3::identity);
                hs[*i] = Some(hj * fit.h);
                edges.push(WorkEdge {
                    from: *i,
                    to: *j,
                    fit: fit.clone(),
                    kind: EdgeKind::Relinked,
                });
                newly.push(*i);
            }
        }
        if !newly.is_empty() {
            unconnected.retain(|i| !newly.contains(i));
            connected_prev = newly;
            widened = false;
            continue;
        }
        // Nobody passed: take the single most confident attempt (Table 4.1, 4b).
        let best = results
            .iter()
            .filter_map(|(i, _, b)| b.as_ref().map(|(j, f)| (*i, *j, f.clone())))
            .filter(|(_, _, f)| f.inliers >= params.min_link_inliers)
            .max_by_key(|(_, _, f)| f.inliers);
        if let Some((i, j, fit)) = best {
            let hj = hs[j].unwrap_or_else(Matrix3::identity);
            hs[i] = Some(hj * fit.h);
            edges.push(WorkEdge {
                from: i,
                to: j,
                fit,
                kind: EdgeKind::Relinked,
            });
            unconnected.retain(|&k| k != i);
            connected_prev = vec![i];
            widened = false;
            continue;
        }
        if !widened {
            // Try once against every connected frame before giving up.
            connected_prev = (0..n).filter(|&k| hs[k].is_some()).collect();
            widened = true;
            continue;
        }
        break;
    }
    // Whatever is left keeps its §4.3.2.2 link when that parent is connected.
    let mut changed = true;
    while changed {
        changed = false;
        for e in seq_edges {
            if hs[e.from].is_none() {
                if let Some(hp) = hs[e.to] {
                    hs[e.from] = Some(hp * e.fit.h);
                    changed = true;
                }
            }
        }
    }
    Ok(hs)
}
