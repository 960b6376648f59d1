//! Window trajectories (thesis eq. 2.1): every window corner coordinate
//! follows `x(t) = (a·t + b) / (t + c)`, the image motion of a point moving
//! at constant speed toward (or away from) a perspective camera.
//!
//! Three keyframes determine a, b, c exactly; more are fitted by linear least
//! squares on `a·t + b − c·x = x·t`. Time is normalised around the keyframes
//! for conditioning. When the points are (nearly) collinear in (t, x) the
//! motion is linear (c → ∞) and a linear model is used. Fits whose pole
//! `t = −c` lies inside the vehicle's time span are rejected and replaced by
//! the best least-squares fit with its pole outside the span (or a line);
//! when none comes close to the data the fit fails.
//!
//! [`WindowTrajectory::through_keyframes`] is the model that cannot fail: each
//! edge interpolated piecewise linearly through the keyframes (monotone where
//! the keyframes are) and held at the end keyframes outside them. Every window
//! it yields is a convex combination of keyframe windows, so it never collapses.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::annotation::Rect;

/// One coordinate of a trajectory as a function of the frame index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Curve {
    /// `x(s) = (a·s + b) / (s + c)` with `s = (t − t0) / scale`.
    Hyperbolic {
        a: f64,
        b: f64,
        c: f64,
        t0: f64,
        scale: f64,
    },
    /// `x(s) = p·s + q` with `s = (t − t0) / scale`.
    Linear { p: f64, q: f64, t0: f64, scale: f64 },
    /// Linear interpolation through `(t, x)` knots (increasing t), constant outside them.
    Piecewise { knots: Vec<(f64, f64)> },
}

impl Curve {
    /// Value at (fractional) frame `t`.
    pub fn eval(&self, t: f64) -> f64 {
        match *self {
            Curve::Hyperbolic { a, b, c, t0, scale } => {
                let s = (t - t0) / scale;
                (a * s + b) / (s + c)
            }
            Curve::Linear { p, q, t0, scale } => p * (t - t0) / scale + q,
            Curve::Piecewise { ref knots } => piecewise_eval(knots, t),
        }
    }

    /// The pole in frames, when the curve has one.
    pub fn pole(&self) -> Option<f64> {
        match *self {
            Curve::Hyperbolic { c, t0, scale, .. } => Some(t0 - c * scale),
            Curve::Linear { .. } | Curve::Piecewise { .. } => None,
        }
    }

    /// The limit for t → ±∞ (the vanishing coordinate), when the curve has one.
    pub fn asymptote(&self) -> Option<f64> {
        match *self {
            Curve::Hyperbolic { a, .. } => Some(a),
            Curve::Linear { .. } | Curve::Piecewise { .. } => None,
        }
    }

    /// Fit samples `(t, x)` (at least 3, distinct t). `span` is the time range the
    /// curve must be valid on (no pole inside, with a small margin).
    pub fn fit(ts: &[f64], xs: &[f64], span: (f64, f64)) -> Result<Curve, String> {
        let n = ts.len();
        if n < 3 || xs.len() != n {
            return Err(format!("need at least 3 samples, got {n}"));
        }
        let t0 = ts.iter().sum::<f64>() / n as f64;
        let scale = (ts.iter().fold(f64::MIN, |m, t| m.max(*t))
            - ts.iter().fold(f64::MAX, |m, t| m.min(*t)))
        .max(1.0);
        let s: Vec<f64> = ts.iter().map(|t| (t - t0) / scale).collect();
        // Linear least squares first: it is the fallback and the collinearity test.
        let lin = {
            let a = DMatrix::from_fn(n, 2, |i, j| if j == 0 { s[i] } else { 1.0 });
            let b = DVector::from_column_slice(xs);
            let sol = a
                .svd(true, true)
                .solve(&b, 1e-12)
                .map_err(|e| e.to_string())?;
            Curve::Linear {
                p: sol[0],
                q: sol[1],
                t0,
                scale,
            }
        };
        let xr =
            xs.iter().fold(f64::MIN, |m, x| m.max(*x)) - xs.iter().fold(f64::MAX, |m, x| m.min(*x));
        let lin_res = ts
            .iter()
            .zip(xs)
            .map(|(t, x)| (lin.eval(*t) - x).abs())
            .fold(0.0, f64::max);
        if lin_res <= 1e-6 * (1.0 + xr) {
            return Ok(lin);
        }
        let a = DMatrix::from_fn(n, 3, |i, j| match j {
            0 => s[i],
            1 => 1.0,
            _ => -xs[i],
        });
        let b = DVector::from_fn(n, |i, _| xs[i] * s[i]);
        let sol = a
            .svd(true, true)
            .solve(&b, 1e-14)
            .map_err(|e| e.to_string())?;
        let hyp = Curve::Hyperbolic {
            a: sol[0],
            b: sol[1],
            c: sol[2],
            t0,
            scale,
        };
        if !sol.iter().all(|v| v.is_finite()) {
            return Ok(lin);
        }
        // Nearly linear motion gives a huge c: the linear model is then as good.
        let hyp_res = ts
            .iter()
            .zip(xs)
            .map(|(t, x)| (hyp.eval(*t) - x).abs())
            .fold(0.0, f64::max);
        if sol[2].abs() > 1e6 || !hyp_res.is_finite() {
            return Ok(lin);
        }
        if let Some(p) = hyp.pole() {
            let margin = 0.5;
            if p >= span.0 - margin && p <= span.1 + margin {
                // Reject the free fit; search the best fit whose pole lies outside the span.
                let (lo, hi) = (
                    (span.0 - margin - t0) / scale,
                    (span.1 + margin - t0) / scale,
                );
                let mut best: Option<(f64, Curve)> = None;
                for i in 0..60 {
                    let d = 0.01 * 1.25f64.powi(i);
                    for pole_s in [hi + d, lo - d] {
                        let c = -pole_s;
                        // x·(s + c) = a·s + b is linear in (a, b) for a fixed c.
                        let (mut saa, mut sab, mut sbb, mut sax, mut sbx) =
                            (0.0, 0.0, 0.0, 0.0, 0.0);
                        for (si, xi) in s.iter().zip(xs) {
                            let (fa, fb) = (si / (si + c), 1.0 / (si + c));
                            saa += fa * fa;
                            sab += fa * fb;
                            sbb += fb * fb;
                            sax += fa * xi;
                            sbx += fb * xi;
                        }
                        let det = saa * sbb - sab * sab;
                        if det.abs() < 1e-300 {
                            continue;
                        }
                        let a = (sax * sbb - sbx * sab) / det;
                        let b = (sbx * saa - sax * sab) / det;
                        let cand = Curve::Hyperbolic { a, b, c, t0, scale };
                        let sse: f64 = ts
                            .iter()
                            .zip(xs)
                            .map(|(t, x)| (cand.eval(*t) - x).powi(2))
                            .sum();
                        if sse.is_finite() && best.as_ref().is_none_or(|(e, _)| sse < *e) {
                            best = Some((sse, cand));
                        }
                    }
                }
                let lin_sse: f64 = ts
                    .iter()
                    .zip(xs)
                    .map(|(t, x)| (lin.eval(*t) - x).powi(2))
                    .sum();
                let (sse, curve) = match best {
                    Some((e, c)) if e < lin_sse => (e, c),
                    _ => (lin_sse, lin),
                };
                let rms = (sse / n as f64).sqrt();
                if rms > 0.1 * xr + 2.0 {
                    return Err(format!(
                        "the fitted curve has a pole at frame {p:.2}, inside the vehicle's span {:.0}..{:.0}, and no pole-free fit comes close (rms {rms:.2})",
                        span.0, span.1
                    ));
                }
                return Ok(curve);
            }
        }
        Ok(hyp)
    }
}

/// Linear interpolation through `knots` (increasing t), constant outside them.
fn piecewise_eval(knots: &[(f64, f64)], t: f64) -> f64 {
    let (Some(first), Some(last)) = (knots.first(), knots.last()) else {
        return 0.0;
    };
    if t <= first.0 {
        return first.1;
    }
    if t >= last.0 {
        return last.1;
    }
    let i = knots
        .partition_point(|k| k.0 <= t)
        .clamp(1, knots.len() - 1);
    let ((ta, xa), (tb, xb)) = (knots[i - 1], knots[i]);
    if tb > ta {
        xa + (xb - xa) * (t - ta) / (tb - ta)
    } else {
        xb
    }
}

/// The four window edges as functions of time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowTrajectory {
    pub x0: Curve,
    pub y0: Curve,
    pub x1: Curve,
    pub y1: Curve,
}

impl WindowTrajectory {
    /// Fit each window edge over keyframes `(frame, window)`; `span` is the valid time range.
    /// Errors name the failing edge.
    pub fn fit(keys: &[(f64, Rect)], span: (f64, f64)) -> Result<Self, (String, String)> {
        let ts: Vec<f64> = keys.iter().map(|k| k.0).collect();
        let f = |name: &str, g: &dyn Fn(&Rect) -> f64| {
            let xs: Vec<f64> = keys.iter().map(|k| g(&k.1)).collect();
            Curve::fit(&ts, &xs, span).map_err(|e| (name.to_string(), e))
        };
        Ok(Self {
            x0: f("window.x0", &|r| r.x0)?,
            y0: f("window.y0", &|r| r.y0)?,
            x1: f("window.x1", &|r| r.x1)?,
            y1: f("window.y1", &|r| r.y1)?,
        })
    }

    /// The fallback that cannot fail: each edge piecewise linear through the
    /// keyframes `(frame, window)` (increasing frames), held constant outside them.
    pub fn through_keyframes(keys: &[(f64, Rect)]) -> Self {
        let edge = |g: &dyn Fn(&Rect) -> f64| Curve::Piecewise {
            knots: keys.iter().map(|k| (k.0, g(&k.1))).collect(),
        };
        Self {
            x0: edge(&|r| r.x0),
            y0: edge(&|r| r.y0),
            x1: edge(&|r| r.x1),
            y1: edge(&|r| r.y1),
        }
    }

    /// True when any edge is the piecewise fallback.
    pub fn is_fallback(&self) -> bool {
        [&self.x0, &self.y0, &self.x1, &self.y1]
            .iter()
            .any(|c| matches!(c, Curve::Piecewise { .. }))
    }

    /// The window at (fractional) frame `t`.
    pub fn at(&self, t: f64) -> Rect {
        Rect::new(
            self.x0.eval(t),
            self.y0.eval(t),
            self.x1.eval(t),
            self.y1.eval(t),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_samples_recover_known_a_b_c_exactly() {
        let truth = |t: f64| (3.0 * t + 500.0) / (t - 400.0);
        let ts = [10.0, 60.0, 150.0];
        let xs: Vec<f64> = ts.iter().map(|t| truth(*t)).collect();
        let c = Curve::fit(&ts, &xs, (0.0, 200.0)).unwrap();
        for t in [0.0, 37.5, 99.0, 200.0] {
            assert!(
                (c.eval(t) - truth(t)).abs() < 1e-7,
                "t={t}: {} vs {}",
                c.eval(t),
                truth(t)
            );
        }
        assert!((c.pole().unwrap() - 400.0).abs() < 1e-6);
        assert!((c.asymptote().unwrap() - 3.0).abs() < 1e-6);
    }

    #[test]
    fn more_samples_are_fitted_by_least_squares_through_noise() {
        let truth = |t: f64| (120.0 * t - 2000.0) / (t - 300.0);
        let ts: Vec<f64> = (0..12).map(|i| i as f64 * 20.0).collect();
        let xs: Vec<f64> = ts
            .iter()
            .enumerate()
            .map(|(i, t)| truth(*t) + if i % 2 == 0 { 0.05 } else { -0.05 })
            .collect();
        let c = Curve::fit(&ts, &xs, (0.0, 220.0)).unwrap();
        for t in [5.0, 110.0, 215.0] {
            assert!((c.eval(t) - truth(t)).abs() < 0.2);
        }
    }

    #[test]
    fn linear_motion_falls_back_to_a_line() {
        let c = Curve::fit(&[0.0, 1.0, 2.0, 3.0], &[5.0, 7.0, 9.0, 11.0], (0.0, 3.0)).unwrap();
        assert!(matches!(c, Curve::Linear { .. }));
        assert!((c.eval(10.0) - 25.0).abs() < 1e-9);
    }

    #[test]
    fn the_keyframe_fallback_passes_through_every_keyframe_and_never_collapses() {
        let keys = [
            (0.0, Rect::new(0.0, 0.0, 10.0, 8.0)),
            (10.0, Rect::new(30.0, 5.0, 32.5, 7.5)),
            (30.0, Rect::new(5.0, 2.0, 40.0, 30.0)),
        ];
        let tr = WindowTrajectory::through_keyframes(&keys);
        assert!(tr.is_fallback());
        for (t, r) in &keys {
            assert_eq!(tr.at(*t), *r);
        }
        let mid = tr.at(5.0);
        assert!((mid.x0 - 15.0).abs() < 1e-12 && (mid.x1 - 21.25).abs() < 1e-12);
        // Held outside the keyframes; at least as wide as the narrowest keyframe between.
        assert_eq!(tr.at(-7.0), keys[0].1);
        assert_eq!(tr.at(99.0), keys[2].1);
        for i in 0..=300 {
            let w = tr.at(i as f64 / 10.0);
            assert!(w.width() >= 2.5 - 1e-9 && w.height() >= 2.5 - 1e-9, "{w:?}");
        }
    }

    #[test]
    fn a_pole_inside_the_span_is_rejected() {
        let truth = |t: f64| (2.0 * t + 10.0) / (t - 50.0);
        let ts = [0.0, 20.0, 40.0];
        let xs: Vec<f64> = ts.iter().map(|t| truth(*t)).collect();
        // The free fit is exact but has its pole at 50: it must not be returned.
        match Curve::fit(&ts, &xs, (0.0, 100.0)) {
            Ok(c) => assert!(
                c.pole().is_none_or(|p| !(-0.5..=100.5).contains(&p)),
                "{c:?}"
            ),
            Err(e) => assert!(e.contains("pole")),
        }
        let c = Curve::fit(&ts, &xs, (0.0, 45.0)).unwrap();
        assert!((c.pole().unwrap() - 50.0).abs() < 1e-6);
        // Wild data with no pole-free explanation is an error.
        assert!(Curve::fit(&[0.0, 1.0, 2.0], &[0.0, 1000.0, -1000.0], (0.0, 2.0)).is_err());
    }
}
