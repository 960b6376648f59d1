//! Shi–Tomasi "good features to track" [Shi & Tomasi 94] (thesis §4.3.2.1:
//! the KLT features that the panorama registration tracks with
//! [`super::track_points`]).
//!
//! Score = smallest eigenvalue of the structure tensor summed over a
//! `(2r+1)²` window of Scharr gradients; keep local maxima (3×3) above
//! `quality × best score`, then pick strongest first with a minimum distance
//! between corners (grid-accelerated).

use rayon::prelude::*;

use crate::geometry::BinaryMask;
use crate::imgproc::gradient::scharr;
use crate::imgproc::Plane;
use crate::CoreError;

/// Parameters of [`shi_tomasi`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct CornerParams {
    /// Keep at most this many corners (strongest first).
    pub max_corners: usize,
    /// Relative threshold: score ≥ `quality × max score` (0..1).
    pub quality: f32,
    /// Minimum Euclidean distance between two kept corners, pixels.
    pub min_distance: f32,
    /// Half-size of the structure-tensor window.
    pub window_radius: usize,
    /// Ignore this many pixels at the image border.
    pub border: usize,
}

impl Default for CornerParams {
    fn default() -> Self {
        Self {
            max_corners: 500,
            quality: 0.01,
            min_distance: 8.0,
            window_radius: 2,
            border: 8,
        }
    }
}

/// A detected corner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corner {
    pub position: [f32; 2],
    /// Minimum eigenvalue of the (window-summed) structure tensor.
    pub score: f32,
}

/// Detect corners in `plane` (luma 0..1); `mask`, when given, must have the
/// plane's size and restricts detection to its set pixels.
pub fn shi_tomasi(
    plane: &Plane,
    mask: Option<&BinaryMask>,
    params: &CornerParams,
) -> Result<Vec<Corner>, CoreError> {
    if !(params.quality.is_finite() && (0.0..=1.0).contains(&params.quality)) {
        return Err(CoreError::invalid("quality", "0..=1", params.quality));
    }
    if !(params.min_distance.is_finite() && params.min_distance >= 0.0) {
        return Err(CoreError::invalid(
            "min_distance",
            "a finite non-negative number",
            params.min_distance,
        ));
    }
    if params.window_radius == 0 || params.window_radius > 32 {
        return Err(CoreError::invalid(
            "window_radius",
            "1..=32",
            params.window_radius,
        ));
    }
    if let Some(m) = mask {
        if m.width != plane.width || m.height != plane.height {
            return Err(CoreError::invalid(
                "mask size",
                format!("{}x{}", plane.width, plane.height),
                format!("{}x{}", m.width, m.height),
            ));
        }
    }
    let (w, h) = (plane.width, plane.height);
    let r = params.window_radius;
    let b = params.border.max(r + 1);
    if w <= 2 * b + 2 || h <= 2 * b + 2 || params.max_corners == 0 {
        return Ok(Vec::new());
    }
    let (gx, gy) = scharr(plane);
    // Window sums of the tensor entries via a horizontal then vertical box pass.
    let tensor = |f: &(dyn Fn(usize) -> f32 + Sync)| -> Vec<f32> {
        let mut rows = vec![0.0f32; w * h];
        rows.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            let mut acc = 0.0;
            for x in 0..(2 * r + 1).min(w) {
                acc += f(y * w + x);
            }
            for (x, v) in row.iter_mut().enumerate().take(w - r).skip(r) {
                *v = acc;
                if x + r + 1 < w {
                    acc += f(y * w + x + r + 1) - f(y * w + x - r);
                }
            }
        });
        let mut out = vec![0.0f32; w * h];
        out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            if y < r || y + r >= h {
                return;
            }
            for (x, v) in row.iter_mut().enumerate() {
                let mut acc = 0.0;
                for yy in y - r..=y + r {
                    acc += rows[yy * w + x];
                }
                *v = acc;
            }
        });
        out
    };
    let sxx = tensor(&|i| gx.data[i] * gx.data[i]);
    let sxy = tensor(&|i| gx.data[i] * gy.data[i]);
    let syy = tensor(&|i| gy.data[i] * gy.data[i]);
    let score: Vec<f32> = (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (a, c, d) = (sxx[i], sxy[i], syy[i]);
            0.5 * (a + d - ((a - d) * (a - d) + 4.0 * c * c).sqrt())
        })
        .collect();
    let inside = |x: usize, y: usize| {
        x >= b && y >= b && x < w - b && y < h - b && mask.is_none_or(|m| m.get(x, y))
    };
    let best = (0..w * h)
        .filter(|&i| inside(i % w, i / w))
        .map(|i| score[i])
        .fold(0.0f32, f32::max);
    if best <= 1e-12 {
        return Ok(Vec::new());
    }
    let thr = params.quality * best;
    let mut cands: Vec<Corner> = (b..h - b)
        .into_par_iter()
        .flat_map_iter(|y| {
            let score = &score;
            (b..w - b).filter_map(move |x| {
                let s = score[y * w + x];
                if s < thr || !inside(x, y) {
                    return None;
                }
                // 3×3 non-maximum suppression (ties broken by index).
                for dy in -1isize..=1 {
                    for dx in -1isize..=1 {
                        if dx == 0 && dy == 0 {
                            continue;
                        }
                        let j = ((y as isize + dy) as usize) * w + (x as isize + dx) as usize;
                        if score[j] > s || (score[j] == s && j < y * w + x) {
                            return None;
                        }
                    }
                }
                Some(Corner {
                    position: [x as f32, y as f32],
                    score: s,
                })
            })
        })
        .collect();
    cands.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then(a.position[1].total_cmp(&b.position[1]))
            .then(a.position[0].total_cmp(&b.position[0]))
    });
    // Greedy minimum-distance selection on a grid of min_distance cells.
    let md = params.min_distance.max(1.0);
    let cell = md;
    let (gw, gh) = (
        (w as f32 / cell).ceil() as usize + 1,
        (h as f32 / cell).ceil() as usize + 1,
    );
    let mut grid: Vec<Vec<[f32; 2]>> = vec![Vec::new(); gw * gh];
    let mut out = Vec::new();
    for c in cands {
        let (cx, cy) = (
            (c.position[0] / cell) as usize,
            (c.position[1] / cell) as usize,
        );
        let mut ok = true;
        'outer: for gy in cy.saturating_sub(1)..=(cy + 1).min(gh - 1) {
            for gxi in cx.saturating_sub(1)..=(cx + 1).min(gw - 1) {
                for p in &grid[gy * gw + gxi] {
                    let (dx, dy) = (p[0] - c.position[0], p[1] - c.position[1]);
                    if dx * dx + dy * dy < params.min_distance * params.min_distance {
                        ok = false;
                        break 'outer;
                    }
                }
            }
        }
        if ok {
            grid[cy * gw + cx].push(c.position);
            out.push(c);
            if out.len() >= params.max_corners {
                break;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// White squares on black: their corners are the only corners.
    fn squares() -> (Plane, Vec<[f32; 2]>) {
        let (w, h) = (120, 90);
        let mut p = Plane::new(w, h, 0.1);
        let rects = [(20usize, 20usize, 50usize, 45usize), (70, 30, 100, 70)];
        let mut truth = Vec::new();
        for &(x0, y0, x1, y1) in &rects {
            for y in y0..y1 {
                for x in x0..x1 {
                    p.set(x, y, 0.9);
                }
            }
            // Edges lie between pixels x0-1 and x0, etc.
            for (cx, cy) in [(x0, y0), (x1, y0), (x0, y1), (x1, y1)] {
                truth.push([cx as f32 - 0.5, cy as f32 - 0.5]);
            }
        }
        (p, truth)
    }

    #[test]
    fn finds_the_eight_corners_of_two_squares_and_nothing_on_edges() {
        let (p, truth) = squares();
        let params = CornerParams {
            quality: 0.1,
            ..CornerParams::default()
        };
        let cs = shi_tomasi(&p, None, &params).unwrap();
        assert_eq!(cs.len(), 8, "{cs:?}");
        for t in &truth {
            let d = cs
                .iter()
                .map(|c| (c.position[0] - t[0]).hypot(c.position[1] - t[1]))
                .fold(f32::MAX, f32::min);
            assert!(d <= 2.5, "corner {t:?} missed by {d}");
        }
    }

    #[test]
    fn min_distance_max_corners_and_mask_are_honoured() {
        let (p, _) = squares();
        let params = CornerParams {
            quality: 0.1,
            min_distance: 40.0,
            ..CornerParams::default()
        };
        let cs = shi_tomasi(&p, None, &params).unwrap();
        for (i, a) in cs.iter().enumerate() {
            for b in &cs[i + 1..] {
                assert!(
                    (a.position[0] - b.position[0]).hypot(a.position[1] - b.position[1]) >= 40.0
                );
            }
        }
        assert!(cs.len() < 8);
        let few = shi_tomasi(
            &p,
            None,
            &CornerParams {
                max_corners: 3,
                quality: 0.1,
                ..CornerParams::default()
            },
        )
        .unwrap();
        assert_eq!(few.len(), 3);
        let mask = BinaryMask::from_fn(120, 90, |x, _| x < 60);
        let left = shi_tomasi(
            &p,
            Some(&mask),
            &CornerParams {
                quality: 0.1,
                ..CornerParams::default()
            },
        )
        .unwrap();
        assert_eq!(left.len(), 4);
        assert!(left.iter().all(|c| c.position[0] < 60.0));
    }

    #[test]
    fn a_flat_image_has_no_corners_and_bad_params_are_rejected() {
        let p = Plane::new(64, 64, 0.5);
        assert!(shi_tomasi(&p, None, &CornerParams::default())
            .unwrap()
            .is_empty());
        assert!(shi_tomasi(
            &p,
            None,
            &CornerParams {
                quality: 2.0,
                ..CornerParams::default()
            }
        )
        .is_err());
        let m = BinaryMask::new(3, 3, true);
        assert!(shi_tomasi(&p, Some(&m), &CornerParams::default()).is_err());
    }
}
