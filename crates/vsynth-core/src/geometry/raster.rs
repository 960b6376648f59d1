//! Polygon rasterisation with fractional pixel coverage (even-odd rule).
//!
//! Each pixel row is cut by `samples` horizontal scanlines; along each scanline
//! the covered length inside every pixel is accumulated exactly, so edges get
//! anti-aliased coverage in 0..1.

use super::Point;

/// Coverage of `poly` over a `width`×`height` image whose pixel `(0,0)` is centred at (0,0).
pub fn rasterize_coverage(poly: &[Point], width: usize, height: usize, samples: usize) -> Vec<f32> {
    rasterize_coverage_region(poly, 0, 0, width, height, samples)
}

/// Coverage of `poly` over the region of pixels `x0..x0+width`, `y0..y0+height`;
/// output pixel `(i, j)` is image pixel `(x0+i, y0+j)`.
pub fn rasterize_coverage_region(
    poly: &[Point],
    x0: i64,
    y0: i64,
    width: usize,
    height: usize,
    samples: usize,
) -> Vec<f32> {
    let mut out = vec![0.0f32; width * height];
    let n = poly.len();
    if n < 3 || width == 0 || height == 0 {
        return out;
    }
    let samples = samples.max(1);
    let w = 1.0 / samples as f64;
    let mut xs: Vec<f64> = Vec::with_capacity(16);
    for j in 0..height {
        let row = &mut out[j * width..(j + 1) * width];
        for s in 0..samples {
            let yy = (y0 + j as i64) as f64 - 0.5 + (s as f64 + 0.5) * w;
            xs.clear();
            for i in 0..n {
                let a = poly[i];
                let b = poly[(i + 1) % n];
                if (a[1] > yy) != (b[1] > yy) {
                    xs.push(a[0] + (yy - a[1]) * (b[0] - a[0]) / (b[1] - a[1]));
                }
            }
            if xs.len() < 2 {
                continue;
            }
            xs.sort_by(|p, q| p.total_cmp(q));
            for pair in xs.chunks_exact(2) {
                // Local coordinates: pixel i covers [i-0.5, i+0.5).
                let l = pair[0] - x0 as f64 + 0.5;
                let r = pair[1] - x0 as f64 + 0.5;
                if r <= 0.0 || l >= width as f64 {
                    continue;
                }
                let l = l.max(0.0);
                let r = r.min(width as f64);
                let il = l.floor() as usize;
                let ir = (r.ceil() as usize).min(width);
                for (i, px) in row.iter_mut().enumerate().take(ir).skip(il) {
                    let cov = (r.min(i as f64 + 1.0) - l.max(i as f64)).max(0.0);
                    *px += (cov * w) as f32;
                }
            }
        }
    }
    for v in &mut out {
        *v = v.clamp(0.0, 1.0);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::polygon_area;
    use proptest::prelude::*;

    #[test]
    fn an_axis_aligned_square_covers_exactly_its_pixels() {
        let sq = [[1.5, 1.5], [4.5, 1.5], [4.5, 3.5], [1.5, 3.5]];
        let c = rasterize_coverage(&sq, 6, 5, 4);
        let total: f32 = c.iter().sum();
        assert!((total - 6.0).abs() < 1e-4);
        assert!((c[2 * 6 + 3] - 1.0).abs() < 1e-6);
        assert_eq!(c[0], 0.0);
    }

    #[test]
    fn half_covered_edge_pixels_get_half_coverage() {
        let sq = [[0.0, -0.5], [2.0, -0.5], [2.0, 0.5], [0.0, 0.5]];
        let c = rasterize_coverage(&sq, 3, 1, 4);
        assert!(
            (c[0] - 0.5).abs() < 1e-6 && (c[1] - 1.0).abs() < 1e-6 && (c[2] - 0.5).abs() < 1e-6
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, rng_seed: proptest::test_runner::RngSeed::Fixed(11), ..ProptestConfig::default() })]
        #[test]
        fn total_coverage_approximates_polygon_area(
            radii in proptest::collection::vec(3.0f64..12.0, 3..16),
        ) {
            let n = radii.len();
            let poly: Vec<Point> = radii.iter().enumerate().map(|(i, r)| {
                let a = i as f64 / n as f64 * std::f64::consts::TAU;
                [16.0 + r * a.cos(), 16.0 + r * a.sin()]
            }).collect();
            let c = rasterize_coverage(&poly, 32, 32, 16);
            let total: f64 = c.iter().map(|v| *v as f64).sum();
            let area = polygon_area(&poly);
            prop_assert!((total - area).abs() < 0.02 * area + 1.0, "total {} area {}", total, area);
            let region = rasterize_coverage_region(&poly, 2, 2, 28, 28, 16);
            let t2: f64 = region.iter().map(|v| *v as f64).sum();
            prop_assert!((t2 - total).abs() < 1e-3);
        }
    }
}
