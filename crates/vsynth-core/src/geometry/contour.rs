//! Outer boundary tracing (Moore neighbourhood) of a connected component.

use super::{BinaryMask, Point};

const DIRS: [(i64, i64); 8] = [
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
    (0, -1),
    (1, -1),
];

/// Trace the outer boundary of the 8-connected component containing `start`,
/// which must be its topmost-leftmost pixel (as [`super::Component::seed`]).
/// Returns boundary pixel centres in order; a single pixel yields one point.
pub fn trace_outer_contour(mask: &BinaryMask, start: (usize, usize)) -> Vec<Point> {
    let at = |x: i64, y: i64| mask.get_or_false(x as isize, y as isize);
    let s = (start.0 as i64, start.1 as i64);
    if !at(s.0, s.1) {
        return vec![];
    }
    let mut out = vec![[s.0 as f64, s.1 as f64]];
    let mut cur = s;
    // We arrived at the start from the west (nothing above or to the left).
    let mut back = 4usize;
    let max_steps = 4 * mask.width * mask.height + 8;
    for _ in 0..max_steps {
        let mut found = None;
        for k in 1..=8 {
            let d = (back + k) % 8;
            let (nx, ny) = (cur.0 + DIRS[d].0, cur.1 + DIRS[d].1);
            if at(nx, ny) {
                found = Some((d, (nx, ny)));
                break;
            }
        }
        let Some((d, next)) = found else {
            return out;
        };
        // Backtrack direction: from next, point to the neighbour before it in the scan.
        back = (d + 4) % 8;
        if next == s && out.len() > 1 {
            break;
        }
        cur = next;
        out.push([cur.0 as f64, cur.1 as f64]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracing_a_rectangle_visits_its_perimeter_pixels_once() {
        let m = BinaryMask::from_fn(10, 8, |x, y| (2..7).contains(&x) && (1..5).contains(&y));
        let c = trace_outer_contour(&m, (2, 1));
        assert_eq!(c.len(), 2 * 5 + 2 * 4 - 4);
        let mut uniq = c.clone();
        uniq.sort_by(|a, b| a.partial_cmp(b).unwrap());
        uniq.dedup();
        assert_eq!(uniq.len(), c.len());
    }
}
