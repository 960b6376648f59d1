//! Masks for intermediate frames (thesis §2.3.1.3).
//!
//! The keyframe polygons are expressed relative to their windows (0..1),
//! oriented alike and parametrised by normalised arc length starting where the
//! boundary crosses the upward ray from the centroid. After Kent et al., each
//! polygon is "placed on" every other one and its vertices are projected and
//! added there (A→B, A→C, B→A, B→C, C→A, C→B): every polygon is resampled at
//! the union of all polygons' vertex parameters, so all have the same vertex
//! count, every original vertex is kept, and vertex `i` corresponds across
//! polygons. Intermediate polygons interpolate vertices linearly in time; they
//! are rasterised with coverage and softened by a Gaussian convolution.

use vsynth_core::geometry::{
    centroid, point_at_arclength, rasterize_coverage, signed_area, vertex_arclengths, Point,
};
use vsynth_core::imgproc::Plane;

use crate::annotation::Rect;

/// Image polygon → window-relative coordinates (0..1 across the window).
pub fn to_window_coords(poly: &[Point], w: &Rect) -> Vec<Point> {
    poly.iter()
        .map(|p| [(p[0] - w.x0) / w.width(), (p[1] - w.y0) / w.height()])
        .collect()
}

/// Window-relative polygon → image coordinates.
pub fn to_image_coords(poly: &[Point], w: &Rect) -> Vec<Point> {
    poly.iter()
        .map(|p| [w.x0 + p[0] * w.width(), w.y0 + p[1] * w.height()])
        .collect()
}

/// Rotate and orient `poly` so that vertex 0 is where its boundary crosses the upward
/// ray from the centroid and the order is clockwise on screen (y down).
fn canonical(poly: &[Point]) -> Vec<Point> {
    let mut p = poly.to_vec();
    if signed_area(&p) < 0.0 {
        p.reverse();
    }
    let c = centroid(&p);
    let n = p.len();
    // Highest crossing of the vertical line x = c.x above the centroid.
    let mut best: Option<(f64, usize, Point)> = None;
    for i in 0..n {
        let a = p[i];
        let b = p[(i + 1) % n];
        if (a[0] <= c[0]) != (b[0] <= c[0]) {
            let f = (c[0] - a[0]) / (b[0] - a[0]);
            let y = a[1] + f * (b[1] - a[1]);
            if y < c[1] && best.is_none_or(|(by, _, _)| y < by) {
                best = Some((y, i, [c[0], y]));
            }
        }
    }
    let Some((_, i, q)) = best else {
        return p;
    };
    let mut out = Vec::with_capacity(n + 1);
    out.push(q);
    for k in 1..=n {
        let v = p[(i + k) % n];
        if v != q {
            out.push(v);
        }
    }
    out
}

/// Give all polygons the same number of corresponding vertices (see module docs).
/// At most `max_vertices` parameters are kept (uniformly thinned beyond that).
pub fn equalize_polygons(polys: &[Vec<Point>], max_vertices: usize) -> Vec<Vec<Point>> {
    let canon: Vec<Vec<Point>> = polys.iter().map(|p| canonical(p)).collect();
    let mut params: Vec<f64> = canon.iter().flat_map(|p| vertex_arclengths(p)).collect();
    params.sort_by(|a, b| a.total_cmp(b));
    params.dedup_by(|a, b| (*a - *b).abs() < 1e-4);
    if params.len() > max_vertices.max(3) {
        let m = max_vertices.max(3);
        params = (0..m).map(|i| params[i * params.len() / m]).collect();
    }
    canon
        .iter()
        .map(|p| params.iter().map(|s| point_at_arclength(p, *s)).collect())
        .collect()
}

/// Polygon at time `t` by linear interpolation between the keyframe polygons
/// (clamped outside the keyframe range). `times` are increasing.
pub fn interpolate_polygon(times: &[f64], polys: &[Vec<Point>], t: f64) -> Vec<Point> {
    if polys.is_empty() {
        return vec![];
    }
    if t <= times[0] {
        return polys[0].clone();
    }
    for k in 1..times.len() {
        if t <= times[k] {
            let f = (t - times[k - 1]) / (times[k] - times[k - 1]);
            return polys[k - 1]
                .iter()
                .zip(&polys[k])
                .map(|(a, b)| [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])])
                .collect();
        }
    }
    polys[polys.len() - 1].clone()
}

/// Rasterise a polygon given in pixel coordinates of a `w`×`h` grid and soften it with a
/// Gaussian of `sigma` pixels, approximated by binomial passes (0 = hard anti-aliased edge).
pub fn soft_mask(poly: &[Point], w: usize, h: usize, sigma: f32) -> Plane {
    let cov = rasterize_coverage(poly, w, h, 4);
    let mut p = Plane {
        width: w,
        height: h,
        data: cov,
    };
    crate::blur::soften(&mut p, sigma);
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use vsynth_core::geometry::polygon_area;

    #[test]
    fn equalized_polygons_share_a_vertex_count_and_keep_their_shapes() {
        let a = vec![[0.2, 0.2], [0.8, 0.2], [0.8, 0.8], [0.2, 0.8]];
        let b = vec![[0.5, 0.1], [0.9, 0.5], [0.5, 0.9], [0.1, 0.5], [0.3, 0.3]];
        let c = vec![[0.3, 0.3], [0.7, 0.3], [0.5, 0.7]];
        let eq = equalize_polygons(&[a.clone(), b.clone(), c.clone()], 200);
        assert_eq!(eq[0].len(), eq[1].len());
        assert_eq!(eq[1].len(), eq[2].len());
        assert!(eq[0].len() >= 5);
        for (orig, e) in [a, b, c].iter().zip(&eq) {
            assert!((polygon_area(orig) - polygon_area(e)).abs() < 1e-9);
            // Every original vertex survives.
            for v in orig {
                assert!(
                    e.iter()
                        .any(|q| (q[0] - v[0]).abs() < 1e-6 && (q[1] - v[1]).abs() < 1e-6),
                    "{v:?} missing"
                );
            }
        }
    }

    #[test]
    fn interpolation_halfway_between_two_squares_is_the_middle_square() {
        let a = vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
        let b: Vec<Point> = a.iter().map(|p| [p[0] * 2.0, p[1] * 2.0]).collect();
        let eq = equalize_polygons(&[a, b], 64);
        let m = interpolate_polygon(&[0.0, 10.0], &eq, 5.0);
        assert!((polygon_area(&m) - 9.0).abs() < 1e-9);
        assert_eq!(interpolate_polygon(&[0.0, 10.0], &eq, -3.0), eq[0]);
    }

    #[test]
    fn soft_mask_is_one_inside_zero_outside_and_fractional_at_the_edge() {
        let sq = vec![[4.5, 4.5], [14.5, 4.5], [14.5, 14.5], [4.5, 14.5]];
        let m = soft_mask(&sq, 20, 20, 0.8);
        assert!(m.get(9, 9) > 0.99);
        assert!(m.get(1, 1) < 0.01);
        let e = m.get(5, 9);
        assert!(e > 0.3 && e < 0.95, "{e}");
    }
}
