//! Pyramidal Lucas–Kanade optical flow for sparse points (Bouguet's formulation).
//!
//! For each point the flow is estimated at the coarsest pyramid level first,
//! refined by Gauss–Newton iterations on a `(2r+1)²` window with bilinear
//! sampling, and propagated (doubled) to the next finer level.

use crate::imgproc::gradient::scharr;
use crate::imgproc::pyramid::Pyramid;
use crate::imgproc::Plane;
use crate::CoreError;
use rayon::prelude::*;
use std::sync::OnceLock;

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
        if self.window_radius == 0 || self.window_radius > MAX_RADIUS {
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

/// An image prepared for tracking: its Gaussian pyramid. The Scharr
/// gradients of a level are computed on first use ([`LkPyramid::grad_x`]) and
/// kept; the tracker itself differentiates the interpolated window instead,
/// so building a pyramid costs only the downsampling.
#[derive(Debug, Clone)]
pub struct LkPyramid {
    pub images: Vec<Plane>,
    gradients: Vec<OnceLock<(Plane, Plane)>>,
}

impl LkPyramid {
    /// Build `levels` levels from a luma plane (values 0..1).
    pub fn new(plane: Plane, levels: usize) -> Self {
        let pyr = Pyramid::new(plane, levels);
        Self {
            gradients: pyr.levels.iter().map(|_| OnceLock::new()).collect(),
            images: pyr.levels,
        }
    }

    fn gradients(&self, level: usize) -> &(Plane, Plane) {
        self.gradients[level].get_or_init(|| scharr(&self.images[level]))
    }

    /// Scharr x-derivative of level `level` (computed once, on first use).
    pub fn grad_x(&self, level: usize) -> &Plane {
        &self.gradients(level).0
    }

    /// Scharr y-derivative of level `level` (computed once, on first use).
    pub fn grad_y(&self, level: usize) -> &Plane {
        &self.gradients(level).1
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
    let track = |scratch: &mut Scratch, i: usize| {
        let p = points[i];
        if !inside(p) {
            return TrackedPoint {
                position: p,
                status: PointStatus::OutOfBounds,
                residual: f32::INFINITY,
                fb_error: 0.0,
            };
        }
        let guess = guesses
            .map(|g| g[i])
            .filter(|g| g[0].is_finite() && g[1].is_finite());
        let fwd = track_one(prev, next, p, guess, params, scratch);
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
            let back = track_one(next, prev, tp.position, Some(p), params, scratch);
            let fb = ((back.position[0] - p[0]).powi(2) + (back.position[1] - p[1]).powi(2)).sqrt();
            tp.fb_error = fb;
            if back.status != PointStatus::Ok || fb > params.max_fb_error {
                tp.status = PointStatus::ForwardBackward;
            }
        }
        tp
    };
    let window = Window::new(params.window_radius);
    if points.len() <= 1 {
        let mut scratch = Scratch::new(window);
        return Ok((0..points.len()).map(|i| track(&mut scratch, i)).collect());
    }
    // Points are independent: split them over the thread pool in chunks,
    // each with its own scratch buffers (no allocation per point).
    // Visit them in raster order of 32-pixel bands so that neighbouring windows
    // share cache lines, then put the results back in the caller's order.
    let mut order: Vec<usize> = (0..points.len()).collect();
    let band = |p: [f32; 2]| {
        let y = if p[1].is_finite() { p[1] } else { 0.0 };
        let x = if p[0].is_finite() { p[0] } else { 0.0 };
        ((y / 32.0) as i64, x as i64)
    };
    order.sort_by_key(|&i| band(points[i]));
    let tracked: Vec<TrackedPoint> = order
        .par_iter()
        .with_min_len(16)
        .map_init(|| Scratch::new(window), |s, &i| track(s, i))
        .collect();
    let mut out = tracked.clone();
    for (&i, t) in order.iter().zip(tracked) {
        out[i] = t;
    }
    Ok(out)
}

struct OneResult {
    position: [f32; 2],
    status: PointStatus,
    residual: f32,
}

/// Accumulator lanes: independent partial sums let the reductions vectorise
/// (one AVX register of `f32`).
const LANES: usize = 8;

/// Largest window radius [`LkParams::validate`] accepts.
const MAX_RADIUS: usize = 64;

/// The integration window's geometry. Window buffers hold `side` rows of
/// `stride` values: the side rounded up to whole [`LANES`]-wide blocks, so
/// that every inner loop runs over full blocks. The padding columns of the
/// template and its gradients are zero, so they add nothing to any sum.
#[derive(Debug, Clone, Copy)]
struct Window {
    r: usize,
    side: usize,
    stride: usize,
}

impl Window {
    fn new(r: usize) -> Self {
        let side = 2 * r + 1;
        Self {
            r,
            side,
            stride: side.div_ceil(LANES) * LANES,
        }
    }

    fn len(&self) -> usize {
        self.side * self.stride
    }
}

/// One thread's window buffers, reused from point to point.
struct Scratch {
    /// The template patch, one pixel larger than the window on every side.
    patch: Vec<f32>,
    tmpl: Vec<f32>,
    gx: Vec<f32>,
    gy: Vec<f32>,
    warped: Vec<f32>,
}

impl Scratch {
    fn new(win: Window) -> Self {
        let n = win.len();
        Self {
            patch: vec![0.0; (win.side + 2) * (win.stride + 2)],
            tmpl: vec![0.0; n],
            gx: vec![0.0; n],
            gy: vec![0.0; n],
            warped: vec![0.0; n],
        }
    }
}

/// Track one point. On x86-64 CPUs with AVX2 the same code is compiled a
/// second time for AVX2 (eight `f32` lanes) and chosen at run time.
fn track_one(
    prev: &LkPyramid,
    next: &LkPyramid,
    p: [f32; 2],
    guess: Option<[f32; 2]>,
    params: &LkParams,
    scratch: &mut Scratch,
) -> OneResult {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU supports AVX2 and FMA, checked just above.
        return unsafe { track_one_avx2(prev, next, p, guess, params, scratch) };
    }
    track_one_impl::<false>(prev, next, p, guess, params, scratch)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn track_one_avx2(
    prev: &LkPyramid,
    next: &LkPyramid,
    p: [f32; 2],
    guess: Option<[f32; 2]>,
    params: &LkParams,
    scratch: &mut Scratch,
) -> OneResult {
    track_one_impl::<true>(prev, next, p, guess, params, scratch)
}

/// The tracker of one point; `AVX` selects the kernels of [`super::lk_avx2`]
/// (only from [`track_one_avx2`]).
#[inline(always)]
fn track_one_impl<const AVX: bool>(
    prev: &LkPyramid,
    next: &LkPyramid,
    p: [f32; 2],
    guess: Option<[f32; 2]>,
    params: &LkParams,
    scratch: &mut Scratch,
) -> OneResult {
    let mut levels = prev.images.len().min(next.images.len());
    let win = Window::new(params.window_radius);
    let r = win.r as isize;
    let n = win.side * win.side;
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
    let Scratch {
        patch,
        tmpl,
        gx: gxs,
        gy: gys,
        warped,
    } = scratch;
    let mut status = PointStatus::Ok;
    let mut residual = 0.0;
    let lim = 4.0 * (r as f32 + 1.0);
    for level in (0..levels).rev() {
        let s = (1u32 << level) as f32;
        let u = [p[0] / s, p[1] / s];
        let (img_i, img_j) = (&prev.images[level], &next.images[level]);
        // The template and its Scharr gradients from one interpolated patch
        // one pixel larger than the window: interpolation at a fixed phase
        // commutes with the derivative filter, so this equals sampling
        // precomputed gradient images (away from the image border).
        // Windows crossing the border sample the (clamped) gradient images
        // instead, as the clamped patch would differentiate differently there.
        let at = Bilinear::new(u[0], u[1]);
        let (pw, ph) = (win.stride + 2, win.side + 2);
        let [gxx, gxy, gyy] = if at.inside(img_i, win.r + 1, pw, ph) {
            at.fill::<AVX>(img_i, win.r + 1, pw, ph, patch);
            window_gradients::<AVX>(patch, win, tmpl, gxs, gys)
        } else {
            at.fill::<AVX>(img_i, win.r, win.stride, win.side, tmpl);
            at.fill::<AVX>(prev.grad_x(level), win.r, win.stride, win.side, gxs);
            at.fill::<AVX>(prev.grad_y(level), win.r, win.stride, win.side, gys);
            clear_padding(win, tmpl);
            clear_padding(win, gxs);
            clear_padding(win, gys);
            structure_tensor(gxs, gys)
        };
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
            let (ox, oy) = (u[0] + g[0] + nu[0], u[1] + g[1] + nu[1]);
            let (bx, by) =
                mismatch_at::<AVX>(img_j, &Bilinear::new(ox, oy), win, tmpl, gxs, gys, warped);
            let ex = (gyy * bx - gxy * by) / det;
            let ey = (gxx * by - gxy * bx) / det;
            if !(ex.is_finite() && ey.is_finite()) {
                break;
            }
            nu[0] += ex;
            nu[1] += ey;
            // Keep wild updates from running away.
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
            let at = Bilinear::new(u[0] + g[0], u[1] + g[1]);
            at.fill::<AVX>(img_j, win.r, win.stride, win.side, warped);
            let mut acc = 0.0f32;
            for (t, j) in tmpl
                .chunks_exact(win.stride)
                .zip(warped.chunks_exact(win.stride))
            {
                for (a, b) in t[..win.side].iter().zip(&j[..win.side]) {
                    acc += (a - b).abs();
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

/// Bilinear sampling at one sub-pixel phase: the integer corner and the four
/// weights, computed once per window position and shared by every pixel of
/// the window (and by the image and its gradients).
struct Bilinear {
    x0: isize,
    y0: isize,
    w: [f32; 4],
}

impl Bilinear {
    #[inline(always)]
    fn new(x: f32, y: f32) -> Self {
        let (xf, yf) = (x.floor(), y.floor());
        let (fx, fy) = (x - xf, y - yf);
        Self {
            x0: xf as isize,
            y0: yf as isize,
            w: [
                (1.0 - fx) * (1.0 - fy),
                fx * (1.0 - fy),
                (1.0 - fx) * fy,
                fx * fy,
            ],
        }
    }

    /// Whether the `cols × rows` block whose top-left sample sits `r` pixels
    /// up and left of here reads no pixel past the border (bilinear sampling
    /// reads one more column and row).
    #[inline(always)]
    fn inside(&self, img: &Plane, r: usize, cols: usize, rows: usize) -> bool {
        let ri = r as isize;
        self.x0 - ri >= 0
            && self.y0 - ri >= 0
            && self.x0 - ri + (cols as isize) < img.width as isize
            && self.y0 - ri + (rows as isize) < img.height as isize
    }

    /// The `cols × rows` block of samples starting `r` pixels up and left of
    /// here, row by row, into `out` (`rows · cols` values). Blocks entirely
    /// inside the image read contiguous rows; others clamp.
    #[inline(always)]
    fn fill<const AVX: bool>(
        &self,
        img: &Plane,
        r: usize,
        cols: usize,
        rows: usize,
        out: &mut [f32],
    ) {
        let ri = r as isize;
        let [w00, w01, w10, w11] = self.w;
        let out = &mut out[..cols * rows];
        if !self.inside(img, r, cols, rows) {
            // Clamp the rows and columns once, not every sample.
            let clamp = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
            let mut xs = [0usize; 2 * MAX_RADIUS + 2 * LANES + 4];
            for (k, v) in xs.iter_mut().enumerate().take(cols + 1) {
                *v = clamp(self.x0 - ri + k as isize, img.width);
            }
            for (row, o) in out.chunks_exact_mut(cols).enumerate() {
                let y0 = clamp(self.y0 - ri + row as isize, img.height) * img.width;
                let y1 = clamp(self.y0 - ri + row as isize + 1, img.height) * img.width;
                let (r0, r1) = (&img.data[y0..y0 + img.width], &img.data[y1..y1 + img.width]);
                #[cfg(target_arch = "x86_64")]
                if AVX {
                    // Gather the clamped rows once, then interpolate them
                    // like an inside row.
                    let mut g0 = [0f32; 2 * MAX_RADIUS + 2 * LANES + 4];
                    let mut g1 = [0f32; 2 * MAX_RADIUS + 2 * LANES + 4];
                    for ((x, a), b) in xs[..=cols].iter().zip(&mut g0).zip(&mut g1) {
                        *a = r0[*x];
                        *b = r1[*x];
                    }
                    // SAFETY: only reached from `track_one_avx2`, whose
                    // caller checked that the CPU has AVX2 and FMA.
                    unsafe { super::lk_avx2::interp_row(&g0[..=cols], &g1[..=cols], self.w, o) };
                    continue;
                }
                for (k, v) in o.iter_mut().enumerate() {
                    let (a, b) = (xs[k], xs[k + 1]);
                    *v = w00 * r0[a] + w01 * r0[b] + w10 * r1[a] + w11 * r1[b];
                }
            }
            return;
        }
        let stride = img.width;
        let left = (self.x0 - ri) as usize;
        let top = (self.y0 - ri) as usize;
        for (row, o) in out.chunks_exact_mut(cols).enumerate() {
            let a = (top + row) * stride + left;
            let (r0, r1) = (
                &img.data[a..a + cols + 1],
                &img.data[a + stride..a + stride + cols + 1],
            );
            #[cfg(target_arch = "x86_64")]
            if AVX {
                // SAFETY: only reached from `track_one_avx2`, whose caller
                // checked that the CPU has AVX2 and FMA.
                unsafe { super::lk_avx2::interp_row(r0, r1, self.w, o) };
                continue;
            }
            for (k, v) in o.iter_mut().enumerate() {
                *v = w00 * r0[k] + w01 * r0[k + 1] + w10 * r1[k] + w11 * r1[k + 1];
            }
        }
    }
}

/// Zero the padding columns of a window buffer.
#[inline(always)]
fn clear_padding(win: Window, buf: &mut [f32]) {
    for row in buf.chunks_exact_mut(win.stride) {
        row[win.side..].fill(0.0);
    }
}

/// `Σ (t − j)·gx` and `Σ (t − j)·gy` over the window, where `j` is `img`
/// sampled at `at`. Inside the image the samples are interpolated and used
/// in the same pass, block by block, without being stored; near the border
/// they are clamped into `warped` first.
#[inline(always)]
fn mismatch_at<const AVX: bool>(
    img: &Plane,
    at: &Bilinear,
    win: Window,
    t: &[f32],
    gx: &[f32],
    gy: &[f32],
    warped: &mut [f32],
) -> (f32, f32) {
    let (bx, by) = if at.inside(img, win.r, win.stride, win.side) {
        let [w00, w01, w10, w11] = at.w;
        let stride = img.width;
        let left = (at.x0 - win.r as isize) as usize;
        let top = (at.y0 - win.r as isize) as usize;
        #[cfg(target_arch = "x86_64")]
        if AVX {
            // SAFETY: only reached from `track_one_avx2`, whose caller
            // checked that the CPU has AVX2 and FMA.
            return unsafe {
                super::lk_avx2::mismatch(
                    &img.data, stride, left, top, win.side, win.stride, at.w, t, gx, gy,
                )
            };
        }
        let (mut bx, mut by) = ([0f32; LANES], [0f32; LANES]);
        let rows = t
            .chunks_exact(win.stride)
            .zip(gx.chunks_exact(win.stride).zip(gy.chunks_exact(win.stride)));
        for (row, (tr, (ar, br))) in rows.enumerate() {
            let a = (top + row) * stride + left;
            let (r0, r1) = (
                &img.data[a..a + win.stride + 1],
                &img.data[a + stride..a + stride + win.stride + 1],
            );
            let blocks = r0[..win.stride]
                .chunks_exact(LANES)
                .zip(r0[1..].chunks_exact(LANES))
                .zip(
                    r1[..win.stride]
                        .chunks_exact(LANES)
                        .zip(r1[1..].chunks_exact(LANES)),
                )
                .zip(
                    tr.chunks_exact(LANES)
                        .zip(ar.chunks_exact(LANES).zip(br.chunks_exact(LANES))),
                );
            for (((p00, p01), (p10, p11)), (tv, (av, bv))) in blocks {
                for l in 0..LANES {
                    let j = w00 * p00[l] + w01 * p01[l] + w10 * p10[l] + w11 * p11[l];
                    let d = tv[l] - j;
                    bx[l] += d * av[l];
                    by[l] += d * bv[l];
                }
            }
        }
        (bx, by)
    } else {
        at.fill::<AVX>(img, win.r, win.stride, win.side, warped);
        let (mut bx, mut by) = ([0f32; LANES], [0f32; LANES]);
        let blocks = t
            .chunks_exact(LANES)
            .zip(warped.chunks_exact(LANES))
            .zip(gx.chunks_exact(LANES).zip(gy.chunks_exact(LANES)));
        for ((tv, jv), (av, bv)) in blocks {
            for l in 0..LANES {
                let d = tv[l] - jv[l];
                bx[l] += d * av[l];
                by[l] += d * bv[l];
            }
        }
        (bx, by)
    };
    (hsum(bx), hsum(by))
}

#[inline(always)]
fn hsum(v: [f32; LANES]) -> f32 {
    v.iter().sum()
}

/// `[Σ gx², Σ gx·gy, Σ gy²]` over the window (whole blocks: the padding is zero).
#[inline(always)]
fn structure_tensor(gx: &[f32], gy: &[f32]) -> [f32; 3] {
    let (mut xx, mut xy, mut yy) = ([0f32; LANES], [0f32; LANES], [0f32; LANES]);
    for (a, b) in gx.chunks_exact(LANES).zip(gy.chunks_exact(LANES)) {
        for l in 0..LANES {
            xx[l] += a[l] * a[l];
            xy[l] += a[l] * b[l];
            yy[l] += b[l] * b[l];
        }
    }
    [hsum(xx), hsum(xy), hsum(yy)]
}

/// The template, its Scharr gradients (padding cleared) and the structure
/// tensor from the interpolated patch.
#[inline(always)]
fn window_gradients<const AVX: bool>(
    patch: &[f32],
    win: Window,
    tmpl: &mut [f32],
    gx: &mut [f32],
    gy: &mut [f32],
) -> [f32; 3] {
    #[cfg(target_arch = "x86_64")]
    if AVX {
        // SAFETY: only reached from `track_one_avx2`, whose caller checked
        // that the CPU has AVX2 and FMA.
        return unsafe { super::lk_avx2::scharr_tensor(patch, win.side, win.stride, tmpl, gx, gy) };
    }
    patch_scharr(patch, win, tmpl, gx, gy);
    clear_padding(win, tmpl);
    clear_padding(win, gx);
    clear_padding(win, gy);
    structure_tensor(gx, gy)
}

/// Split a `(side+2) × (stride+2)` patch into the template (its interior)
/// and the Scharr derivatives there (`[3 10 3]`, central difference, divided
/// by 32), rows of `stride` values; the caller clears the padding columns.
#[inline(always)]
fn patch_scharr(patch: &[f32], win: Window, tmpl: &mut [f32], gx: &mut [f32], gy: &mut [f32]) {
    let (side, stride) = (win.side, win.stride);
    let ps = stride + 2;
    for y in 0..side {
        let (rm, r0, rp) = (
            &patch[y * ps..y * ps + ps],
            &patch[(y + 1) * ps..(y + 1) * ps + ps],
            &patch[(y + 2) * ps..(y + 2) * ps + ps],
        );
        let o = y * stride;
        let (t, ox, oy) = (
            &mut tmpl[o..o + stride],
            &mut gx[o..o + stride],
            &mut gy[o..o + stride],
        );
        for x in 0..stride {
            t[x] = r0[x + 1];
            ox[x] = (3.0 * (rm[x + 2] - rm[x] + rp[x + 2] - rp[x]) + 10.0 * (r0[x + 2] - r0[x]))
                * (1.0 / 32.0);
            oy[x] = (3.0 * (rp[x] - rm[x] + rp[x + 2] - rm[x + 2])
                + 10.0 * (rp[x + 1] - rm[x + 1]))
                * (1.0 / 32.0);
        }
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
    fn a_rotation_is_tracked_to_a_small_end_point_error_in_the_callers_order() {
        // b(q) = a(R⁻¹(q − c − t) + c): a rigid motion with a known flow.
        let (w, h) = (240usize, 180usize);
        let (th, t, c) = (0.02f32, [2.3f32, -1.7f32], [120.0f32, 90.0f32]);
        let tex = |x: f32, y: f32| {
            0.5 + 0.2 * (0.21 * x + 0.13 * y).sin()
                + 0.15 * (0.07 * x - 0.29 * y + 1.0).sin()
                + 0.1 * (0.33 * x + 0.27 * y + 2.0).sin()
        };
        let plane = |f: &dyn Fn(f32, f32) -> f32| {
            Plane::from_vec(
                w,
                h,
                (0..w * h)
                    .map(|i| f((i % w) as f32, (i / w) as f32))
                    .collect(),
            )
            .unwrap()
        };
        let a = LkPyramid::new(plane(&tex), 3);
        let b = LkPyramid::new(
            plane(&|x, y| {
                let (qx, qy) = (x - c[0] - t[0], y - c[1] - t[1]);
                tex(
                    c[0] + th.cos() * qx + th.sin() * qy,
                    c[1] - th.sin() * qx + th.cos() * qy,
                )
            }),
            3,
        );
        let truth = |p: [f32; 2]| {
            let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
            [
                c[0] + th.cos() * dx - th.sin() * dy + t[0],
                c[1] + th.sin() * dx + th.cos() * dy + t[1],
            ]
        };
        // A grid of points whose windows stay inside both images.
        let pts: Vec<[f32; 2]> = (0..11)
            .flat_map(|j| (0..14).map(move |i| [14.3 + i as f32 * 16.1, 12.7 + j as f32 * 14.2]))
            .collect();
        let params = LkParams {
            forward_backward: false,
            ..LkParams::default()
        };
        let res = track_points(&a, &b, &pts, None, &params).unwrap();
        let mut epe = 0.0;
        for (p, r) in pts.iter().zip(&res) {
            let q = truth(*p);
            let e = ((r.position[0] - q[0]).powi(2) + (r.position[1] - q[1]).powi(2)).sqrt();
            assert!(e < 0.3, "{p:?} → {r:?}, truth {q:?}");
            epe += e / pts.len() as f32;
        }
        // A translation-only window model leaves a small error under rotation.
        assert!(epe < 0.07, "mean end-point error {epe}");
        // The spatial visiting order is invisible to the caller.
        let rev: Vec<[f32; 2]> = pts.iter().rev().copied().collect();
        let res_rev = track_points(&a, &b, &rev, None, &params).unwrap();
        assert!(res.iter().zip(res_rev.iter().rev()).all(|(x, y)| x == y));
    }

    #[test]
    fn lazily_computed_gradients_are_the_scharr_gradients_of_each_level() {
        let pyr = LkPyramid::new(textured(50, 40, [0.0, 0.0]), 3);
        for l in 0..pyr.images.len() {
            let (gx, gy) = scharr(&pyr.images[l]);
            assert_eq!(pyr.grad_x(l), &gx);
            assert_eq!(pyr.grad_y(l), &gy);
        }
    }

    #[test]
    fn the_avx2_kernels_track_like_the_portable_loops_inside_and_at_the_border() {
        let a = LkPyramid::new(textured(160, 120, [0.0, 0.0]), 3);
        let b = LkPyramid::new(textured(160, 120, [3.3, -2.6]), 3);
        let params = LkParams {
            window_radius: 10,
            ..LkParams::default()
        };
        let mut s1 = Scratch::new(Window::new(params.window_radius));
        let mut s2 = Scratch::new(Window::new(params.window_radius));
        // Centre, near each border (clamped windows), and a corner.
        for p in [
            [80.0, 60.0],
            [5.5, 60.2],
            [150.3, 40.0],
            [70.0, 3.0],
            [155.0, 116.0],
        ] {
            let fast = track_one(&a, &b, p, None, &params, &mut s1);
            let portable = track_one_impl::<false>(&a, &b, p, None, &params, &mut s2);
            assert_eq!(fast.status, portable.status, "{p:?}");
            for k in 0..2 {
                assert!(
                    (fast.position[k] - portable.position[k]).abs() < 1e-3,
                    "{p:?}: {:?} vs {:?}",
                    fast.position,
                    portable.position
                );
            }
            assert!((fast.residual - portable.residual).abs() < 1e-4);
        }
        let ok = track_one(&a, &b, [80.0, 60.0], None, &params, &mut s1);
        assert!((ok.position[0] - 83.3).abs() < 0.05 && (ok.position[1] - 57.4).abs() < 0.05);
    }

    #[test]
    fn mismatched_image_sizes_are_rejected() {
        let a = LkPyramid::new(Plane::new(32, 32, 0.0), 1);
        let b = LkPyramid::new(Plane::new(33, 32, 0.0), 1);
        assert!(track_points(&a, &b, &[], None, &LkParams::default()).is_err());
    }
}
