//! Candidate patches of one node and their single-linkage clustering (thesis
//! §4.3.3.1, after Colombari et al. 2006 and Jain et al. 1999).
//!
//! A frame is a candidate at a node when its valid mask covers the node's
//! whole window; nodes that no frame covers fully (the ragged border of the
//! mosaic) accept frames covering at least half of the window and compare
//! them on their common valid pixels. Single linkage at a fixed distance
//! threshold is the connected components of the "closer than τ" graph, which
//! union–find computes directly.

use super::lattice::Window;
use super::mosaic::Mosaic;

/// A candidate patch: frame `frame` over a node window, as normalised RGB.
#[derive(Debug, Clone)]
pub struct Patch {
    /// Source frame index.
    pub frame: usize,
    /// `3·area` values in 0..1 (zero where invalid).
    pub rgb: Vec<f32>,
    /// Per-pixel validity (all true for fully covered windows).
    pub valid: Vec<bool>,
}

/// Up to `max` frames covering `win`, evenly spread in time (bounded work per node).
pub fn candidates(
    mosaic: &Mosaic,
    win: &Window,
    max: usize,
    exclude: &dyn Fn(usize) -> bool,
) -> Vec<usize> {
    let mut full: Vec<usize> = mosaic
        .frames
        .iter()
        .enumerate()
        .filter(|(i, f)| {
            !exclude(*i)
                && f.as_ref()
                    .is_some_and(|f| f.covers(win.x0, win.y0, win.x1, win.y1))
        })
        .map(|(i, _)| i)
        .collect();
    if full.is_empty() {
        // Border of the mosaic: partially covering frames.
        let area = win.area();
        full = mosaic
            .frames
            .iter()
            .enumerate()
            .filter(|(i, f)| {
                !exclude(*i)
                    && f.as_ref().is_some_and(|f| {
                        let mut n = 0;
                        for y in win.y0..win.y1 {
                            for x in win.x0..win.x1 {
                                n += f.get(x, y).is_some() as usize;
                            }
                        }
                        2 * n >= area
                    })
            })
            .map(|(i, _)| i)
            .collect();
    }
    spread(full, max)
}

/// Keep at most `max` entries evenly spaced.
pub fn spread(v: Vec<usize>, max: usize) -> Vec<usize> {
    if v.len() <= max || max == 0 {
        return v;
    }
    (0..max)
        .map(|k| v[k * (v.len() - 1) / (max - 1).max(1)])
        .collect()
}

/// Extract frame `frame` over `win`.
pub fn extract(mosaic: &Mosaic, frame: usize, win: &Window) -> Patch {
    let area = win.area();
    let mut rgb = vec![0f32; 3 * area];
    let mut valid = vec![false; area];
    if let Some(f) = mosaic.frames.get(frame).and_then(|f| f.as_ref()) {
        let mut k = 0;
        for y in win.y0..win.y1 {
            for x in win.x0..win.x1 {
                if let Some(p) = f.get(x, y) {
                    valid[k] = true;
                    for c in 0..3 {
                        rgb[3 * k + c] = p[c] as f32 / 255.0;
                    }
                }
                k += 1;
            }
        }
    }
    Patch { frame, rgb, valid }
}

/// Mean squared RGB difference (summed over channels) on common valid pixels,
/// looking at every `stride`-th pixel; `None` without common pixels.
pub fn patch_distance(a: &Patch, b: &Patch, stride: usize) -> Option<f32> {
    let mut s = 0f32;
    let mut n = 0usize;
    let mut k = 0;
    while k < a.valid.len() {
        if a.valid[k] && b.valid[k] {
            for c in 0..3 {
                let d = a.rgb[3 * k + c] - b.rgb[3 * k + c];
                s += d * d;
            }
            n += 1;
        }
        k += stride;
    }
    (n > 0).then(|| s / n as f32)
}

/// Patch variance (eq. 4.18 without the sign): mean squared deviation from
/// the window mean, averaged over channels.
pub fn variance(p: &Patch) -> f32 {
    let mut sum = [0f64; 3];
    let mut sq = [0f64; 3];
    let mut n = 0usize;
    for (k, &v) in p.valid.iter().enumerate() {
        if v {
            for c in 0..3 {
                let x = p.rgb[3 * k + c] as f64;
                sum[c] += x;
                sq[c] += x * x;
            }
            n += 1;
        }
    }
    if n == 0 {
        return 0.0;
    }
    let n = n as f64;
    ((0..3)
        .map(|c| sq[c] / n - (sum[c] / n).powi(2))
        .sum::<f64>()
        / 3.0) as f32
}

/// A cluster of candidate patches at one node.
#[derive(Debug, Clone)]
pub struct Cluster {
    /// Indices into the node's candidate list.
    pub members: Vec<usize>,
    /// Mean patch of the members (validity: valid in any member).
    pub mean: Patch,
}

/// Single-linkage clustering at distance `threshold`, largest clusters first.
pub fn single_linkage(patches: &[Patch], threshold: f32, stride: usize) -> Vec<Cluster> {
    let n = patches.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for i in 0..n {
        for j in i + 1..n {
            if find(&mut parent, i) == find(&mut parent, j) {
                continue;
            }
            if patch_distance(&patches[i], &patches[j], stride).is_some_and(|d| d < threshold) {
                let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                parent[a] = b;
            }
        }
    }
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut root_group = vec![usize::MAX; n];
    for i in 0..n {
        let r = find(&mut parent, i);
        if root_group[r] == usize::MAX {
            root_group[r] = groups.len();
            groups.push(Vec::new());
        }
        groups[root_group[r]].push(i);
    }
    groups.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    groups
        .into_iter()
        .map(|members| {
            let len = patches[members[0]].valid.len();
            let mut rgb = vec![0f32; 3 * len];
            let mut count = vec![0u32; len];
            for &m in &members {
                let p = &patches[m];
                for k in 0..len {
                    if p.valid[k] {
                        count[k] += 1;
                        for c in 0..3 {
                            rgb[3 * k + c] += p.rgb[3 * k + c];
                        }
                    }
                }
            }
            for k in 0..len {
                if count[k] > 0 {
                    for c in 0..3 {
                        rgb[3 * k + c] /= count[k] as f32;
                    }
                }
            }
            let valid = count.iter().map(|&c| c > 0).collect();
            Cluster {
                mean: Patch {
                    frame: patches[members[0]].frame,
                    rgb,
                    valid,
                },
                members,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(frame: usize, v: f32, len: usize) -> Patch {
        Patch {
            frame,
            rgb: vec![v; 3 * len],
            valid: vec![true; len],
        }
    }

    #[test]
    fn single_linkage_chains_close_patches_and_separates_far_ones() {
        // 0.50, 0.52, 0.54 chain (steps under the threshold), 0.9 stands apart.
        let ps = vec![
            flat(0, 0.5, 4),
            flat(1, 0.9, 4),
            flat(2, 0.52, 4),
            flat(3, 0.54, 4),
        ];
        let cl = single_linkage(&ps, 3.0 * 0.03 * 0.03, 1);
        assert_eq!(cl.len(), 2);
        assert_eq!(cl[0].members, vec![0, 2, 3]);
        assert!((cl[0].mean.rgb[0] - 0.52).abs() < 1e-6);
        assert_eq!(cl[1].members, vec![1]);
    }

    #[test]
    fn variance_of_a_two_level_patch_is_a_quarter_of_the_squared_step() {
        let mut p = flat(0, 0.2, 4);
        for c in 0..3 {
            p.rgb[c] = 0.6;
            p.rgb[3 + c] = 0.6;
        }
        assert!((variance(&p) - 0.04).abs() < 1e-6);
        assert_eq!(spread((0..10).collect(), 4), vec![0, 3, 6, 9]);
    }
}
