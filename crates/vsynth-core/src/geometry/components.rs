//! Connected-component labelling of binary masks.

use super::BinaryMask;

/// One connected component.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Component {
    /// Label in the returned label image (1-based; 0 is background).
    pub label: u32,
    /// Number of pixels.
    pub area: usize,
    /// Inclusive pixel bounds `(min_x, min_y, max_x, max_y)`.
    pub bbox: (usize, usize, usize, usize),
    /// A pixel of the component on its top row (leftmost), a start for contour tracing.
    pub seed: (usize, usize),
}

/// Label the components of `mask` (8-connected when `eight`, else 4-connected).
/// Returns the label image and components in label order.
pub fn connected_components(mask: &BinaryMask, eight: bool) -> (Vec<u32>, Vec<Component>) {
    let (w, h) = (mask.width, mask.height);
    let mut labels = vec![0u32; w * h];
    let mut comps = Vec::new();
    let mut stack = Vec::new();
    for y0 in 0..h {
        for x0 in 0..w {
            if !mask.data[y0 * w + x0] || labels[y0 * w + x0] != 0 {
                continue;
            }
            let label = comps.len() as u32 + 1;
            let mut c = Component {
                label,
                area: 0,
                bbox: (x0, y0, x0, y0),
                seed: (x0, y0),
            };
            labels[y0 * w + x0] = label;
            stack.push((x0, y0));
            while let Some((x, y)) = stack.pop() {
                c.area += 1;
                c.bbox.0 = c.bbox.0.min(x);
                c.bbox.1 = c.bbox.1.min(y);
                c.bbox.2 = c.bbox.2.max(x);
                c.bbox.3 = c.bbox.3.max(y);
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        if (dx == 0 && dy == 0) || (!eight && dx != 0 && dy != 0) {
                            continue;
                        }
                        let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                        if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                            continue;
                        }
                        let i = ny as usize * w + nx as usize;
                        if mask.data[i] && labels[i] == 0 {
                            labels[i] = label;
                            stack.push((nx as usize, ny as usize));
                        }
                    }
                }
            }
            comps.push(c);
        }
    }
    (labels, comps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagonal_pixels_join_only_under_eight_connectivity() {
        let m = BinaryMask::from_fn(4, 4, |x, y| x == y || (x == 3 && y == 0));
        let (_, c8) = connected_components(&m, true);
        let (_, c4) = connected_components(&m, false);
        assert_eq!(c8.len(), 2);
        assert_eq!(c4.len(), 5);
        assert_eq!(c8[0].area, 4);
        assert_eq!(c8[0].bbox, (0, 0, 3, 3));
    }
}
