//! Douglas–Peucker polyline and polygon simplification.

use super::Point;

fn seg_dist(p: Point, a: Point, b: Point) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (qx, qy) = (a[0] + t * dx, a[1] + t * dy);
    ((p[0] - qx).powi(2) + (p[1] - qy).powi(2)).sqrt()
}

fn dp_rec(pts: &[Point], eps: f64, keep: &mut [bool], lo: usize, hi: usize) {
    if hi <= lo + 1 {
        return;
    }
    let (mut best, mut idx) = (-1.0, lo);
    for i in lo + 1..hi {
        let d = seg_dist(pts[i], pts[lo], pts[hi]);
        if d > best {
            best = d;
            idx = i;
        }
    }
    if best > eps {
        keep[idx] = true;
        dp_rec(pts, eps, keep, lo, idx);
        dp_rec(pts, eps, keep, idx, hi);
    }
}

/// Simplify a polyline (or a closed polygon when `closed`) so that no removed
/// point is farther than `eps` from the result. Closed polygons are split at
/// the vertex farthest from vertex 0 so the result keeps at least 3 vertices
/// when the input had them.
pub fn douglas_peucker(pts: &[Point], eps: f64, closed: bool) -> Vec<Point> {
    let n = pts.len();
    if n < 3 {
        return pts.to_vec();
    }
    let mut keep = vec![false; n];
    if closed {
        let far = (1..n)
            .max_by(|&a, &b| {
                let da = (pts[a][0] - pts[0][0]).powi(2) + (pts[a][1] - pts[0][1]).powi(2);
                let db = (pts[b][0] - pts[0][0]).powi(2) + (pts[b][1] - pts[0][1]).powi(2);
                da.total_cmp(&db)
            })
            .unwrap_or(n / 2);
        keep[0] = true;
        keep[far] = true;
        dp_rec(pts, eps, &mut keep, 0, far);
        let mut ext: Vec<Point> = pts[far..].to_vec();
        ext.push(pts[0]);
        let mut k2 = vec![false; ext.len()];
        dp_rec(&ext, eps, &mut k2, 0, ext.len() - 1);
        for (i, k) in k2.iter().enumerate().take(ext.len() - 1).skip(1) {
            if *k {
                keep[far + i] = true;
            }
        }
        let mut out: Vec<Point> = (0..n).filter(|&i| keep[i]).map(|i| pts[i]).collect();
        if out.len() < 3 {
            // Add the point farthest from the chord to keep a polygon.
            let mid = (1..n)
                .filter(|&i| i != far)
                .max_by(|&a, &b| {
                    seg_dist(pts[a], pts[0], pts[far])
                        .total_cmp(&seg_dist(pts[b], pts[0], pts[far]))
                })
                .unwrap_or(1);
            keep[mid] = true;
            out = (0..n).filter(|&i| keep[i]).map(|i| pts[i]).collect();
        }
        out
    } else {
        keep[0] = true;
        keep[n - 1] = true;
        dp_rec(pts, eps, &mut keep, 0, n - 1);
        (0..n).filter(|&i| keep[i]).map(|i| pts[i]).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn collinear_points_collapse_to_their_endpoints() {
        let line: Vec<Point> = (0..10).map(|i| [i as f64, 2.0 * i as f64]).collect();
        assert_eq!(
            douglas_peucker(&line, 0.1, false),
            vec![[0.0, 0.0], [9.0, 18.0]]
        );
    }

    #[test]
    fn a_densely_sampled_square_simplifies_to_its_four_corners() {
        let mut sq = vec![];
        for i in 0..10 {
            sq.push([i as f64, 0.0]);
        }
        for i in 0..10 {
            sq.push([10.0, i as f64]);
        }
        for i in 0..10 {
            sq.push([10.0 - i as f64, 10.0]);
        }
        for i in 0..10 {
            sq.push([0.0, 10.0 - i as f64]);
        }
        let s = douglas_peucker(&sq, 0.5, true);
        assert_eq!(s.len(), 4, "{s:?}");
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, rng_seed: proptest::test_runner::RngSeed::Fixed(3), ..ProptestConfig::default() })]
        #[test]
        fn every_removed_point_stays_within_eps(ys in proptest::collection::vec(-5.0f64..5.0, 3..40), eps in 0.1f64..2.0) {
            let pts: Vec<Point> = ys.iter().enumerate().map(|(i, y)| [i as f64, *y]).collect();
            let s = douglas_peucker(&pts, eps, false);
            for p in &pts {
                let d = s.windows(2).map(|w| seg_dist(*p, w[0], w[1])).fold(f64::INFINITY, f64::min);
                prop_assert!(d <= eps + 1e-9);
            }
        }
    }
}
