//! The analysed scene: background, occlusion map, road geometry and the
//! vehicle models, with a compact binary format for persistence and preview
//! images (mean appearance, reconstructed sprite at any model time).
//!
//! Binary layout ([`Scene::to_bytes`]): `b"VSTRAF01"`, a little-endian `u64`
//! header length, the JSON header (the scene with its large arrays emptied),
//! then per vehicle the compressed pixel data of mean and basis and the
//! coefficients as little-endian f16 (each section preceded by its u64 length).

use image::{GrayImage, ImageBuffer, ImageFormat, Pixel, PixelWithColorType, Rgba, RgbaImage};
use serde::{Deserialize, Serialize};
use vsynth_core::Frame;

use crate::model::VehicleModel;
use crate::occlusion::OcclusionMap;
use crate::TrafficError;

const MAGIC: &[u8; 8] = b"VSTRAF02";

/// Road geometry used to measure gaps for car following: a flat road seen by a
/// pinhole camera; a road point at image row `y` is `focal_px·camera_height_m/(y − horizon_y)` metres away.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Road {
    pub horizon_y: f64,
    pub focal_px: f64,
    pub camera_height_m: f64,
    pub lanes: usize,
}

impl Road {
    /// Distance (m) of the road point seen at image row `y`.
    pub fn distance_at_row(&self, y: f64) -> f64 {
        self.focal_px * self.camera_height_m / (y - self.horizon_y).max(0.5)
    }
}

/// Summary numbers of an analysis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct SceneStats {
    pub raw_window_bytes: u64,
    pub model_bytes: u64,
    /// Model bytes over raw RGB8 window bytes (the fraction of the input vehicle data stored).
    pub compression_ratio: f64,
    pub analyze_seconds: f64,
    /// Mean of the per-vehicle reconstruction PSNRs.
    pub mean_recon_psnr_db: f64,
}

/// Everything synthesis needs, serialisable with serde and [`Scene::to_bytes`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    pub frame_count: u64,
    /// The background as PNG.
    pub background_png: Vec<u8>,
    /// The occlusion map as PNG (white = fluctuating).
    pub occlusion_png: Vec<u8>,
    pub road: Road,
    pub vehicles: Vec<VehicleModel>,
    pub stats: SceneStats,
}

/// PNG bytes of an 8-bit image (`vsynth_core::png::encode`); a failure
/// names `field`.
fn png<P>(img: &ImageBuffer<P, Vec<u8>>, field: &str) -> Result<Vec<u8>, TrafficError>
where
    P: Pixel<Subpixel = u8> + PixelWithColorType,
{
    vsynth_core::png::encode(img).map_err(|e| TrafficError::invalid(field, "an encodable image", e))
}

impl Scene {
    pub(crate) fn encode_images(
        background: &Frame,
        occ: &OcclusionMap,
    ) -> Result<(Vec<u8>, Vec<u8>), TrafficError> {
        Ok((
            png(background, "background")?,
            png(&occ.to_image(), "occlusion_map")?,
        ))
    }

    /// The decoded background.
    pub fn background(&self) -> Result<Frame, TrafficError> {
        let img = image::load_from_memory_with_format(&self.background_png, ImageFormat::Png)
            .map_err(|e| TrafficError::CorruptScene(format!("background: {e}")))?;
        Ok(img.to_rgb8())
    }

    /// The decoded occlusion map.
    pub fn occlusion_map(&self) -> Result<OcclusionMap, TrafficError> {
        let img = image::load_from_memory_with_format(&self.occlusion_png, ImageFormat::Png)
            .map_err(|e| TrafficError::CorruptScene(format!("occlusion map: {e}")))?;
        Ok(OcclusionMap::from_image(&img.to_luma8()))
    }

    /// Replace the occlusion map with a user-edited one (same size; ≥128 = fluctuating).
    pub fn set_occlusion_map(&mut self, img: &GrayImage) -> Result<(), TrafficError> {
        if img.dimensions() != (self.width, self.height) {
            return Err(TrafficError::invalid(
                "occlusion_map",
                format!("{}x{}", self.width, self.height),
                format!("{}x{}", img.width(), img.height()),
            ));
        }
        self.occlusion_png = png(&OcclusionMap::from_image(img).to_image(), "occlusion_map")?;
        Ok(())
    }

    /// Find a vehicle by id or by `#index` / decimal index.
    pub fn vehicle_index(&self, name: &str) -> Option<usize> {
        if let Some(i) = self.vehicles.iter().position(|v| v.id == name) {
            return Some(i);
        }
        name.trim_start_matches('#')
            .parse::<usize>()
            .ok()
            .filter(|i| *i < self.vehicles.len())
    }

    fn vehicle(&self, i: usize) -> Result<&VehicleModel, TrafficError> {
        self.vehicles.get(i).ok_or_else(|| {
            TrafficError::invalid(
                "vehicle",
                format!("an index below {}", self.vehicles.len()),
                i,
            )
        })
    }

    /// RGBA PNG of the mean appearance μ of vehicle `i` (alpha = soft mask).
    pub fn mean_appearance_png(&self, i: usize) -> Result<Vec<u8>, TrafficError> {
        let m = self.vehicle(i)?;
        let d = m.decode()?;
        let mid = (m.first_frame + m.last_frame) as f64 / 2.0;
        let app = crate::model::split_vector(m, &d.mean, m.trajectory.at(mid));
        png(&appearance_rgba(&app), "preview")
    }

    /// RGBA PNG of vehicle `i` reconstructed at model time `t` (source frame, fractional).
    pub fn sprite_png_at(&self, i: usize, t: f64) -> Result<Vec<u8>, TrafficError> {
        let m = self.vehicle(i)?;
        if !t.is_finite() {
            return Err(TrafficError::invalid_vehicle(
                &m.id,
                "t",
                "a finite model time",
                t,
            ));
        }
        let app = m.decode()?.appearance_at(t);
        png(&appearance_rgba(&app), "preview")
    }

    /// Compact binary encoding (see module docs).
    pub fn to_bytes(&self) -> Result<Vec<u8>, TrafficError> {
        let mut header = self.clone();
        let mut sections: Vec<Vec<u8>> = Vec::new();
        for v in &mut header.vehicles {
            sections.push(std::mem::take(&mut v.pixels_z));
            let coeffs = crate::model::to_f16_bits(&std::mem::take(&mut v.coeffs));
            sections.push(coeffs.iter().flat_map(|b| b.to_le_bytes()).collect());
        }
        let json =
            serde_json::to_vec(&header).map_err(|e| TrafficError::CorruptScene(e.to_string()))?;
        let mut out = Vec::with_capacity(
            16 + json.len() + sections.iter().map(|s| s.len() + 8).sum::<usize>(),
        );
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(json.len() as u64).to_le_bytes());
        out.extend_from_slice(&json);
        for s in sections {
            out.extend_from_slice(&(s.len() as u64).to_le_bytes());
            out.extend_from_slice(&s);
        }
        Ok(out)
    }

    /// Decode [`Scene::to_bytes`] output.
    pub fn from_bytes(bytes: &[u8]) -> Result<Scene, TrafficError> {
        let bad = |m: &str| TrafficError::CorruptScene(m.to_string());
        if bytes.len() < 16 || &bytes[..8] != MAGIC {
            return Err(bad(
                "missing VSTRAF02 header (older scenes must be analysed again)",
            ));
        }
        let mut pos = 8usize;
        let mut take = |n: usize| -> Result<&[u8], TrafficError> {
            let end = pos
                .checked_add(n)
                .filter(|e| *e <= bytes.len())
                .ok_or_else(|| bad("truncated"))?;
            let s = &bytes[pos..end];
            pos = end;
            Ok(s)
        };
        let len_of = |s: &[u8]| -> usize {
            let mut b = [0u8; 8];
            b.copy_from_slice(s);
            u64::from_le_bytes(b) as usize
        };
        let jl = len_of(take(8)?);
        let mut scene: Scene =
            serde_json::from_slice(take(jl)?).map_err(|e| bad(&e.to_string()))?;
        for v in &mut scene.vehicles {
            let n = len_of(take(8)?);
            v.pixels_z = take(n)?.to_vec();
            let n = len_of(take(8)?);
            let bits: Vec<u16> = take(n)?
                .chunks_exact(2)
                .map(|c| u16::from_le_bytes([c[0], c[1]]))
                .collect();
            v.coeffs = crate::model::from_f16_bits(&bits);
            if v.mean_vertices.len() != 2 * v.n_vertices
                || v.basis_vertices.len() != 2 * v.n_vertices * v.k()
                || v.basis_steps.len() != v.k()
                || v.coeffs.len() != v.k() * v.frames()
            {
                return Err(bad(&format!(
                    "vehicle {}: array sizes do not match the header",
                    v.id
                )));
            }
        }
        Ok(scene)
    }
}

fn appearance_rgba(app: &crate::model::Appearance) -> RgbaImage {
    let (w, h) = (app.mask.width, app.mask.height);
    RgbaImage::from_fn(w as u32, h as u32, |x, y| {
        let i = y as usize * w + x as usize;
        let q = |c: usize| (app.sprite[c].data[i] * 255.0).round().clamp(0.0, 255.0) as u8;
        Rgba([
            q(0),
            q(1),
            q(2),
            (app.mask.data[i] * 255.0).round().clamp(0.0, 255.0) as u8,
        ])
    })
}
