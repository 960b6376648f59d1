//! The per-vehicle appearance model (thesis §2.3.1.4, eqs. 2.2–2.4): the
//! window trajectory, the PCA of concatenated mask vertices, sprite pixels and
//! shadow-map pixels at a common size, and PCA coefficients for every frame of
//! the vehicle's span (observed frames projected, the others extrapolated by
//! autoregression). The shadow map is grey (one plane). The vertex parts of
//! mean and basis are kept as f32; their pixel parts are quantised (the mean
//! to 8 bits over its range; basis component `i` to i8 with a step chosen so
//! that every component adds the same small error, i.e. coarser for weaker
//! components), delta-coded along rows and deflate-compressed; coefficients
//! are rounded to half floats. This is what [`VehicleModel::model_bytes`] counts.

use half::f16;
use serde::{Deserialize, Serialize};

use crate::TrafficError;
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
    /// Vector dimensionality D = 2·n_vertices + 4·W·H (RGB sprite and grey shadow map).
    pub dim: usize,
    /// Eigenvalues of the kept components (descending).
    pub eigenvalues: Vec<f64>,
    /// Vertex part of the mean μ (2·n_vertices values).
    pub mean_vertices: Vec<f32>,
    /// Vertex parts of the k basis vectors, component-major (`k·2·n_vertices`).
    pub basis_vertices: Vec<f32>,
    /// Pixel part of the mean = `mean_lo + mean_step·q` with 8-bit `q`.
    pub mean_lo: f32,
    pub mean_step: f32,
    /// Pixel part of basis vector `i` = `basis_steps[i]·q` with i8 `q`.
    pub basis_steps: Vec<f32>,
    /// The quantised pixel parts (mean as u8, then each component as i8; every plane row
    /// delta-coded), deflate-compressed.
    pub pixels_z: Vec<u8>,
    /// Coefficients per span frame, frame-major (`frames·k`), rounded to half floats.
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
    /// Bytes of the compact model as stored (vertex parts, quantisation steps, compressed
    /// pixel parts, half-float coefficients, per-frame tables).
    pub fn model_bytes(&self) -> u64 {
        (4 * (self.mean_vertices.len() + self.basis_vertices.len() + self.basis_steps.len() + 2)
            + self.pixels_z.len()
            + 2 * self.coeffs.len()
            + 4 * (self.front_row.len() + self.mask_width.len())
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
    /// Decode the quantised arrays into a model ready for reconstruction.
    pub fn decode(&self) -> Result<DecodedModel<'_>, TrafficError> {
        let bad = |m: String| TrafficError::CorruptScene(format!("vehicle {}: {m}", self.id));
        let nv2 = 2 * self.n_vertices;
        let k = self.k();
        let npix = self.dim.saturating_sub(nv2);
        if self.mean_vertices.len() != nv2
            || self.basis_vertices.len() != k * nv2
            || self.basis_steps.len() != k
            || npix != 4 * self.sprite_width * self.sprite_height
        {
            return Err(bad("model array sizes do not match its header".into()));
        }
        let mut q = miniz_oxide::inflate::decompress_to_vec(&self.pixels_z)
            .map_err(|e| bad(format!("pixel data: {e:?}")))?;
        if q.len() != (k + 1) * npix {
            return Err(bad(format!(
                "pixel data has {} bytes, expected {}",
                q.len(),
                (k + 1) * npix
            )));
        }
        undelta_rows(&mut q, self.sprite_width);
        let mut mean = self.mean_vertices.clone();
        mean.extend(
            q[..npix]
                .iter()
                .map(|v| self.mean_lo + self.mean_step * *v as f32),
        );
        let basis = (0..k)
            .map(|i| {
                let mut u = self.basis_vertices[i * nv2..(i + 1) * nv2].to_vec();
                let step = self.basis_steps[i];
                u.extend(
                    q[(i + 1) * npix..(i + 2) * npix]
                        .iter()
                        .map(|v| step * (*v as i8) as f32),
                );
                u
            })
            .collect();
        Ok(DecodedModel {
            model: self,
            mean,
            basis,
        })
    }
}

/// The stored form of a PCA's mean and basis (see the module docs).
pub struct Quantised {
    pub mean_vertices: Vec<f32>,
    pub basis_vertices: Vec<f32>,
    pub mean_lo: f32,
    pub mean_step: f32,
    pub basis_steps: Vec<f32>,
    pub pixels_z: Vec<u8>,
}

/// Quantise mean and basis whose first `nv2` entries are vertex coordinates and whose
/// pixel planes are `width` wide. `coeff_rms[i]` is the RMS coefficient of component `i`;
/// its pixel step is chosen so that it adds an RMS error of about `error / √k` (0..1
/// scale), with at most 127 steps either way.
pub fn quantise(
    mean: &[f32],
    basis: &[Vec<f32>],
    nv2: usize,
    width: usize,
    coeff_rms: &[f64],
    error: f64,
) -> Quantised {
    let k = basis.len();
    let nv2 = nv2.min(mean.len());
    let mp = &mean[nv2..];
    let lo = mp.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = mp.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let (lo, step) = if lo.is_finite() && hi > lo {
        (lo, (hi - lo) / 255.0)
    } else {
        (if lo.is_finite() { lo } else { 0.0 }, 1.0)
    };
    let mut q: Vec<u8> = mp
        .iter()
        .map(|v| ((v - lo) / step).round().clamp(0.0, 255.0) as u8)
        .collect();
    // Uniform quantisation with step s adds an RMS error s/√12 per entry, times the coefficient.
    let per = error / (k.max(1) as f64).sqrt() * 12f64.sqrt();
    let mut steps = Vec::with_capacity(k);
    let mut bv = Vec::with_capacity(k * nv2);
    for (u, rms) in basis.iter().zip(coeff_rms) {
        let up = &u[nv2..];
        let amax = up.iter().fold(0f32, |a, v| a.max(v.abs()));
        let s = ((per / rms.max(1e-12)) as f32).max(amax / 127.0).max(1e-12);
        q.extend(
            up.iter()
                .map(|v| ((v / s).round().clamp(-127.0, 127.0) as i8) as u8),
        );
        steps.push(s);
        bv.extend_from_slice(&u[..nv2]);
    }
    delta_rows(&mut q, width);
    Quantised {
        mean_vertices: mean[..nv2].to_vec(),
        basis_vertices: bv,
        mean_lo: lo,
        mean_step: step,
        basis_steps: steps,
        pixels_z: miniz_oxide::deflate::compress_to_vec(&q, 9),
    }
}

/// Replace every row of `width` bytes by its first byte and successive differences (mod 256):
/// smooth planes turn into runs of small values that deflate well.
fn delta_rows(q: &mut [u8], width: usize) {
    for row in q.chunks_mut(width.max(1)) {
        for i in (1..row.len()).rev() {
            row[i] = row[i].wrapping_sub(row[i - 1]);
        }
    }
}

fn undelta_rows(q: &mut [u8], width: usize) {
    for row in q.chunks_mut(width.max(1)) {
        for i in 1..row.len() {
            row[i] = row[i].wrapping_add(row[i - 1]);
        }
    }
}

/// Round values to half-float precision (the stored precision of coefficients).
pub fn round_f16(v: &mut [f32]) {
    for x in v {
        *x = f16::from_f32(*x).to_f32();
    }
}

/// f32 values as f16 bits.
pub fn to_f16_bits(v: &[f32]) -> Vec<u16> {
    v.iter().map(|x| f16::from_f32(*x).to_bits()).collect()
}

/// f16 bits as f32 values.
pub fn from_f16_bits(v: &[u16]) -> Vec<f32> {
    v.iter().map(|b| f16::from_bits(*b).to_f32()).collect()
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
    let grey = plane(off + 3 * wh, 0.0, crate::extract::SHADOW_MAX);
    let shadow = [grey.clone(), grey.clone(), grey];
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
    let mut y = Vec::with_capacity(2 * window_poly.len() + 4 * w * h);
    for p in window_poly {
        // Window-relative (0..1) → sprite pixel coordinates → relative to the centre.
        let sx = p[0] * w as f64 - 0.5;
        let sy = p[1] * h as f64 - 0.5;
        y.push(((sx - c[0]) as f32) * vertex_scale);
        y.push(((sy - c[1]) as f32) * vertex_scale);
    }
    // The shadow map is grey: its three planes are equal, one is stored.
    for p in sprite.iter().chain(shadow.iter().take(1)) {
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
