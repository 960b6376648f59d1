//! Overlap geometry of the analysis (thesis §2.3.1.2–2.3.1.4): how much of a
//! vehicle's mask falls on static (occluder) pixels of the occlusion map or
//! under other annotated vehicles; such frames are left out of the PCA.

use vsynth_core::geometry::{point_in_polygon, polygon_bounds, rasterize_coverage_region, Point};

use super::planning::Plan;
use super::AnalyzeParams;
use crate::annotation::Rect;
use crate::masks::to_image_coords;
use crate::occlusion::OcclusionMap;

/// Fraction of a polygon's coverage that falls on static pixels of the occlusion map.
pub fn occluded_fraction(poly: &[Point], occ: &OcclusionMap) -> f64 {
    coverage_fraction(poly, 1.0, |x, y| {
        let inside = x >= 0 && y >= 0 && x < occ.width as i64 && y < occ.height as i64;
        !inside || !occ.is_fluctuating(x as u32, y as u32)
    })
}

/// Fraction of the (2× supersampled) coverage of `poly` on the pixels `(x, y)`
/// where `hit` holds; `empty` when the polygon covers nothing.
fn coverage_fraction(poly: &[Point], empty: f64, hit: impl Fn(i64, i64) -> bool) -> f64 {
    let Some(b) = polygon_bounds(poly) else {
        return empty;
    };
    let x0 = b.0.floor() as i64 - 1;
    let y0 = b.1.floor() as i64 - 1;
    let w = (b.2.ceil() as i64 + 2 - x0).max(1) as usize;
    let h = (b.3.ceil() as i64 + 2 - y0).max(1) as usize;
    let cov = rasterize_coverage_region(poly, x0, y0, w, h, 2);
    let (mut tot, mut on) = (0.0, 0.0);
    for j in 0..h {
        for i in 0..w {
            let c = cov[j * w + i] as f64;
            if c <= 0.0 {
                continue;
            }
            tot += c;
            if hit(x0 + i as i64, y0 + j as i64) {
                on += c;
            }
        }
    }
    if tot > 0.0 {
        on / tot
    } else {
        empty
    }
}

/// True when the bounds of `poly` meet the window.
pub(super) fn overlaps(poly: &[Point], w: &Rect) -> bool {
    polygon_bounds(poly).is_some_and(|b| b.0 < w.x1 && b.2 > w.x0 && b.1 < w.y1 && b.3 > w.y0)
}

/// Leave out of the PCA the frames where other annotated vehicles cover more than
/// `max_occluded_fraction` of a vehicle's mask (the appearance model holds one vehicle),
/// unless that would leave fewer than a quarter of its usable frames.
pub(super) fn exclude_overlaps(plans: &mut [Plan], params: &AnalyzeParams) {
    let image_poly = |p: &Plan, t: i64| {
        let i = (t - p.first) as usize;
        to_image_coords(&p.polys[i], &p.windows[i])
    };
    let mut drop: Vec<Vec<usize>> = vec![Vec::new(); plans.len()];
    for (i, p) in plans.iter().enumerate() {
        for t in p.first..=p.last {
            let fi = (t - p.first) as usize;
            if !p.observed[fi] {
                continue;
            }
            let own = image_poly(p, t);
            let others: Vec<Vec<Point>> = plans
                .iter()
                .enumerate()
                .filter(|(j, q)| *j != i && t >= q.first && t <= q.last)
                .map(|(_, q)| image_poly(q, t))
                .filter(|q| overlaps(q, &p.windows[fi]))
                .collect();
            if !others.is_empty() && covered_fraction(&own, &others) > params.max_occluded_fraction
            {
                drop[i].push(fi);
            }
        }
    }
    for (p, d) in plans.iter_mut().zip(drop) {
        let before = p.observed.iter().filter(|o| **o).count();
        // A vehicle covered nearly all along (e.g. two annotations of one car) keeps its
        // frames: a blended model beats none.
        if before - d.len() < (before / 4).max(2) {
            continue;
        }
        for fi in d {
            p.observed[fi] = false;
        }
    }
}

/// Fraction of the coverage of `poly` whose pixel centres fall inside any of `others`.
fn covered_fraction(poly: &[Point], others: &[Vec<Point>]) -> f64 {
    coverage_fraction(poly, 0.0, |x, y| {
        others
            .iter()
            .any(|q| point_in_polygon(q, x as f64, y as f64))
    })
}

#[cfg(test)]
mod tests {
    use super::super::planning::plan_vehicle;
    use super::super::test_clip::{clip, CLIP_FRAMES, CLIP_H, CLIP_W};
    use super::*;

    fn square(x0: f64, y0: f64, side: f64) -> Vec<Point> {
        vec![
            [x0, y0],
            [x0 + side, y0],
            [x0 + side, y0 + side],
            [x0, y0 + side],
        ]
    }

    fn map(static_left_of: u32) -> OcclusionMap {
        OcclusionMap {
            width: 20,
            height: 10,
            fluctuating: (0..200).map(|n| n % 20 >= static_left_of).collect(),
        }
    }

    #[test]
    fn the_occluded_fraction_is_the_share_of_the_mask_on_static_pixels() {
        let poly = square(2.0, 1.5, 6.0);
        assert!(occluded_fraction(&poly, &map(0)) < 1e-9);
        assert!((occluded_fraction(&poly, &map(20)) - 1.0).abs() < 1e-9);
        let half = occluded_fraction(&poly, &map(5));
        assert!((half - 0.5).abs() < 0.1, "{half}");
        // Outside the image counts as static, an empty polygon as fully occluded.
        assert!(occluded_fraction(&square(16.0, 1.5, 6.0), &map(0)) > 0.3);
        assert_eq!(occluded_fraction(&[], &map(0)), 1.0);
    }

    #[test]
    fn the_covered_fraction_is_the_share_under_other_polygons() {
        let poly = square(0.0, 0.0, 10.0);
        assert_eq!(covered_fraction(&poly, &[]), 0.0);
        assert!((covered_fraction(&poly, &[square(-1.0, -1.0, 12.0)]) - 1.0).abs() < 1e-9);
        let half = covered_fraction(&poly, &[square(5.0, -5.0, 20.0)]);
        assert!((half - 0.5).abs() < 0.12, "{half}");
    }

    #[test]
    fn overlap_is_a_bounds_test_against_the_window() {
        let w = Rect::new(0.0, 0.0, 10.0, 10.0);
        assert!(overlaps(&square(9.0, 9.0, 3.0), &w));
        assert!(!overlaps(&square(10.5, 0.0, 3.0), &w));
        assert!(!overlaps(&[], &w));
    }

    #[test]
    fn frames_under_another_vehicle_leave_the_pca_unless_too_few_would_remain() {
        let (_, vehicles) = clip();
        let occ = OcclusionMap {
            width: CLIP_W,
            height: CLIP_H,
            fluctuating: vec![true; (CLIP_W * CLIP_H) as usize],
        };
        let params = AnalyzeParams::default();
        let plan = |i: usize| {
            plan_vehicle(i, &vehicles[i], &occ, &params, CLIP_FRAMES, &mut Vec::new())
                .expect("plans")
        };
        // The two boxes never meet: nothing is excluded.
        let mut apart = vec![plan(0), plan(1)];
        let seen: Vec<usize> = apart
            .iter()
            .map(|p| p.observed.iter().filter(|o| **o).count())
            .collect();
        exclude_overlaps(&mut apart, &params);
        let after: Vec<usize> = apart
            .iter()
            .map(|p| p.observed.iter().filter(|o| **o).count())
            .collect();
        assert_eq!(seen, after);
        // Two annotations of one vehicle cover each other all along: both keep their frames.
        let mut twins = vec![plan(0), plan(0)];
        exclude_overlaps(&mut twins, &params);
        assert!(twins.iter().all(|p| p.observed.iter().all(|o| *o)));
        // A third copy covering half the span: the covered frames leave the PCA.
        let mut third = plan(0);
        let half = third.observed.len() / 2;
        third.first += half as i64;
        third.windows.drain(..half);
        third.polys.drain(..half);
        third.observed.drain(..half);
        let mut partly = vec![plan(0), third];
        exclude_overlaps(&mut partly, &params);
        let kept = partly[0].observed.iter().filter(|o| **o).count();
        assert!(kept > 0 && kept < partly[0].observed.len(), "{kept}");
    }
}
