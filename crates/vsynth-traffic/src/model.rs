//! The per-vehicle appearance model (thesis §2.3.1.4, eqs. 2.2–2.4): the
//! window trajectory, the PCA of concatenated mask vertices, sprite pixels and
//! shadow-map pixels at a common size, and PCA coefficients for every frame of
//! the vehicle's span (observed frames projected, the others extrapolated by
//! autoregression). Mean and basis are stored as IEEE half floats.

use half::f16;
use serde::{Deserialize, Serialize};
use vsynth_core::geometry::Point;
use vsynth_core::imgproc::Plane;

use crate::annotation::{Keyframe, Rect};
use crate::extract::{Rgb3, WindowMap};
use crate::masks::soft_mask;
use crate::trajectory::WindowTrajectory;

/// A vehicle's compact appearance model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleModel {
    /// User id, or `#index`.
    pub id: String,
    /// Lane index (0 = leftmost in the image at the bottom row).
    pub lane: usize,
    /// Model time span in source frames: `first_frame..=last_frame`.
    pub first_frame: i64,
    pub last_frame: i64,
    pub trajectory: WindowTrajectory,
    /// Common sprite size.
    pub sprite_width: usize,
    pub sprite_height: usize,
    /// Mask polygon vertex count.
    pub n_vertices: usize,
    /// Vertices enter the PCA vector as sprite pixels relative to the centre times this.
    pub vertex_scale: f32,
    /// Gaussian σ (sprite pixels) that softens the rasterised mask.
    pub mask_softness: f32,
    /// Vector dimensionality D = 2·n_vertices + 6·W·H.
    pub dim: usize,
    /// Eigenvalues of the kept components (descending).
    pub eigenvalues: Vec<f64>,
    /// Mean vector μ as f16 bits.
    pub mean_f16: Vec<u16>,
    /// k basis vectors as f16 bits, component-major (`k·dim`).
    pub basis_f16: Vec<u16>,
    /// Coefficients per span frame, frame-major (`frames·k`).
    pub coeffs: Vec<f32>,
    /// Whether each span frame was observed (used in the PCA) or extrapolated.
    pub observed: Vec<bool>,
    /// Image row of the lowest mask point per span frame (the vehicle's front on the road).
    pub front_row: Vec<f32>,
    /// Mask width in pixels per span frame.
    pub mask_width: Vec<f32>,
    /// The user keyframes the model was built from.
    pub keyframes: Vec<Keyframe>,
    /// PSNR (dB) of reconstructed vs input windows over the observed frames.
    pub recon_psnr_db: f64,
    /// Bytes of the raw RGB8 windows over the span (for the compression ratio).
    pub raw_window_bytes: u64,
}

/// The reconstructed appearance at one model time.
pub struct Appearance {
    /// Window in image coordinates.
    pub window: Rect,
    /// Mask polygon in sprite pixel coordinates.
    pub polygon: Vec<Point>,
    pub mask: Plane,
    pub sprite: Rgb3,
    pub shadow: Rgb3,
}

impl VehicleModel {
    pub fn k(&self) -> usize {
        self.eigenvalues.len()
    }
    pub fn frames(&self) -> usize {
        (self.last_frame - self.first_frame + 1).max(0) as usize
    }
    /// Bytes of the compact model (mean, basis, coefficients, per-frame tables).
    pub fn model_bytes(&self) -> u64 {
        (2 * (self.mean_f16.len() + self.basis_f16.len())
            + 4 * (self.coeffs.len() + self.front_row.len() + self.mask_width.len())
            + self.observed.len()) as u64
    }
    /// Coefficients at fractional model time `t` (frames), interpolated linearly between
    /// neighbouring frames (eq. 2.4 generalised) and clamped to the span.
    pub fn coeffs_at(&self, t: f64) -> Vec<f32> {
        let k = self.k();
        let n = self.frames();
        if n == 0 || k == 0 {
            return vec![0.0; k];
        }
        let s = (t - self.first_frame as f64).clamp(0.0, (n - 1) as f64);
        let i0 = s.floor() as usize;
        let i1 = (i0 + 1).min(n - 1);
        let f = (s - i0 as f64) as f32;
        (0..k)
            .map(|i| self.coeffs[i0 * k + i] * (1.0 - f) + self.coeffs[i1 * k + i] * f)
            .collect()
    }
    /// Per-frame table value interpolated at fractional model time.
    pub fn table_at(table: &[f32], first: i64, t: f64) -> f64 {
        if table.is_empty() {
            return 0.0;
        }
        let s = (t - first as f64).clamp(0.0, (table.len() - 1) as f64);
        let i0 = s.floor() as usize;
        let i1 = (i0 + 1).min(table.len() - 1);
        let f = s - i0 as f64;
        table[i0] as f64 * (1.0 - f) + table[i1] as f64 * f
    }
    /// Image row of the vehicle's front at model time `t`.
    pub fn front_row_at(&self, t: f64) -> f64 {
        Self::table_at(&self.front_row, self.first_frame, t)
    }
    /// Decode the f16 arrays into a model ready for reconstruction.
    pub fn decode(&self) -> DecodedModel<'_> {
        let dim = self.dim;
        let mean = self
            .mean_f16
            .iter()
            .map(|b| f16::from_bits(*b).to_f32())
            .collect();
        let basis = (0..self.k())
            .map(|i| {
                self.basis_f16[i * dim..(i + 1) * dim]
                    .iter()
                    .map(|b| f16::from_bits(*b).to_f32())
                    .collect()
            })
            .collect();
        DecodedModel {
            model: self,
            mean,
            basis,
        }
    }
}

/// Encode f32 values as f16 bits.
pub fn to_f16_bits(v: &[f32]) -> Vec<u16> {
    v.iter().map(|x| f16::from_f32(*x).to_bits()).collect()
}

/// A model with its mean and basis in f32.
pub struct DecodedModel<'a> {
    pub model: &'a VehicleModel,
    pub mean: Vec<f32>,
    pub basis: Vec<Vec<f32>>,
}

impl DecodedModel<'_> {
    /// The appearance vector at model time `t` (eq. 2.3 with interpolated coefficients).
    pub fn vector_at(&self, t: f64) -> Vec<f32> {
        let x = self.model.coeffs_at(t);
        crate::pca::reconstruct(&self.mean, &self.basis, &x)
    }

    /// Reconstructed appearance at model time `t`.
    pub fn appearance_at(&self, t: f64) -> Appearance {
        let y = self.vector_at(t);
        split_vector(self.model, &y, self.model.trajectory.at(t))
    }
}

/// Split an appearance vector into polygon, soft mask, sprite and shadow.
pub fn split_vector(m: &VehicleModel, y: &[f32], window: Rect) -> Appearance {
    let (w, h) = (m.sprite_width, m.sprite_height);
    let c = [(w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0];
    let nv = m.n_vertices;
    let polygon: Vec<Point> = (0..nv)
        .map(|i| {
            [
                c[0] + (y[2 * i] / m.vertex_scale) as f64,
                c[1] + (y[2 * i + 1] / m.vertex_scale) as f64,
            ]
        })
        .collect();
    let mask = soft_mask(&polygon, w, h, m.mask_softness);
    let off = 2 * nv;
    let wh = w * h;
    let plane = |o: usize, lo: f32, hi: f32| Plane {
        width: w,
        height: h,
        data: y[o..o + wh].iter().map(|v| v.clamp(lo, hi)).collect(),
    };
    let sprite = [
        plane(off, 0.0, 1.0),
        plane(off + wh, 0.0, 1.0),
        plane(off + 2 * wh, 0.0, 1.0),
    ];
    let so = off + 3 * wh;
    let sm = crate::extract::SHADOW_MAX;
    let shadow = [
        plane(so, 0.0, sm),
        plane(so + wh, 0.0, sm),
        plane(so + 2 * wh, 0.0, sm),
    ];
    Appearance {
        window,
        polygon,
        mask,
        sprite,
        shadow,
    }
}

/// Build an appearance vector from a window-relative polygon and sprite/shadow planes.
pub fn build_vector(
    window_poly: &[Point],
    map: &WindowMap,
    vertex_scale: f32,
    sprite: &Rgb3,
    shadow: &Rgb3,
) -> Vec<f32> {
    let (w, h) = (map.w, map.h);
    let c = [(w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0];
    let mut y = Vec::with_capacity(2 * window_poly.len() + 6 * w * h);
    for p in window_poly {
        // Window-relative (0..1) → sprite pixel coordinates → relative to the centre.
        let sx = p[0] * w as f64 - 0.5;
        let sy = p[1] * h as f64 - 0.5;
        y.push(((sx - c[0]) as f32) * vertex_scale);
        y.push(((sy - c[1]) as f32) * vertex_scale);
    }
    for p in sprite.iter().chain(shadow.iter()) {
        y.extend_from_slice(&p.data);
    }
    y
}

/// Window-relative polygon → sprite pixel coordinates.
pub fn window_poly_to_sprite(poly: &[Point], w: usize, h: usize) -> Vec<Point> {
    poly.iter()
        .map(|p| [p[0] * w as f64 - 0.5, p[1] * h as f64 - 0.5])
        .collect()
}
