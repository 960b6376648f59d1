//! Polygon measures and predicates: area, orientation, self-intersection,
//! point-in-polygon and arc-length parametrisation.

use super::Point;

/// Signed shoelace area (positive for counter-clockwise in a y-up frame,
/// i.e. clockwise on screen where y points down).
pub fn signed_area(p: &[Point]) -> f64 {
    let n = p.len();
    if n < 3 {
        return 0.0;
    }
    let mut s = 0.0;
    for i in 0..n {
        let a = p[i];
        let b = p[(i + 1) % n];
        s += a[0] * b[1] - b[0] * a[1];
    }
    0.5 * s
}

/// Unsigned area.
pub fn polygon_area(p: &[Point]) -> f64 {
    signed_area(p).abs()
}

/// Reorder vertices so that [`signed_area`] is non-negative.
pub fn orient_ccw(p: &[Point]) -> Vec<Point> {
    let mut v = p.to_vec();
    if signed_area(&v) < 0.0 {
        v.reverse();
    }
    v
}

/// Area centroid (vertex mean for degenerate polygons).
pub fn centroid(p: &[Point]) -> Point {
    let a = signed_area(p);
    let n = p.len();
    if n == 0 {
        return [0.0, 0.0];
    }
    if a.abs() < 1e-12 {
        let sx: f64 = p.iter().map(|q| q[0]).sum();
        let sy: f64 = p.iter().map(|q| q[1]).sum();
        return [sx / n as f64, sy / n as f64];
    }
    let (mut cx, mut cy) = (0.0, 0.0);
    for i in 0..n {
        let a0 = p[i];
        let b0 = p[(i + 1) % n];
        let c = a0[0] * b0[1] - b0[0] * a0[1];
        cx += (a0[0] + b0[0]) * c;
        cy += (a0[1] + b0[1]) * c;
    }
    [cx / (6.0 * a), cy / (6.0 * a)]
}

/// Axis-aligned bounds `(min_x, min_y, max_x, max_y)`; `None` when empty.
pub fn polygon_bounds(p: &[Point]) -> Option<(f64, f64, f64, f64)> {
    let first = p.first()?;
    let mut b = (first[0], first[1], first[0], first[1]);
    for q in p {
        b.0 = b.0.min(q[0]);
        b.1 = b.1.min(q[1]);
        b.2 = b.2.max(q[0]);
        b.3 = b.3.max(q[1]);
    }
    Some(b)
}

fn orient(a: Point, b: Point, c: Point) -> f64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

fn on_segment(a: Point, b: Point, c: Point) -> bool {
    c[0] >= a[0].min(b[0]) - 1e-12
        && c[0] <= a[0].max(b[0]) + 1e-12
        && c[1] >= a[1].min(b[1]) - 1e-12
        && c[1] <= a[1].max(b[1]) + 1e-12
}

/// True when closed segments `p1p2` and `q1q2` share a point.
pub fn segments_intersect(p1: Point, p2: Point, q1: Point, q2: Point) -> bool {
    let d1 = orient(q1, q2, p1);
    let d2 = orient(q1, q2, p2);
    let d3 = orient(p1, p2, q1);
    let d4 = orient(p1, p2, q2);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on_segment(q1, q2, p1))
        || (d2 == 0.0 && on_segment(q1, q2, p2))
        || (d3 == 0.0 && on_segment(p1, p2, q1))
        || (d4 == 0.0 && on_segment(p1, p2, q2))
}

/// True when two non-adjacent edges of the closed polygon touch or cross,
/// or when two consecutive vertices coincide.
pub fn self_intersects(p: &[Point]) -> bool {
    let n = p.len();
    if n < 3 {
        return false;
    }
    for i in 0..n {
        let a = p[i];
        let b = p[(i + 1) % n];
        if a == b {
            return true;
        }
        for j in (i + 1)..n {
            // Skip adjacent edges (they share a vertex by construction).
            if j == i + 1 || (i == 0 && j == n - 1) {
                continue;
            }
            if segments_intersect(a, b, p[j], p[(j + 1) % n]) {
                return true;
            }
        }
    }
    false
}

/// Even-odd point-in-polygon test.
pub fn point_in_polygon(p: &[Point], x: f64, y: f64) -> bool {
    let n = p.len();
    let mut inside = false;
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (xi, yi) = (p[i][0], p[i][1]);
        let (xj, yj) = (p[j][0], p[j][1]);
        if (yi > y) != (yj > y) && x < (xj - xi) * (y - yi) / (yj - yi) + xi {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Length of the closed boundary.
pub fn perimeter(p: &[Point]) -> f64 {
    let n = p.len();
    (0..n)
        .map(|i| {
            let a = p[i];
            let b = p[(i + 1) % n];
            ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt()
        })
        .sum()
}

/// Normalised arc length (0..1) of every vertex along the closed boundary,
/// starting at vertex 0.
pub fn vertex_arclengths(p: &[Point]) -> Vec<f64> {
    let total = perimeter(p);
    let mut out = Vec::with_capacity(p.len());
    let mut acc = 0.0;
    for i in 0..p.len() {
        out.push(if total > 0.0 { acc / total } else { 0.0 });
        let a = p[i];
        let b = p[(i + 1) % p.len()];
        acc += ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    }
    out
}

/// The boundary point at normalised arc length `s` (wrapped into 0..1).
pub fn point_at_arclength(p: &[Point], s: f64) -> Point {
    let n = p.len();
    if n == 0 {
        return [0.0, 0.0];
    }
    let total = perimeter(p);
    if total <= 0.0 {
        return p[0];
    }
    let mut target = s.rem_euclid(1.0) * total;
    for i in 0..n {
        let a = p[i];
        let b = p[(i + 1) % n];
        let l = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        if target <= l || i == n - 1 {
            let f = if l > 0.0 {
                (target / l).clamp(0.0, 1.0)
            } else {
                0.0
            };
            return [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
        }
        target -= l;
    }
    p[0]
}

/// Convex hull (Andrew's monotone chain), counter-clockwise in a y-up frame,
/// without collinear points.
pub fn convex_hull(points: &[Point]) -> Vec<Point> {
    let mut pts = points.to_vec();
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let mut lower: Vec<Point> = Vec::new();
    for p in &pts {
        while lower.len() >= 2 && orient(lower[lower.len() - 2], lower[lower.len() - 1], *p) <= 0.0
        {
            lower.pop();
        }
        lower.push(*p);
    }
    let mut upper: Vec<Point> = Vec::new();
    for p in pts.iter().rev() {
        while upper.len() >= 2 && orient(upper[upper.len() - 2], upper[upper.len() - 1], *p) <= 0.0
        {
            upper.pop();
        }
        upper.push(*p);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn area_of_a_unit_square_is_one_in_either_orientation() {
        let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert!((polygon_area(&sq) - 1.0).abs() < 1e-12);
        let mut r = sq.to_vec();
        r.reverse();
        assert!((polygon_area(&r) - 1.0).abs() < 1e-12);
        assert!(signed_area(&orient_ccw(&r)) > 0.0);
        let c = centroid(&sq);
        assert!((c[0] - 0.5).abs() < 1e-12 && (c[1] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn convex_hull_drops_interior_points() {
        let pts = [
            [0.0, 0.0],
            [2.0, 0.0],
            [1.0, 1.0],
            [2.0, 2.0],
            [0.0, 2.0],
            [0.5, 0.5],
        ];
        let h = convex_hull(&pts);
        assert_eq!(h.len(), 4);
        assert!((polygon_area(&h) - 4.0).abs() < 1e-12);
    }

    #[test]
    fn a_bow_tie_self_intersects_and_a_convex_quad_does_not() {
        let bow = [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]];
        assert!(self_intersects(&bow));
        let quad = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert!(!self_intersects(&quad));
    }

    #[test]
    fn arclength_parametrisation_visits_the_vertices() {
        let sq = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
        assert_eq!(vertex_arclengths(&sq), vec![0.0, 0.25, 0.5, 0.75]);
        let p = point_at_arclength(&sq, 0.375);
        assert!((p[0] - 2.0).abs() < 1e-12 && (p[1] - 1.0).abs() < 1e-12);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, rng_seed: proptest::test_runner::RngSeed::Fixed(7), ..ProptestConfig::default() })]
        #[test]
        fn star_polygons_are_simple_and_contain_their_centre(
            radii in proptest::collection::vec(1.0f64..10.0, 3..24),
            cx in -50.0f64..50.0, cy in -50.0f64..50.0,
        ) {
            let n = radii.len();
            let poly: Vec<Point> = radii.iter().enumerate().map(|(i, r)| {
                let a = i as f64 / n as f64 * std::f64::consts::TAU;
                [cx + r * a.cos(), cy + r * a.sin()]
            }).collect();
            prop_assert!(!self_intersects(&poly));
            prop_assert!(point_in_polygon(&poly, cx, cy));
            prop_assert!(!point_in_polygon(&poly, cx + 11.0, cy));
            prop_assert!(polygon_area(&poly) > 0.0);
        }
    }
}
