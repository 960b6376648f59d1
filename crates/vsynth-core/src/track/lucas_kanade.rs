//! Pyramidal Lucas–Kanade optical flow for sparse points (Bouguet's formulation).
//!
//! For each point the flow is estimated at the coarsest pyramid level first,
//! refined by Gauss–Newton iterations on a `(2r+1)²` window with bilinear
//! sampling, and propagated (doubled) to the next finer level.

use crate::imgproc::gradient::scharr;
use crate::imgproc::pyramid::Pyramid;
use crate::imgproc::Plane;
use crate::CoreError;

/// Parameters of [`track_points`].
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LkParams {
    /// Half-size of the square integration window in pixels (window is `2r+1`).
    pub window_radius: usize,
    /// Number of pyramid levels (1 = no pyramid).
    pub levels: usize,
    /// Gauss–Newton iterations per level at most.
    pub max_iterations: usize,
    /// Stop iterating when the update is shorter than this (pixels).
    pub epsilon: f32,
    /// Minimum eigenvalue of the window's structure tensor divided by the
    /// window area; below it the point is untextured and reported as failed.
    pub min_eigenvalue: f32,
    /// Maximum mean absolute intensity residual (intensities are 0..1) over the
    /// window after convergence; above it the track is reported as failed.
    pub max_residual: f32,
    /// Maximum forward–backward error in pixels (tracking the result back to
    /// the first image must land within this distance of the start). Checked
    /// only when `forward_backward` is true.
    pub max_fb_error: f32,
    /// Run the backward pass and check the forward–backward error.
    pub forward_backward: bool,
    /// When > 0, an exhaustive integer search (sum of squared differences over
    /// the window, ±`search_radius` pixels around the guess) at full
    /// resolution replaces the coarse pyramid levels; LK then refines at level
    /// 0. Robust for small parts that move differently from their surroundings.
    pub search_radius: usize,
}

impl Default for LkParams {
    fn default() -> Self {
        Self {
            window_radius: 7,
            levels: 3,
            max_iterations: 30,
            epsilon: 0.01,
            min_eigenvalue: 1e-5,
            max_residual: 0.12,
            max_fb_error: 1.5,
            forward_backward: true,
            search_radius: 0,
        }
    }
}

impl LkParams {
    /// Check every field's range (also done by the tracker itself).
    pub fn validate(&self) -> Result<(), CoreError> {
        if self.window_radius == 0 || self.window_radius > 64 {
            return Err(CoreError::invalid(
                "window_radius",
                "1..=64",
                self.window_radius,
            ));
        }
        if self.levels == 0 || self.levels > 10 {
            return Err(CoreError::invalid("levels", "1..=10", self.levels));
        }
        if self.search_radius > 64 {
            return Err(CoreError::invalid(
                "search_radius",
                "0..=64",
                self.search_radius,
            ));
        }
        if self.max_iterations == 0 || self.max_iterations > 1000 {
            return Err(CoreError::invalid(
                "max_iterations",
                "1..=1000",
                self.max_iterations,
            ));
        }
        for (name, v) in [
            ("epsilon", self.epsilon),
            ("min_eigenvalue", self.min_eigenvalue),
            ("max_residual", self.max_residual),
            ("max_fb_error", self.max_fb_error),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CoreError::invalid(name, "a finite non-negative number", v));
            }
        }
        Ok(())
    }
}

/// An image prepared for tracking: its Gaussian pyramid and the Scharr
/// gradients of every level. Build once per frame and reuse for both
/// directions of the forward–backward check.
#[derive(Debug, Clone)]
pub struct LkPyramid {
    pub images: Vec<Plane>,
    pub grad_x: Vec<Plane>,
    pub grad_y: Vec<Plane>,
}

impl LkPyramid {
    /// Build `levels` levels from a luma plane (values 0..1).
    pub fn new(plane: Plane, levels: usize) -> Self {
        let pyr = Pyramid::new(plane, levels);
        let mut grad_x = Vec::with_capacity(pyr.len());
        let mut grad_y = Vec::with_capacity(pyr.len());
        for l in &pyr.levels {
            let (gx, gy) = scharr(l);
            grad_x.push(gx);
            grad_y.push(gy);
        }
        Self {
            images: pyr.levels,
            grad_x,
            grad_y,
        }
    }

    /// Build from an RGB frame's luma.
    pub fn from_frame(frame: &crate::Frame, levels: usize) -> Self {
        Self::new(Plane::luma(frame), levels)
    }

    pub fn width(&self) -> usize {
        self.images.first().map_or(0, |p| p.width)
    }

    pub fn height(&self) -> usize {
        self.images.first().map_or(0, |p| p.height)
    }
}

/// Why a point's track is (not) trustworthy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PointStatus {
    Ok,
    /// The start or end position is outside the image.
    OutOfBounds,
    /// The window has too little texture (small structure-tensor eigenvalue).
    Untextured,
    /// The intensity residual after convergence is above `max_residual`.
    LargeResidual,
    /// Tracking back did not return to the start (`max_fb_error`).
    ForwardBackward,
}

/// One tracked point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedPoint {
    /// Position in the second image (the best estimate even when failed).
    pub position: [f32; 2],
    pub status: PointStatus,
    /// Mean absolute intensity residual over the window (0..1 intensities).
    pub residual: f32,
    /// Forward–backward error in pixels (0 when not checked).
    pub fb_error: f32,
}

impl TrackedPoint {
    pub fn is_ok(&self) -> bool {
        self.status == PointStatus::Ok
    }
}

/// Track `points` from image `prev` into image `next`. `guesses` (same length)
/// are optional initial positions in `next` (e.g. from a motion model).
pub fn track_points(
    prev: &LkPyramid,
    next: &LkPyramid,
    points: &[[f32; 2]],
    guesses: Option<&[[f32; 2]]>,
    params: &LkParams,
) -> Result<Vec<TrackedPoint>, CoreError> {
    params.validate()?;
    if prev.width() != next.width() || prev.height() != next.height() {
        return Err(CoreError::invalid(
            "next image size",
            format!("{}x{}", prev.width(), prev.height()),
            format!("{}x{}", next.width(), next.height()),
        ));
    }
    if let Some(g) = guesses {
        if g.len() != points.len() {
            return Err(CoreError::invalid(
                "guesses.len()",
                points.len().to_string(),
                g.len(),
            ));
        }
    }
    let (w, h) = (prev.width() as f32, prev.height() as f32);
    let inside = |p: [f32; 2]| {
        p[0].is_finite()
            && p[1].is_finite()
            && p[0] >= 0.0
            && p[1] >= 0.0
            && p[0] <= w - 1.0
            && p[1] <= h - 1.0
    };
    let mut out = Vec::with_capacity(points.len());
    for (i, &p) in points.iter().enumerate() {
        if !inside(p) {
            out.push(TrackedPoint {
                position: p,
                status: PointStatus::OutOfBounds,
                residual: f32::INFINITY,
                fb_error: 0.0,
            });
            continue;
        }
        let guess = guesses
            .map(|g| g[i])
            .filter(|g| g[0].is_finite() && g[1].is_finite());
        let fwd = track_one(prev, next, p, guess, params);
        let mut tp = TrackedPoint {
            position: fwd.position,
            status: fwd.status,
            residual: fwd.residual,
            fb_error: 0.0,
        };
        if tp.status == PointStatus::Ok && !inside(tp.position) {
            tp.status = PointStatus::OutOfBounds;
        }
        if tp.status == PointStatus::Ok && params.forward_backward {
            let back = track_one(next, prev, tp.position, Some(p), params);
            let fb = ((back.position[0] - p[0]).powi(2) + (back.position[1] - p[1]).powi(2)).sqrt();
            tp.fb_error = fb;
            if back.status != PointStatus::Ok || fb > params.max_fb_error {
                tp.status = PointStatus::ForwardBackward;
            }
        }
        out.push(tp);
    }
    Ok(out)
}

struct OneResult {
    position: [f32; 2],
    status: PointStatus,
    residual: f32,
}

fn track_one(
    prev: &LkPyramid,
    next: &LkPyramid,
    p: [f32; 2],
    guess: Option<[f32; 2]>,
    params: &LkParams,
) -> OneResult {
    let mut levels = prev.images.len().min(next.images.len());
    let r = params.window_radius as isize;
    let n = ((2 * r + 1) * (2 * r + 1)) as usize;
    let mut g0 = match guess {
        Some(q) => [q[0] - p[0], q[1] - p[1]],
        None => [0.0, 0.0],
    };
    if params.search_radius > 0 {
        g0 = integer_search(
            &prev.images[0],
            &next.images[0],
            p,
            g0,
            r,
            params.search_radius as isize,
        );
        levels = 1;
    }
    let top = levels - 1;
    let scale_top = (1u32 << top) as f32;
    // Flow guess at the coarsest level.
    let mut g = [g0[0] / scale_top, g0[1] / scale_top];
    let mut tmpl = vec![0.0f32; n];
    let mut gxs = vec![0.0f32; n];
    let mut gys = vec![0.0f32; n];
    let mut status = PointStatus::Ok;
    let mut residual = 0.0;
    for level in (0..levels).rev() {
        let s = (1u32 << level) as f32;
        let u = [p[0] / s, p[1] / s];
        let (img_i, img_j) = (&prev.images[level], &next.images[level]);
        let (ix, iy) = (&prev.grad_x[level], &prev.grad_y[level]);
        let (mut gxx, mut gxy, mut gyy) = (0.0f32, 0.0f32, 0.0f32);
        let mut idx = 0;
        for dy in -r..=r {
            for dx in -r..=r {
                let (x, y) = (u[0] + dx as f32, u[1] + dy as f32);
                tmpl[idx] = img_i.sample(x, y);
                let a = ix.sample(x, y);
                let b = iy.sample(x, y);
                gxs[idx] = a;
                gys[idx] = b;
                gxx += a * a;
                gxy += a * b;
                gyy += b * b;
                idx += 1;
            }
        }
        let det = gxx * gyy - gxy * gxy;
        let tr = gxx + gyy;
        let min_eig = 0.5 * (tr - ((gxx - gyy).powi(2) + 4.0 * gxy * gxy).sqrt());
        if min_eig / n as f32 <= params.min_eigenvalue || det.abs() < 1e-12 {
            if level == 0 {
                status = PointStatus::Untextured;
            }
            // Cannot refine here; carry the guess down.
            if level > 0 {
                g = [2.0 * g[0], 2.0 * g[1]];
            }
            continue;
        }
        let mut nu = [0.0f32, 0.0f32];
        for _ in 0..params.max_iterations {
            let (mut bx, mut by) = (0.0f32, 0.0f32);
            let mut idx = 0;
            let (ox, oy) = (u[0] + g[0] + nu[0], u[1] + g[1] + nu[1]);
            for dy in -r..=r {
                for dx in -r..=r {
                    let diff = tmpl[idx] - img_j.sample(ox + dx as f32, oy + dy as f32);
                    bx += diff * gxs[idx];
                    by += diff * gys[idx];
                    idx += 1;
                }
            }
            let ex = (gyy * bx - gxy * by) / det;
            let ey = (gxx * by - gxy * bx) / det;
            if !(ex.is_finite() && ey.is_finite()) {
                break;
            }
            nu[0] += ex;
            nu[1] += ey;
            // Keep wild updates from running away.
            let lim = 4.0 * (r as f32 + 1.0);
            nu[0] = nu[0].clamp(-lim, lim);
            nu[1] = nu[1].clamp(-lim, lim);
            if ex * ex + ey * ey < params.epsilon * params.epsilon {
                break;
            }
        }
        if level > 0 {
            g = [2.0 * (g[0] + nu[0]), 2.0 * (g[1] + nu[1])];
        } else {
            g = [g[0] + nu[0], g[1] + nu[1]];
            let (ox, oy) = (u[0] + g[0], u[1] + g[1]);
            let mut acc = 0.0;
            let mut idx = 0;
            for dy in -r..=r {
                for dx in -r..=r {
                    acc += (tmpl[idx] - img_j.sample(ox + dx as f32, oy + dy as f32)).abs();
                    idx += 1;
                }
            }
            residual = acc / n as f32;
            if status == PointStatus::Ok && residual > params.max_residual {
                status = PointStatus::LargeResidual;
            }
        }
    }
    OneResult {
        position: [p[0] + g[0], p[1] + g[1]],
        status,
        residual,
    }
}

/// The integer offset (around `g0`) minimising the SSD between the window
/// around `p` in `a` and the shifted window in `b`.
fn integer_search(
    a: &Plane,
    b: &Plane,
    p: [f32; 2],
    g0: [f32; 2],
    r: isize,
    radius: isize,
) -> [f32; 2] {
    let side = (2 * r + 1) as usize;
    let mut tmpl = Vec::with_capacity(side * side);
    for dy in -r..=r {
        for dx in -r..=r {
            tmpl.push(a.sample(p[0] + dx as f32, p[1] + dy as f32));
        }
    }
    // Sample b once on the whole search area (same sub-pixel phase as the guess).
    let (bx, by) = (p[0] + g0[0], p[1] + g0[1]);
    let span = (2 * (r + radius) + 1) as usize;
    let mut area = Vec::with_capacity(span * span);
    for y in -(r + radius)..=(r + radius) {
        for x in -(r + radius)..=(r + radius) {
            area.push(b.sample(bx + x as f32, by + y as f32));
        }
    }
    let mut best = (f32::INFINITY, 0isize, 0isize);
    for oy in -radius..=radius {
        for ox in -radius..=radius {
            let mut ssd = 0.0f32;
            for wy in 0..side {
                let row = ((oy + radius) as usize + wy) * span + (ox + radius) as usize;
                let t = &tmpl[wy * side..wy * side + side];
                for (tv, av) in t.iter().zip(&area[row..row + side]) {
                    let d = tv - av;
                    ssd += d * d;
                }
            }
            // Prefer small offsets on ties.
            let ssd = ssd + 1e-6 * (ox * ox + oy * oy) as f32;
            if ssd < best.0 {
                best = (ssd, ox, oy);
            }
        }
    }
    [g0[0] + best.1 as f32, g0[1] + best.2 as f32]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn textured(w: usize, h: usize, shift: [f32; 2]) -> Plane {
        let mut p = Plane::new(w, h, 0.0);
        for y in 0..h {
            for x in 0..w {
                let (fx, fy) = (x as f32 - shift[0], y as f32 - shift[1]);
                p.data[y * w + x] = 0.5
                    + 0.25 * (fx * 0.31).sin() * (fy * 0.23).cos()
                    + 0.2 * ((fx + 2.0 * fy) * 0.11).sin();
            }
        }
        p
    }

    #[test]
    fn tracks_a_subpixel_translation_of_several_pixels() {
        let a = LkPyramid::new(textured(96, 80, [0.0, 0.0]), 3);
        let b = LkPyramid::new(textured(96, 80, [6.3, -4.7]), 3);
        let pts = [[40.0, 40.0], [30.5, 50.25], [60.0, 30.0]];
        let res = track_points(&a, &b, &pts, None, &LkParams::default()).unwrap();
        for (p, t) in pts.iter().zip(&res) {
            assert!(t.is_ok(), "{t:?}");
            assert!((t.position[0] - p[0] - 6.3).abs() < 0.05, "{t:?}");
            assert!((t.position[1] - p[1] + 4.7).abs() < 0.05, "{t:?}");
            assert!(t.fb_error < 0.1);
        }
    }

    #[test]
    fn flat_windows_and_points_outside_are_reported_as_failures() {
        let flat = LkPyramid::new(Plane::new(64, 64, 0.5), 2);
        let res = track_points(
            &flat,
            &flat,
            &[[32.0, 32.0], [-5.0, 3.0]],
            None,
            &LkParams::default(),
        )
        .unwrap();
        assert_eq!(res[0].status, PointStatus::Untextured);
        assert_eq!(res[1].status, PointStatus::OutOfBounds);
    }

    #[test]
    fn an_unrelated_second_image_fails_the_residual_or_forward_backward_check() {
        let a = LkPyramid::new(textured(96, 80, [0.0, 0.0]), 3);
        let mut noise = Plane::new(96, 80, 0.0);
        let mut s = 12345u32;
        for v in noise.data.iter_mut() {
            s = s.wrapping_mul(1664525).wrapping_add(1013904223);
            *v = (s >> 8) as f32 / (1u32 << 24) as f32;
        }
        let b = LkPyramid::new(noise, 3);
        let res = track_points(&a, &b, &[[40.0, 40.0]], None, &LkParams::default()).unwrap();
        assert!(!res[0].is_ok(), "{:?}", res[0]);
    }

    #[test]
    fn integer_search_mode_finds_a_large_translation_of_a_small_patch() {
        // A small textured blob moves 11 px over a flat background.
        let blob = |cx: f32| {
            let mut p = Plane::new(80, 60, 0.5);
            for y in 0..60 {
                for x in 0..80 {
                    let (dx, dy) = (x as f32 - cx, y as f32 - 30.0);
                    if dx * dx + dy * dy < 25.0 {
                        p.data[y * 80 + x] = 0.5 + 0.4 * (dx / 1.5).tanh() * (dy / 1.5).tanh();
                    }
                }
            }
            p
        };
        let a = LkPyramid::new(blob(30.0), 3);
        let b = LkPyramid::new(blob(41.0), 3);
        let params = LkParams {
            window_radius: 4,
            search_radius: 14,
            ..LkParams::default()
        };
        let t = track_points(&a, &b, &[[30.0, 30.0]], None, &params).unwrap()[0];
        assert!(t.is_ok(), "{t:?}");
        assert!(
            (t.position[0] - 41.0).abs() < 0.1 && (t.position[1] - 30.0).abs() < 0.1,
            "{t:?}"
        );
    }

    #[test]
    fn mismatched_image_sizes_are_rejected() {
        let a = LkPyramid::new(Plane::new(32, 32, 0.0), 1);
        let b = LkPyramid::new(Plane::new(33, 32, 0.0), 1);
        assert!(track_points(&a, &b, &[], None, &LkParams::default()).is_err());
    }
}
