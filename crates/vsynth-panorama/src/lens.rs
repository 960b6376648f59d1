//! Radial lens distortion (thesis §4.2.1.4, eq. 4.6) as estimated by
//! [`crate::register`] and applied by every later stage.
//!
//! The model maps a delivered (distorted) pixel `x_d` to the undistorted
//! pixel `x_u` on which the homographies act:
//!
//! `x_u = c + (x_d − c)·(1 + k1·r² + k2·r⁴)`, `r = |x_d − c| / R`,
//!
//! with `c` the frame centre and `R` half the frame diagonal, so `k1`, `k2`
//! do not depend on the resolution (`k1 = 0.1` moves a corner by 10 % of
//! `R`). This is the polynomial model of eq. 4.6 written in the direction
//! the pipeline needs (undistortion in closed form, even powers, as in
//! Devernay & Faugeras); to first order `k1 ≈ −κ1·R` of the thesis' `L(r)`.
//! `k1 > 0` undoes barrel distortion, `k1 < 0` pincushion. The same
//! convention is used by `vsynth_scenes::camera` (`radial_k1`, `radial_k2`).
//! Distortion ([`RadialDistortion::distort`]) inverts the radial polynomial
//! by Newton's method.

use serde::{Deserialize, Serialize};

/// Radial distortion of a `width × height` frame (see the module docs).
/// The default (`k1 = k2 = 0`) is no lens distortion.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RadialDistortion {
    /// Coefficient of `r²`.
    pub k1: f64,
    /// Coefficient of `r⁴`.
    pub k2: f64,
    /// Distortion centre `c` in pixels (the frame centre `((w−1)/2, (h−1)/2)`).
    pub center: [f64; 2],
    /// Normalising radius `R` in pixels (half the frame diagonal).
    pub radius: f64,
}

/// Largest accepted `|k1|`, `|k2|` (beyond this the estimate is rejected as absurd).
pub const MAX_COEFFICIENT: f64 = 0.5;

impl RadialDistortion {
    /// The lens of a `width × height` frame with coefficients `k1`, `k2`.
    pub fn new(k1: f64, k2: f64, width: u32, height: u32) -> Self {
        let (w, h) = (width as f64, height as f64);
        Self {
            k1,
            k2,
            center: [(w - 1.0) / 2.0, (h - 1.0) / 2.0],
            radius: 0.5 * w.hypot(h),
        }
    }

    /// No distortion (`k1 = k2 = 0`).
    pub fn is_identity(&self) -> bool {
        self.k1 == 0.0 && self.k2 == 0.0
    }

    /// The same lens in coordinates scaled by `s` (pixel × s).
    pub fn scaled(&self, s: f64) -> Self {
        Self {
            center: [self.center[0] * s, self.center[1] * s],
            radius: self.radius * s,
            ..*self
        }
    }

    /// The same centre and radius with other coefficients.
    pub fn with_coefficients(&self, k1: f64, k2: f64) -> Self {
        Self { k1, k2, ..*self }
    }

    /// Radial factor `1 + k1 r² + k2 r⁴` at normalised squared radius `r2`.
    #[inline]
    fn factor(&self, r2: f64) -> f64 {
        1.0 + self.k1 * r2 + self.k2 * r2 * r2
    }

    /// Distorted (delivered) pixel → undistorted pixel.
    #[inline]
    pub fn undistort(&self, p: [f64; 2]) -> [f64; 2] {
        if self.is_identity() {
            return p;
        }
        let (dx, dy) = (p[0] - self.center[0], p[1] - self.center[1]);
        let r2 = (dx * dx + dy * dy) / (self.radius * self.radius);
        let s = self.factor(r2);
        [self.center[0] + dx * s, self.center[1] + dy * s]
    }

    /// Undistorted pixel → distorted (delivered) pixel, or `None` where the
    /// lens model does not reach (beyond the radius where it folds over).
    pub fn distort(&self, q: [f64; 2]) -> Option<[f64; 2]> {
        if self.is_identity() {
            return Some(q);
        }
        let (ux, uy) = (q[0] - self.center[0], q[1] - self.center[1]);
        let ru = ux.hypot(uy) / self.radius;
        if ru == 0.0 {
            return Some(q);
        }
        // Solve ρ(1 + k1 ρ² + k2 ρ⁴) = ru for ρ ≥ 0 (Newton from ρ = ru).
        let mut rho = ru;
        for _ in 0..30 {
            let r2 = rho * rho;
            let f = rho * self.factor(r2) - ru;
            let df = 1.0 + 3.0 * self.k1 * r2 + 5.0 * self.k2 * r2 * r2;
            if df <= 1e-3 {
                return None;
            }
            let step = f / df;
            rho -= step;
            if rho < 0.0 {
                rho = 0.5 * (rho + step);
            }
            if step.abs() < 1e-12 {
                break;
            }
        }
        let r2 = rho * rho;
        let df = 1.0 + 3.0 * self.k1 * r2 + 5.0 * self.k2 * r2 * r2;
        if !rho.is_finite() || df <= 1e-3 || (rho * self.factor(r2) - ru).abs() > 1e-9 {
            return None;
        }
        let s = rho / ru;
        Some([self.center[0] + ux * s, self.center[1] + uy * s])
    }

    /// Whether the coefficients describe a plausible lens: both within
    /// ±[`MAX_COEFFICIENT`] and the undistortion one-to-one and not too
    /// strongly compressing up to 10 % beyond the frame corners
    /// (`1 + 3 k1 r² + 5 k2 r⁴ ≥ 0.25` for `r ≤ 1.1`).
    pub fn is_plausible(&self) -> bool {
        if !(self.k1.is_finite() && self.k2.is_finite()) {
            return false;
        }
        if self.k1.abs() > MAX_COEFFICIENT || self.k2.abs() > MAX_COEFFICIENT {
            return false;
        }
        (0..=44).all(|k| {
            let r2 = (k as f64 / 40.0).powi(2);
            1.0 + 3.0 * self.k1 * r2 + 5.0 * self.k2 * r2 * r2 >= 0.25
        })
    }

    /// Points along the border of a `w × h` frame (delivered pixels),
    /// `per_side` per side, corners included: under a lens the footprint's
    /// sides are curved, so bounds need more than the four corners.
    pub fn border_points(&self, w: f64, h: f64, per_side: usize) -> Vec<[f64; 2]> {
        let n = if self.is_identity() {
            1
        } else {
            per_side.max(1)
        };
        let mut pts = Vec::with_capacity(4 * n);
        for k in 0..n {
            let t = k as f64 / n as f64;
            pts.push([t * (w - 1.0), 0.0]);
            pts.push([w - 1.0, t * (h - 1.0)]);
            pts.push([(1.0 - t) * (w - 1.0), h - 1.0]);
            pts.push([0.0, (1.0 - t) * (h - 1.0)]);
        }
        pts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distortion_inverts_the_undistortion_and_the_identity_is_exact() {
        let l = RadialDistortion::new(0.12, -0.04, 640, 360);
        for p in [
            [0.0, 0.0],
            [639.0, 359.0],
            [320.0, 10.0],
            [319.5, 179.5],
            [50.0, 300.0],
        ] {
            let u = l.undistort(p);
            let d = l.distort(u).unwrap();
            assert!(
                (d[0] - p[0]).abs() < 1e-6 && (d[1] - p[1]).abs() < 1e-6,
                "{p:?} {d:?}"
            );
        }
        // The corner moves outward by k1 + k2 of the half diagonal.
        let u = l.undistort([0.0, 0.0]);
        let moved = (u[0] - 0.0).hypot(u[1] - 0.0);
        assert!((moved / (0.08 * l.radius) - 1.0).abs() < 0.02, "{moved}");
        let id = RadialDistortion::new(0.0, 0.0, 640, 360);
        assert_eq!(id.undistort([3.0, 4.0]), [3.0, 4.0]);
        assert_eq!(id.distort([3.0, 4.0]), Some([3.0, 4.0]));
        // Coefficients are scale-free: the same lens at half resolution.
        let half = l.scaled(0.5);
        let a = half.undistort([10.0, 20.0]);
        let b = l.undistort([20.0, 40.0]);
        assert!((a[0] * 2.0 - b[0]).abs() < 1e-9 && (a[1] * 2.0 - b[1]).abs() < 1e-9);
    }

    #[test]
    fn folding_or_huge_coefficients_are_implausible() {
        assert!(RadialDistortion::new(0.1, 0.0, 64, 64).is_plausible());
        assert!(RadialDistortion::new(-0.2, 0.05, 64, 64).is_plausible());
        assert!(!RadialDistortion::new(0.9, 0.0, 64, 64).is_plausible());
        assert!(!RadialDistortion::new(-0.3, -0.3, 64, 64).is_plausible());
        assert!(!RadialDistortion::new(f64::NAN, 0.0, 64, 64).is_plausible());
        // Beyond the fold the inverse does not exist.
        let l = RadialDistortion::new(-0.3, 0.0, 100, 100);
        assert!(l.distort([1000.0, 1000.0]).is_none());
    }
}
