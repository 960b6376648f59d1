//! Sampling of the analysis (thesis §2.3.1.4): a vehicle's window resampled
//! bicubically to its common sprite size, and one frame's sample of a
//! vehicle (sprite, shadow map and mask vertices as one PCA vector).

use vsynth_core::geometry::Point;
use vsynth_core::Frame;

use super::overlap::overlaps;
use super::planning::Plan;
use super::AnalyzeParams;
use crate::extract::{make_shadow, make_sprite, Rgb3, WindowMap};
use crate::masks::soft_mask;
use crate::model::{build_vector, window_poly_to_sprite};

#[inline]
fn catmull_rom(t: f32) -> [f32; 4] {
    let (t2, t3) = (t * t, t * t * t);
    [
        0.5 * (-t3 + 2.0 * t2 - t),
        0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
        0.5 * (-3.0 * t3 + 4.0 * t2 + t),
        0.5 * (t3 - t2),
    ]
}

/// Catmull–Rom bicubic RGB sample (clamped to the border and to 0..1); sharper than
/// bilinear, so sprites lose less detail when resampled to the common size.
pub fn sample_rgb_cubic(f: &Frame, x: f64, y: f64) -> [f32; 3] {
    let (w, h) = (f.width() as i64, f.height() as i64);
    let (x0, y0) = (x.floor(), y.floor());
    let wx = catmull_rom((x - x0) as f32);
    let wy = catmull_rom((y - y0) as f32);
    let (xi, yi) = (x0 as i64, y0 as i64);
    let raw = f.as_raw();
    let mut out = [0f32; 3];
    for (dj, wyj) in wy.iter().enumerate() {
        let yy = (yi + dj as i64 - 1).clamp(0, h - 1);
        for (di, wxi) in wx.iter().enumerate() {
            let xx = (xi + di as i64 - 1).clamp(0, w - 1);
            let o = 3 * (yy * w + xx) as usize;
            let wgt = wyj * wxi;
            for c in 0..3 {
                out[c] += wgt * raw[o + c] as f32;
            }
        }
    }
    out.map(|v| (v / 255.0).clamp(0.0, 1.0))
}

/// Resample a window of a frame to the map's sprite size (bicubic).
pub fn sample_window(f: &Frame, map: &WindowMap) -> Rgb3 {
    let mut out: Rgb3 =
        std::array::from_fn(|_| vsynth_core::imgproc::Plane::new(map.w, map.h, 0.0));
    for j in 0..map.h {
        for i in 0..map.w {
            let (x, y) = map.to_image(i as f64, j as f64);
            let v = sample_rgb_cubic(f, x, y);
            for c in 0..3 {
                out[c].data[j * map.w + i] = v[c];
            }
        }
    }
    out
}

/// Add frame `t`'s sample to plan `pi` (observed there): its sprite, and its
/// shadow map with the pixels of the other vehicles in the frame (`here`:
/// plan index and image polygon) set to 1, so they cannot reappear as ghosts
/// wherever the shadow is drawn.
pub(super) fn sample_frame(
    p: &mut Plan,
    pi: usize,
    t: i64,
    frame: &Frame,
    background: &Frame,
    here: &[(usize, Vec<Point>)],
    params: &AnalyzeParams,
) {
    let i = (t - p.first) as usize;
    let map = WindowMap {
        window: p.windows[i],
        w: p.w,
        h: p.h,
    };
    let content = sample_window(frame, &map);
    let bgw = sample_window(background, &map);
    let mask = soft_mask(
        &window_poly_to_sprite(&p.polys[i], p.w, p.h),
        p.w,
        p.h,
        params.mask_softness,
    );
    let sigma = (p.w.max(p.h) as f32 / 6.0).max(1.0);
    let sprite = make_sprite(&content, &mask, sigma);
    let mut shadow = make_shadow(&content, &bgw, &mask);
    let others: Vec<Vec<Point>> = here
        .iter()
        .filter(|(j, q)| *j != pi && overlaps(q, &map.window))
        .map(|(_, q)| {
            q.iter()
                .map(|v| {
                    let (sx, sy) = map.to_sprite(v[0], v[1]);
                    [sx, sy]
                })
                .collect()
        })
        .collect();
    if !others.is_empty() {
        // Dilate by about a source pixel (soft edge) plus the mask softness.
        let grow = (p.w as f64 / map.window.width()).max(1.0) as f32;
        for q in &others {
            let cover = soft_mask(q, p.w, p.h, params.mask_softness + grow);
            for plane in shadow.iter_mut() {
                for (s, c) in plane.data.iter_mut().zip(&cover.data) {
                    if *c > 0.02 {
                        *s = 1.0;
                    }
                }
            }
        }
    }
    p.samples.push(build_vector(
        &p.polys[i],
        &map,
        params.vertex_scale,
        &sprite,
        &shadow,
    ));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::annotation::Rect;

    fn ramp() -> Frame {
        Frame::from_fn(16, 12, |x, y| {
            image::Rgb([(x * 10) as u8, (y * 20) as u8, 77])
        })
    }

    #[test]
    fn a_cubic_sample_at_a_pixel_centre_is_that_pixel() {
        let f = ramp();
        let v = sample_rgb_cubic(&f, 5.0, 4.0);
        let want = [50.0 / 255.0, 80.0 / 255.0, 77.0 / 255.0];
        for (a, b) in v.iter().zip(&want) {
            assert!((a - b).abs() < 1e-5, "{v:?}");
        }
    }

    #[test]
    fn a_cubic_sample_reproduces_a_linear_ramp_between_pixels_and_clamps_at_the_border() {
        let f = ramp();
        let v = sample_rgb_cubic(&f, 5.5, 4.25);
        assert!((v[0] - 55.0 / 255.0).abs() < 1e-4, "{v:?}");
        assert!((v[1] - 85.0 / 255.0).abs() < 1e-4, "{v:?}");
        let corner = sample_rgb_cubic(&f, -3.0, -3.0);
        assert!(corner[0].abs() < 1e-6 && corner[1].abs() < 1e-6);
    }

    #[test]
    fn a_window_is_resampled_to_the_sprite_size() {
        let f = ramp();
        let map = WindowMap {
            window: Rect::new(2.0, 2.0, 10.0, 8.0),
            w: 4,
            h: 3,
        };
        let out = sample_window(&f, &map);
        assert_eq!((out[0].width, out[0].height), (4, 3));
        // Red grows left to right, green top to bottom.
        assert!(out[0].data[3] > out[0].data[0]);
        assert!(out[1].data[8] > out[1].data[0]);
        assert!(out[2].data.iter().all(|v| (v - 77.0 / 255.0).abs() < 1e-4));
    }
}
