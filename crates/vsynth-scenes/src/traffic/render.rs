//! Rendering the traffic scene: the background radiance (sky, road, verges,
//! occluders), vehicles and their shadows composited far to near over the box
//! they touch, the point-spread, sensor noise, and the exact per-vehicle
//! truth (silhouette, visible box and fraction, instance mask).

use image::Rgb;
use rayon::prelude::*;
use vsynth_core::geometry::{point_in_polygon, polygon_area, polygon_bounds, Point};
use vsynth_core::Frame;

use super::config::{Occluder, PlacedVehicle, TrafficSceneConfig, VehicleTruth};
use super::geometry::{bounds_union, clip_box, far_from_boundary, Faces};
use super::sensor::{convolve, psf_taps, sample_pattern, unit, value_noise};

/// The rendered road and its projection.
pub struct TrafficScene {
    pub config: TrafficSceneConfig,
    /// The background as the scene radiance (before the point-spread).
    sharp: Vec<[f64; 3]>,
    /// `sharp` through the point-spread, quantised.
    background: Frame,
    occluder: Vec<bool>,
    /// Sub-pixel sample offsets from the pixel centre.
    samples: Vec<(f64, f64)>,
    /// Normalised point-spread taps `-r..=r`.
    psf: Vec<f64>,
}

impl TrafficScene {
    pub fn new(config: TrafficSceneConfig) -> Self {
        let (w, h) = (config.width.max(1), config.height.max(1));
        let mut s = Self {
            sharp: vec![[0.0; 3]; (w * h) as usize],
            background: Frame::new(w, h),
            occluder: vec![false; (w * h) as usize],
            samples: sample_pattern(config.supersampling),
            psf: psf_taps(config.psf_sigma_px),
            config,
        };
        s.paint_background();
        let blurred = convolve(&s.sharp, w as usize, h as usize, &s.psf);
        for (p, q) in s.background.pixels_mut().zip(&blurred) {
            *p = Rgb(q.map(|v| v.round().clamp(0.0, 255.0) as u8));
        }
        s
    }

    /// The clean background (no vehicles, no noise, occluders included), as the sensor sees it.
    pub fn background(&self) -> &Frame {
        &self.background
    }

    /// True for pixels covered by a static occluder.
    pub fn occluder_mask(&self) -> &[bool] {
        &self.occluder
    }

    /// Paint the background radiance into `sharp`: sky, road and verges integrated over each
    /// pixel with the sample pattern, then the occluders (whole pixels, flagged in `occluder`).
    fn paint_background(&mut self) {
        let c = self.config.clone();
        let (w, h) = (c.width as usize, c.height as usize);
        let hor = self.horizon_px();
        let road_w = c.lanes as f64 * c.lane_width_m;
        let mut sharp = std::mem::take(&mut self.sharp);
        let colour = |xf: f64, yf: f64| -> [f64; 3] {
            if yf <= hor + 0.5 {
                let t = yf / hor.max(1.0);
                [150.0 + 40.0 * t, 180.0 + 30.0 * t, 220.0]
            } else {
                let z = self.ground_z_at_row(yf);
                let u = c.camera_lateral_m + (xf - self.cx()) * z / c.focal_px;
                let n = value_noise(c.seed ^ 0xA5, u * 2.0, z * 0.5);
                if u < -0.3 || u > road_w + 0.3 {
                    let g = 0.75 + 0.35 * value_noise(c.seed ^ 0x17, u * 0.7, z * 0.3);
                    [70.0 * g, 120.0 * g, 55.0 * g]
                } else {
                    let mut v = 95.0 + 25.0 * n;
                    // Edge lines and dashed lane markings.
                    let edge = u.abs() < 0.12 || (u - road_w).abs() < 0.12;
                    let mut lane_mark = false;
                    for k in 1..c.lanes {
                        if (u - k as f64 * c.lane_width_m).abs() < 0.08
                            && (z / 3.0).rem_euclid(3.0) < 1.2
                        {
                            lane_mark = true;
                        }
                    }
                    if edge || lane_mark {
                        v = 210.0;
                    }
                    [v, v, (v * 1.02).min(255.0)]
                }
            }
        };
        let ns = self.samples.len() as f64;
        sharp.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let mut acc = [0.0; 3];
                for &(sx, sy) in &self.samples {
                    let col = colour(x as f64 + sx, y as f64 + sy);
                    for k in 0..3 {
                        acc[k] += col[k];
                    }
                }
                *out = acc.map(|a| a / ns);
            }
        });
        for occ in &c.occluders {
            for y in 0..h {
                for x in 0..w {
                    let (xf, yf) = (x as f64 + 0.5, y as f64 + 0.5);
                    let (inside, shade) = match *occ {
                        Occluder::Bridge { y0, y1 } => {
                            let (a, b) = (y0 * h as f64, y1 * h as f64);
                            let inside = yf >= a && yf < b;
                            let rel = (yf - a) / (b - a).max(1.0);
                            (inside, if rel < 0.15 { 0.8 } else { 1.0 } - 0.15 * rel)
                        }
                        Occluder::LampPost { x: px, width, top } => {
                            let cxp = px * w as f64;
                            let inside = (xf - cxp).abs() < width / 2.0 && yf >= top * h as f64;
                            (inside, 0.7 + 0.3 * ((xf - cxp) / width + 0.5))
                        }
                    };
                    if inside {
                        let n = value_noise(c.seed ^ 0x33, xf * 0.4, yf * 0.4);
                        let v = (120.0 + 40.0 * n) * shade;
                        self.occluder[y * w + x] = true;
                        sharp[y * w + x] = [v, v * 0.97, v * 0.92];
                    }
                }
            }
        }
        self.sharp = sharp;
    }

    /// Colour of the vehicle surface seen at image point (x, y), or None when outside.
    fn vehicle_color(&self, v: &PlacedVehicle, faces: &Faces, x: f64, y: f64) -> Option<[f64; 3]> {
        let c = &self.config;
        let k = &v.kind;
        let base = [k.color[0] as f64, k.color[1] as f64, k.color[2] as f64];
        let glass = [40.0, 48.0, 60.0];
        let tall = k.height_m > 2.0;
        let u0 = self.lane_u(v.lane) - k.width_m / 2.0;
        let lerp = |a: [f64; 3], s: f64| [a[0] * s, a[1] * s, a[2] * s];
        if point_in_polygon(&faces.front, x, y) {
            let z = v.z_m;
            let u = c.camera_lateral_m + (x - self.cx()) * z / c.focal_px;
            let hh = c.camera_height_m - (y - self.horizon_px()) * z / c.focal_px;
            let a = ((u - u0) / k.width_m).clamp(0.0, 1.0);
            let b = (hh / k.height_m).clamp(0.0, 1.0);
            let col = if b < 0.14 {
                [30.0, 30.0, 32.0]
            } else if (0.24..0.36).contains(&b)
                && !(0.22..=0.78).contains(&a)
                && (0.06..0.94).contains(&a)
            {
                [245.0, 240.0, 215.0]
            } else if (0.2..0.4).contains(&b) && (0.4..0.6).contains(&a) {
                [60.0, 60.0, 62.0]
            } else if b > if tall { 0.72 } else { 0.6 } && (0.07..0.93).contains(&a) {
                lerp(glass, 1.0 + 0.3 * (1.0 - a))
            } else {
                lerp(base, 0.85 + 0.1 * b)
            };
            return Some(col);
        }
        if point_in_polygon(&faces.roof, x, y) {
            let z =
                c.focal_px * (c.camera_height_m - k.height_m) / (y - self.horizon_px()).max(1e-6);
            let u = c.camera_lateral_m + (x - self.cx()) * z / c.focal_px;
            let a = ((u - u0) / k.width_m).clamp(0.0, 1.0);
            let l = ((z - v.z_m) / k.length_m).clamp(0.0, 1.0);
            let stripe = k.style.is_multiple_of(3) && (0.42..0.58).contains(&a);
            let col = if !tall && (l < 0.12 || (0.78..0.9).contains(&l)) {
                lerp(glass, 1.1)
            } else if stripe {
                [235.0, 235.0, 235.0]
            } else {
                lerp(base, 1.0 + 0.08 * (l - 0.5))
            };
            return Some(col);
        }
        for side in &faces.sides {
            if point_in_polygon(side, x, y) {
                return Some(lerp(base, 0.62));
            }
        }
        if point_in_polygon(&faces.hull, x, y) {
            return Some(lerp(base, 0.7));
        }
        None
    }

    /// Render one frame with `vehicles` (any order; drawn far to near). `frame_index`
    /// seeds the sensor noise; `noise = false` gives the noise-free image.
    pub fn render(
        &self,
        vehicles: &[PlacedVehicle],
        frame_index: u64,
        noise: bool,
    ) -> (Frame, Vec<VehicleTruth>) {
        let c = &self.config;
        let (w, h) = (c.width as usize, c.height as usize);
        let mut img: Vec<[f64; 3]> = self
            .background
            .pixels()
            .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
            .collect();
        let mut label = vec![u32::MAX; w * h];
        // Only the box the vehicles touch differs from the (blurred) background.
        let (region, pixels, labels, truths) = self.draw(vehicles);
        if let Some([x0, y0, x1, y1]) = region {
            let rw = x1 - x0;
            for y in y0..y1 {
                let (o, r) = (y * w + x0, (y - y0) * rw);
                img[o..o + rw].copy_from_slice(&pixels[r..r + rw]);
                label[o..o + rw].copy_from_slice(&labels[r..r + rw]);
            }
        }
        let mut per: Vec<Vec<u32>> = vec![Vec::new(); vehicles.len()];
        for (i, l) in label.iter().enumerate() {
            if *l != u32::MAX {
                per[*l as usize].push(i as u32);
            }
        }
        let mut out = Frame::new(c.width, c.height);
        for (i, p) in out.pixels_mut().enumerate() {
            let q = img[i];
            for k in 0..3 {
                let n = if noise && c.noise_sigma > 0.0 {
                    let key = c.seed
                        ^ (frame_index.wrapping_mul(0x1000_0000_01B3))
                        ^ ((i * 3 + k) as u64).wrapping_mul(0x9E37_79B9);
                    let u1 = unit(key).max(1e-12);
                    let u2 = unit(key ^ 0x5555_AAAA);
                    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos() * c.noise_sigma
                } else {
                    0.0
                };
                p[k] = (q[k] + n).round().clamp(0.0, 255.0) as u8;
            }
        }
        let mut result: Vec<VehicleTruth> = truths
            .into_iter()
            .map(|(vi, hull)| {
                let px = std::mem::take(&mut per[vi]);
                let area = polygon_area(&hull).max(1e-9);
                let visible_box = if px.is_empty() {
                    None
                } else {
                    let mut bb = [u32::MAX, u32::MAX, 0, 0];
                    for &i in &px {
                        let (x, y) = (i % c.width, i / c.width);
                        bb[0] = bb[0].min(x);
                        bb[1] = bb[1].min(y);
                        bb[2] = bb[2].max(x);
                        bb[3] = bb[3].max(y);
                    }
                    Some(bb)
                };
                VehicleTruth {
                    id: vehicles[vi].id,
                    visible_fraction: (px.len() as f64 / area).min(1.0),
                    outline: hull,
                    visible_box,
                    mask_pixels: px,
                }
            })
            .collect();
        result.sort_by_key(|t| t.id);
        (out, result)
    }

    /// The noise-free pixels of `vehicles` with their shadows, only over the box they touch
    /// (grown by the point-spread radius): `Some(([x0, y0, x1, y1), rgb8 rows))`, None when
    /// nothing is inside the image. Identical to the same box of [`TrafficScene::render`]
    /// without noise, and outside it that render is the background, at a cost proportional
    /// to the box (for long clips where vehicles cover a small part of big frames).
    pub fn render_patch(&self, vehicles: &[PlacedVehicle]) -> Option<([usize; 4], Vec<u8>)> {
        let (region, pixels, _, _) = self.draw(vehicles);
        let rgb = pixels
            .iter()
            .flat_map(|q| q.map(|v| v.round().clamp(0.0, 255.0) as u8))
            .collect();
        region.map(|b| (b, rgb))
    }

    /// Draw `vehicles` and their shadows over the radiance of the box they touch, apply the
    /// point-spread and return the box grown by its radius (None when nothing is inside the
    /// image), its pixels before quantisation and vehicle labels (row order, indices into
    /// `vehicles`, `u32::MAX` elsewhere) and [`TrafficScene::composite`]'s silhouettes.
    #[allow(clippy::type_complexity)]
    fn draw(
        &self,
        vehicles: &[PlacedVehicle],
    ) -> (
        Option<[usize; 4]>,
        Vec<[f64; 3]>,
        Vec<u32>,
        Vec<(usize, Vec<Point>)>,
    ) {
        let c = &self.config;
        let (w, h) = (c.width as usize, c.height as usize);
        let mut bb: Option<(usize, usize, usize, usize)> = None;
        for v in vehicles {
            let mut polys = self.shadow_polys(v);
            polys.push(self.outline(v));
            let Some(b) = bounds_union(&polys) else {
                continue;
            };
            let r = clip_box(b, w, h);
            bb = Some(match bb {
                None => r,
                Some(o) => (o.0.min(r.0), o.1.min(r.1), o.2.max(r.2), o.3.max(r.3)),
            });
        }
        let Some((x0, y0, x1, y1)) = bb.filter(|b| b.2 > b.0 && b.3 > b.1) else {
            // Nothing inside the image: the silhouettes only.
            let truths = self.composite(vehicles, [0, 0, 0, 0], &mut [], &mut []);
            return (None, Vec::new(), Vec::new(), truths);
        };
        // The point-spread changes the pixels within `r` of the drawn box, and those read
        // the radiance within `2r` (edges replicated only at the image border, as for the
        // background).
        let r = self.psf.len() / 2;
        let grow = |d: usize| {
            (
                x0.saturating_sub(d),
                y0.saturating_sub(d),
                (x1 + d).min(w),
                (y1 + d).min(h),
            )
        };
        let (ox0, oy0, ox1, oy1) = grow(r);
        let (ix0, iy0, ix1, iy1) = grow(2 * r);
        let iw = ix1 - ix0;
        let mut img: Vec<[f64; 3]> = Vec::with_capacity(iw * (iy1 - iy0));
        for y in iy0..iy1 {
            img.extend_from_slice(&self.sharp[y * w + ix0..y * w + ix1]);
        }
        let mut label = vec![u32::MAX; img.len()];
        let truths = self.composite(vehicles, [ix0, iy0, ix1, iy1], &mut img, &mut label);
        let img = convolve(&img, iw, iy1 - iy0, &self.psf);
        let ow = ox1 - ox0;
        let mut pixels = Vec::with_capacity(ow * (oy1 - oy0));
        let mut labels = Vec::with_capacity(ow * (oy1 - oy0));
        for y in oy0..oy1 {
            let row = (y - iy0) * iw + ox0 - ix0;
            pixels.extend_from_slice(&img[row..row + ow]);
            labels.extend_from_slice(&label[row..row + ow]);
        }
        (Some([ox0, oy0, ox1, oy1]), pixels, labels, truths)
    }

    /// Draw shadows and vehicles (far to near) into `img`, the pixels of the image box
    /// `region` = `[x0, y0, x1, y1)` in row order, labelling vehicle pixels in `label`
    /// (same layout) with the vehicle's index. Returns (index, silhouette) per drawn vehicle.
    fn composite(
        &self,
        vehicles: &[PlacedVehicle],
        region: [usize; 4],
        img: &mut [[f64; 3]],
        label: &mut [u32],
    ) -> Vec<(usize, Vec<Point>)> {
        let c = &self.config;
        let w = c.width as usize;
        let [rx0, ry0, rx1, ry1] = region;
        let rw = rx1 - rx0;
        let clip = |b| {
            let (x0, y0, x1, y1) = clip_box(b, w, c.height as usize);
            (x0.max(rx0), y0.max(ry0), x1.min(rx1), y1.min(ry1))
        };
        let ns = self.samples.len() as f64;
        // Shadow coverage: samples × sun directions.
        let shadow_total = ns * 4.0;
        let mut order: Vec<usize> = (0..vehicles.len()).collect();
        order.sort_by(|&a, &b| vehicles[b].z_m.total_cmp(&vehicles[a].z_m));
        for &vi in &order {
            let v = &vehicles[vi];
            let polys = self.shadow_polys(v);
            let Some(b) = bounds_union(&polys) else {
                continue;
            };
            let (bx0, by0, bx1, by1) = clip(b);
            let hull = self.outline(v);
            for y in by0..by1 {
                for x in bx0..bx1 {
                    if self.occluder[y * w + x] {
                        continue;
                    }
                    let (xf, yf) = (x as f64, y as f64);
                    // Far from every boundary, all samples fall on the side of the centre.
                    let uniform = std::iter::once(&hull)
                        .chain(&polys)
                        .all(|p| far_from_boundary(p, xf, yf));
                    let mut cov = 0.0;
                    if uniform {
                        if !point_in_polygon(&hull, xf, yf) {
                            let k = polys.iter().filter(|p| point_in_polygon(p, xf, yf)).count();
                            cov = k as f64 * ns;
                        }
                    } else {
                        for &(sx, sy) in &self.samples {
                            let (px, py) = (x as f64 + sx, y as f64 + sy);
                            if point_in_polygon(&hull, px, py) {
                                continue;
                            }
                            for p in &polys {
                                if point_in_polygon(p, px, py) {
                                    cov += 1.0;
                                }
                            }
                        }
                    }
                    if cov > 0.0 {
                        let f = 1.0 - c.shadow_strength * cov / shadow_total;
                        let q = &mut img[(y - ry0) * rw + x - rx0];
                        for ch in q.iter_mut() {
                            *ch *= f;
                        }
                    }
                }
            }
        }
        let mut truths = Vec::with_capacity(vehicles.len());
        for &vi in &order {
            let v = &vehicles[vi];
            let faces = self.faces(v);
            let Some(b) = polygon_bounds(&faces.hull) else {
                continue;
            };
            let (bx0, by0, bx1, by1) = clip(b);
            for y in by0..by1 {
                for x in bx0..bx1 {
                    let (xf, yf) = (x as f64, y as f64);
                    if far_from_boundary(&faces.hull, xf, yf)
                        && !point_in_polygon(&faces.hull, xf, yf)
                    {
                        // The whole pixel is outside the silhouette.
                        continue;
                    }
                    let mut acc = [0.0; 3];
                    let mut n = 0.0;
                    for &(sx, sy) in &self.samples {
                        if let Some(col) =
                            self.vehicle_color(v, &faces, x as f64 + sx, y as f64 + sy)
                        {
                            for k in 0..3 {
                                acc[k] += col[k];
                            }
                            n += 1.0;
                        }
                    }
                    let centre_in = point_in_polygon(&faces.hull, x as f64, y as f64);
                    let i = (y - ry0) * rw + x - rx0;
                    if n > 0.0 && !self.occluder[y * w + x] {
                        let q = &mut img[i];
                        let a = n / ns;
                        for k in 0..3 {
                            q[k] = q[k] * (1.0 - a) + acc[k] / n * a;
                        }
                    }
                    if centre_in && !self.occluder[y * w + x] {
                        label[i] = vi as u32;
                    }
                }
            }
            truths.push((vi, faces.hull));
        }
        truths
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::traffic::geometry::tests::car;

    #[test]
    fn a_rendered_patch_equals_the_same_box_of_the_noise_free_frame() {
        let s = TrafficScene::new(TrafficSceneConfig::default());
        let cars = [car(18.0, 0), car(30.0, 2)];
        let (full, _) = s.render(&cars, 0, false);
        let (b, rgb) = s.render_patch(&cars).unwrap();
        assert!(b[2] > b[0] && b[3] > b[1] && b[2] <= 320 && b[3] <= 240);
        let rw = b[2] - b[0];
        for y in b[1]..b[3] {
            for x in b[0]..b[2] {
                let o = 3 * ((y - b[1]) * rw + x - b[0]);
                assert_eq!(&rgb[o..o + 3], &full.get_pixel(x as u32, y as u32).0[..]);
            }
        }
        // Outside the box the frame is the background.
        for (x, y, p) in full.enumerate_pixels() {
            let inside =
                (b[0]..b[2]).contains(&(x as usize)) && (b[1]..b[3]).contains(&(y as usize));
            if !inside {
                assert_eq!(p, s.background().get_pixel(x, y));
            }
        }
        assert!(s.render_patch(&[]).is_none());
    }

    #[test]
    fn an_edge_moving_by_sub_pixel_steps_changes_the_pixels_smoothly() {
        // A car approaching in steps of about 1/20 pixel of image motion: the pixel values
        // around its front edge take many levels, not the few of a coarse sampling.
        let levels = |cfg: TrafficSceneConfig| {
            let s = TrafficScene::new(cfg);
            let bottom = |z: f64| s.project(s.lane_u(1), 0.0, z)[1];
            let dz = 0.05 / (bottom(19.0) - bottom(20.0));
            let y = bottom(20.0).round() as u32;
            let x = s.project(s.lane_u(1), 0.0, 20.0)[0].round() as u32;
            let mut out: Vec<u8> = (0..20)
                .map(|i| {
                    let v = car(20.0 - dz * i as f64, 1);
                    s.render(&[v], 0, false).0.get_pixel(x, y)[0]
                })
                .collect();
            out.dedup();
            out
        };
        let fine = levels(TrafficSceneConfig::default());
        assert!(fine.len() >= 8, "{fine:?}");
        let coarse = levels(TrafficSceneConfig {
            supersampling: 1,
            psf_sigma_px: 0.0,
            ..TrafficSceneConfig::default()
        });
        assert!(coarse.len() <= 3, "{coarse:?}");
    }

    #[test]
    fn rendering_gives_exact_visible_masks_and_hides_vehicles_under_the_bridge() {
        let s = TrafficScene::new(TrafficSceneConfig::default());
        let (f, t) = s.render(&[car(25.0, 1)], 0, false);
        assert_eq!(t.len(), 1);
        assert!(t[0].visible_fraction > 0.95, "{}", t[0].visible_fraction);
        let bb = t[0].visible_box.unwrap();
        let i = ((bb[1] + bb[3]) / 2 * 320 + (bb[0] + bb[2]) / 2) as usize;
        assert!(t[0].mask_pixels.contains(&(i as u32)));
        assert_ne!(f.as_raw(), s.background().as_raw());
        // A far vehicle whose silhouette lies across the bridge rows is partly hidden.
        let zb = s.ground_z_at_row(0.33 * 240.0);
        let (_, t2) = s.render(&[car(zb, 1)], 0, false);
        assert!(t2[0].visible_fraction < 0.7, "{}", t2[0].visible_fraction);
    }
}
