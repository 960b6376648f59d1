//! The node lattice of the patch MRFs (thesis §4.3.3.1, Fig. 4.15): nodes every
//! `step_x × step_y` mosaic pixels, each owning a `w × h` window (clipped to
//! the mosaic) that overlaps its 4-neighbours' windows.

use crate::error::PanoramaError;

/// Patch window `[x0, x1) × [y0, y1)` in mosaic pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
}

impl Window {
    /// Number of pixels.
    pub fn area(&self) -> usize {
        (self.x1 - self.x0) * (self.y1 - self.y0)
    }

    /// Intersection with another window (may be empty).
    pub fn intersect(&self, o: &Window) -> Option<Window> {
        let w = Window {
            x0: self.x0.max(o.x0),
            y0: self.y0.max(o.y0),
            x1: self.x1.min(o.x1),
            y1: self.y1.min(o.y1),
        };
        (w.x0 < w.x1 && w.y0 < w.y1).then_some(w)
    }
}

/// A regular lattice of patch nodes over a `width × height` mosaic.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Lattice {
    /// Nodes per row.
    pub nx: usize,
    /// Nodes per column.
    pub ny: usize,
    /// Horizontal node spacing.
    pub step_x: usize,
    /// Vertical node spacing.
    pub step_y: usize,
    /// Patch width.
    pub patch_w: usize,
    /// Patch height.
    pub patch_h: usize,
    /// Mosaic size.
    pub width: usize,
    /// Mosaic size.
    pub height: usize,
}

impl Lattice {
    /// Build the lattice; steps must leave an overlap between neighbouring patches.
    pub fn new(
        width: usize,
        height: usize,
        patch_w: usize,
        patch_h: usize,
        step_x: usize,
        step_y: usize,
    ) -> Result<Self, PanoramaError> {
        if patch_w < 2 || patch_h < 2 {
            return Err(PanoramaError::invalid(
                "patch_width/patch_height",
                "at least 2",
                format!("{patch_w}×{patch_h}"),
            ));
        }
        if step_x == 0 || step_y == 0 || step_x >= patch_w || step_y >= patch_h {
            return Err(PanoramaError::invalid(
                "step_x/step_y",
                format!(
                    "between 1 and the patch size minus one ({}×{})",
                    patch_w - 1,
                    patch_h - 1
                ),
                format!("{step_x}×{step_y}"),
            ));
        }
        if width == 0 || height == 0 {
            return Err(PanoramaError::invalid(
                "mosaic",
                "a non-empty mosaic",
                format!("{width}×{height}"),
            ));
        }
        Ok(Self {
            nx: (width - 1).div_ceil(step_x) + 1,
            ny: (height - 1).div_ceil(step_y) + 1,
            step_x,
            step_y,
            patch_w,
            patch_h,
            width,
            height,
        })
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nx * self.ny
    }

    /// True when the lattice has no nodes (never, for a valid lattice).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Mosaic pixel at the centre of node `(i, j)`.
    pub fn center(&self, i: usize, j: usize) -> (usize, usize) {
        (
            (i * self.step_x).min(self.width - 1),
            (j * self.step_y).min(self.height - 1),
        )
    }

    /// The clipped patch window of node index `n` (`n = i + nx·j`).
    pub fn window(&self, n: usize) -> Window {
        let (cx, cy) = self.center(n % self.nx, n / self.nx);
        let x0 = cx.saturating_sub(self.patch_w / 2);
        let y0 = cy.saturating_sub(self.patch_h / 2);
        Window {
            x0,
            y0,
            x1: (cx + self.patch_w - self.patch_w / 2).min(self.width),
            y1: (cy + self.patch_h - self.patch_h / 2).min(self.height),
        }
    }

    /// Node whose centre is nearest to mosaic pixel `(x, y)`: the node whose
    /// patch a composite takes this pixel from.
    pub fn owner(&self, x: usize, y: usize) -> usize {
        let i = ((x + self.step_x / 2) / self.step_x).min(self.nx - 1);
        let j = ((y + self.step_y / 2) / self.step_y).min(self.ny - 1);
        i + self.nx * j
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbouring_windows_overlap_and_cover_the_mosaic() {
        let l = Lattice::new(100, 50, 16, 12, 10, 8).unwrap();
        assert_eq!((l.nx, l.ny), (11, 8));
        let a = l.window(3);
        let b = l.window(4);
        let ov = a.intersect(&b).unwrap();
        assert_eq!(ov.x1 - ov.x0, 6);
        // Every pixel's owner window contains it.
        for y in 0..50 {
            for x in 0..100 {
                let w = l.window(l.owner(x, y));
                assert!(x >= w.x0 && x < w.x1 && y >= w.y0 && y < w.y1, "({x},{y})");
            }
        }
        assert!(Lattice::new(100, 50, 16, 12, 16, 8).is_err());
    }
}
