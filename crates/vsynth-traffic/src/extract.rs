//! Per-frame vehicle appearance (thesis §2.3.1.4): the window content
//! resampled to the model's common size, the vehicle sprite (masked pixels
//! kept, everything around the mask blurred out by normalised convolution)
//! and the multiplicative shadow map (window content divided by the
//! background, clamped; not blurred).

use vsynth_core::imgproc::Plane;

use crate::blur::box_blur3;

use crate::annotation::Rect;

/// An RGB float image (three 0..1 planes).
pub type Rgb3 = [Plane; 3];

/// Largest value a shadow map may take: mild brightening (e.g. reflected light) is kept,
/// vehicle pixels that fall just outside an imprecise mask are not turned into ghosts.
pub const SHADOW_MAX: f32 = 2.0;

/// Map between image coordinates and sprite pixel coordinates of a window.
#[derive(Debug, Clone, Copy)]
pub struct WindowMap {
    pub window: Rect,
    pub w: usize,
    pub h: usize,
}

impl WindowMap {
    /// Sprite pixel centre `(i, j)` → image coordinates.
    #[inline]
    pub fn to_image(&self, i: f64, j: f64) -> (f64, f64) {
        (
            self.window.x0 + (i + 0.5) * self.window.width() / self.w as f64,
            self.window.y0 + (j + 0.5) * self.window.height() / self.h as f64,
        )
    }
    /// Image coordinates → sprite pixel coordinates.
    #[inline]
    pub fn to_sprite(&self, x: f64, y: f64) -> (f64, f64) {
        (
            (x - self.window.x0) / self.window.width() * self.w as f64 - 0.5,
            (y - self.window.y0) / self.window.height() * self.h as f64 - 0.5,
        )
    }
}

/// Resample the window of `planes` to `map.w`×`map.h` (bilinear).
pub fn resample_window(planes: &Rgb3, map: &WindowMap) -> Rgb3 {
    let mk = |c: usize| {
        let mut p = Plane::new(map.w, map.h, 0.0);
        for j in 0..map.h {
            for i in 0..map.w {
                let (x, y) = map.to_image(i as f64, j as f64);
                p.data[j * map.w + i] = planes[c].sample(x as f32, y as f32);
            }
        }
        p
    };
    [mk(0), mk(1), mk(2)]
}

/// The sprite: the content wherever the (soft) mask is non-negligible, elsewhere a
/// smooth fill, the mask-weighted Gaussian average of the content (σ = `sigma`),
/// so no background detail around the vehicle survives.
pub fn make_sprite(content: &Rgb3, mask: &Plane, sigma: f32) -> Rgb3 {
    let den = box_blur3(mask, sigma);
    let msum: f32 = mask.data.iter().sum();
    let mk = |c: usize| {
        let weighted = Plane {
            width: mask.width,
            height: mask.height,
            data: content[c]
                .data
                .iter()
                .zip(&mask.data)
                .map(|(v, m)| v * m)
                .collect(),
        };
        let mean = if msum > 0.0 {
            weighted.data.iter().sum::<f32>() / msum
        } else {
            0.5
        };
        let num = box_blur3(&weighted, sigma);
        let data = (0..mask.data.len())
            .map(|i| {
                let m = mask.data[i];
                let d = den.data[i];
                let fill = if d > 1e-3 {
                    (num.data[i] / d).clamp(0.0, 1.0)
                } else {
                    mean
                };
                // Far from the mask the normalised average fades to the mean colour.
                let fill = if d < 0.05 {
                    mean + (fill - mean) * (d / 0.05)
                } else {
                    fill
                };
                if m > 0.02 {
                    content[c].data[i]
                } else {
                    fill
                }
            })
            .collect();
        Plane {
            width: mask.width,
            height: mask.height,
            data,
        }
    };
    [mk(0), mk(1), mk(2)]
}

/// The shadow map, grey (cast shadows dim all channels alike; one plane is stored): the
/// content's channel sum over the background's, clamped to `0..SHADOW_MAX`, 1 wherever the
/// soft mask is non-negligible (there the sprite carries the pixels). The three returned
/// planes are equal.
pub fn make_shadow(content: &Rgb3, background: &Rgb3, mask: &Plane) -> Rgb3 {
    let data: Vec<f32> = (0..mask.data.len())
        .map(|i| {
            if mask.data[i] > 0.98 {
                1.0
            } else {
                let c: f32 = content.iter().map(|p| p.data[i]).sum();
                let b: f32 = background.iter().map(|p| p.data[i]).sum();
                (c / b.max(3.0 / 255.0)).clamp(0.0, SHADOW_MAX)
            }
        })
        .collect();
    let p = Plane {
        width: mask.width,
        height: mask.height,
        data,
    };
    [p.clone(), p.clone(), p]
}

/// Composite a vehicle over a background patch: `mask·sprite + (1−mask)·bg·shadow`.
pub fn composite(bg: [f32; 3], sprite: [f32; 3], shadow: [f32; 3], m: f32) -> [f32; 3] {
    [
        m * sprite[0] + (1.0 - m) * bg[0] * shadow[0],
        m * sprite[1] + (1.0 - m) * bg[1] * shadow[1],
        m * sprite[2] + (1.0 - m) * bg[2] * shadow[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compositing_sprite_and_shadow_over_the_background_reproduces_the_window() {
        let (w, h) = (24, 16);
        let mask = crate::masks::soft_mask(
            &[[6.0, 4.0], [17.0, 4.0], [17.0, 11.0], [6.0, 11.0]],
            w,
            h,
            0.7,
        );
        let bg: Rgb3 = std::array::from_fn(|c| {
            Plane::from_vec(
                w,
                h,
                (0..w * h)
                    .map(|i| 0.3 + 0.1 * c as f32 + 0.2 * ((i % 7) as f32 / 7.0))
                    .collect(),
            )
            .unwrap()
        });
        // Content: vehicle colour inside, background darkened by 0.5 on the right (shadow).
        let content: Rgb3 = std::array::from_fn(|c| {
            let data = (0..w * h)
                .map(|i| {
                    let m = mask.data[i];
                    let shade = if i % w > 18 { 0.5 } else { 1.0 };
                    m * (0.5 - 0.1 * c as f32) + (1.0 - m) * bg[c].data[i] * shade
                })
                .collect();
            Plane::from_vec(w, h, data).unwrap()
        });
        let sprite = make_sprite(&content, &mask, 4.0);
        let shadow = make_shadow(&content, &bg, &mask);
        assert!((shadow[0].get(20, 8) - 0.5).abs() < 1e-4);
        assert_eq!(shadow[0].get(10, 8), 1.0);
        // Outside the mask the sprite holds no background detail.
        let far = sprite[0].get(0, 0);
        assert!((far - sprite[0].get(1, 0)).abs() < 0.05);
        for i in 0..w * h {
            let out = composite(
                [bg[0].data[i], bg[1].data[i], bg[2].data[i]],
                [sprite[0].data[i], sprite[1].data[i], sprite[2].data[i]],
                [shadow[0].data[i], shadow[1].data[i], shadow[2].data[i]],
                mask.data[i],
            );
            // The grey shadow map is exact where the mask is hard; across the soft edge the
            // vehicle's colour mixes into it, bounded by m(1−m) times the colour spread.
            let m = mask.data[i];
            let tol = if !(0.02..=0.98).contains(&m) {
                0.01
            } else {
                0.01 + m * (1.0 - m) * 0.3
            };
            assert!(
                (shadow[0].data[i] - shadow[2].data[i]).abs() < 1e-6,
                "grey at {i}"
            );
            for c in 0..3 {
                assert!(
                    (out[c] - content[c].data[i]).abs() < tol,
                    "pixel {i} ch {c}: {} vs {}",
                    out[c],
                    content[c].data[i]
                );
            }
        }
    }
}
