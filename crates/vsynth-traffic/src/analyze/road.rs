//! Road geometry of the analysis (thesis §2.3.1, §2.3.2.1): the horizon
//! estimated from how window widths shrink toward it, and the lanes found by
//! grouping vehicles whose window paths run along one line.

use super::AnalyzeParams;
use crate::annotation::VehicleAnnotation;
use crate::model::VehicleModel;
use crate::scene::Road;

/// Window bottom-centre path of a model over its span: (bottom row, centre x, width).
fn path(m: &VehicleModel) -> Vec<(f64, f64, f64)> {
    (m.first_frame..=m.last_frame)
        .map(|t| {
            let w = m.trajectory.at(t as f64);
            (w.y1, (w.x0 + w.x1) / 2.0, w.width())
        })
        .collect()
}

/// Least-squares line `v = a + b·u` through `(u, v)` pairs; None when `u` does not vary.
fn line_fit(pts: impl Iterator<Item = (f64, f64)> + Clone) -> Option<(f64, f64)> {
    let n = pts.clone().count() as f64;
    if n < 2.0 {
        return None;
    }
    let (su, sv) = pts
        .clone()
        .fold((0.0, 0.0), |(a, b), (u, v)| (a + u, b + v));
    let (mu, mv) = (su / n, sv / n);
    let (mut cov, mut var) = (0.0, 0.0);
    for (u, v) in pts {
        cov += (u - mu) * (v - mv);
        var += (u - mu) * (u - mu);
    }
    (var > 1e-9).then(|| {
        let b = cov / var;
        (mv - b * mu, b)
    })
}

/// Horizon estimate of one vehicle: on a flat road seen by a pinhole camera the window
/// width is proportional to its bottom row's distance below the horizon, so the width
/// regressed on the bottom row vanishes at the horizon.
fn horizon_of(p: &[(f64, f64, f64)]) -> Option<f64> {
    let (a, b) = line_fit(p.iter().map(|q| (q.0, q.2)))?;
    // Width must grow toward the bottom of the image.
    (b > 1e-3).then(|| -a / b)
}

/// Estimate the horizon and group vehicles into lanes by where they were filmed: two
/// vehicles share a lane when the straight path of one's window bottom centre passes
/// within a third of the other's width along the other's observed rows (rows where both
/// paths are defined, extrapolated when they do not overlap). Lanes are numbered left to
/// right by their path's column at the lowest observed row.
pub(super) fn assign_lanes(
    models: &mut [VehicleModel],
    ann: &[VehicleAnnotation],
    params: &AnalyzeParams,
    width: u32,
    height: u32,
) -> Road {
    let paths: Vec<Vec<(f64, f64, f64)>> = models.iter().map(path).collect();
    let min_front = models
        .iter()
        .flat_map(|m| m.front_row.iter().copied())
        .fold(f32::INFINITY, f32::min) as f64;
    let mut hs: Vec<f64> = paths
        .iter()
        .filter_map(|p| horizon_of(p))
        .filter(|h| h.is_finite() && *h < min_front - 1.0 && *h > -(height as f64) * 2.0)
        .collect();
    hs.sort_by(|a, b| a.total_cmp(b));
    let horizon = params
        .horizon_y
        .or_else(|| hs.get(hs.len() / 2).copied())
        .unwrap_or(min_front - 0.25 * height as f64);
    // Column of each path as a line in the row: x = a + b·y.
    let lines: Vec<Option<(f64, f64)>> = paths
        .iter()
        .map(|p| line_fit(p.iter().map(|q| (q.0, q.1))))
        .collect();
    let same = |i: usize, j: usize| -> bool {
        let Some(li) = lines[i] else {
            return false;
        };
        // Mean distance of j's observed centres from i's line, in units of j's width.
        let d = paths[j]
            .iter()
            .map(|q| ((li.0 + li.1 * q.0 - q.1) / q.2.max(1.0)).abs())
            .sum::<f64>()
            / paths[j].len().max(1) as f64;
        d < 1.0 / 3.0
    };
    let n = models.len();
    let mut group: Vec<usize> = (0..n).collect();
    fn root(g: &mut [usize], mut i: usize) -> usize {
        while g[i] != i {
            g[i] = g[g[i]];
            i = g[i];
        }
        i
    }
    for i in 0..n {
        for j in i + 1..n {
            if same(i, j) && same(j, i) {
                let (a, b) = (root(&mut group, i), root(&mut group, j));
                group[a] = b;
            }
        }
    }
    // Order groups by their mean column at the lowest row any vehicle was seen at.
    let bottom = paths
        .iter()
        .flat_map(|p| p.iter().map(|q| q.0))
        .fold(f64::NEG_INFINITY, f64::max)
        .min(height as f64);
    let col = |i: usize| match lines[i] {
        Some((a, b)) => a + b * bottom,
        None => paths[i].last().map(|q| q.1).unwrap_or(0.0),
    };
    let mut roots: Vec<usize> = (0..n).map(|i| root(&mut group, i)).collect();
    let mut keys: Vec<(f64, usize)> = Vec::new();
    let mut uniq: Vec<usize> = roots.clone();
    uniq.sort_unstable();
    uniq.dedup();
    for r in &uniq {
        let members: Vec<usize> = (0..n).filter(|i| roots[*i] == *r).collect();
        let x = members.iter().map(|&i| col(i)).sum::<f64>() / members.len() as f64;
        keys.push((x, *r));
    }
    keys.sort_by(|a, b| a.0.total_cmp(&b.0));
    for r in roots.iter_mut() {
        *r = keys.iter().position(|k| k.1 == *r).unwrap_or(0);
    }
    let mut lanes = 0;
    for (i, m) in models.iter_mut().enumerate() {
        m.lane = ann[i].lane.unwrap_or(roots[i]);
        m.keyframes = ann[i].keyframes.clone();
        lanes = lanes.max(m.lane + 1);
    }
    Road {
        horizon_y: horizon,
        focal_px: params.focal_px.unwrap_or(width as f64),
        camera_height_m: params.camera_height_m,
        lanes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_fit_recovers_an_exact_line_and_refuses_a_constant_abscissa() {
        let pts = [(0.0, 1.0), (1.0, 3.0), (2.0, 5.0), (4.0, 9.0)];
        let (a, b) = line_fit(pts.iter().copied()).expect("varies");
        assert!((a - 1.0).abs() < 1e-12 && (b - 2.0).abs() < 1e-12);
        assert!(line_fit([(1.0, 2.0), (1.0, 5.0)].iter().copied()).is_none());
        assert!(line_fit([(1.0, 2.0)].iter().copied()).is_none());
    }

    #[test]
    fn the_horizon_is_where_the_window_width_would_vanish() {
        // Width = 0.5 · (row − 100): the horizon is row 100.
        let p: Vec<(f64, f64, f64)> = (0..10)
            .map(|i| {
                let row = 150.0 + 10.0 * i as f64;
                (row, 320.0, 0.5 * (row - 100.0))
            })
            .collect();
        let h = horizon_of(&p).expect("widths grow downward");
        assert!((h - 100.0).abs() < 1e-9, "{h}");
        // Widths shrinking toward the bottom give no horizon.
        let upside: Vec<(f64, f64, f64)> = p.iter().map(|q| (q.0, q.1, 200.0 - q.2)).collect();
        assert!(horizon_of(&upside).is_none());
    }
}
