//! A static camera over a textured background with moving shapes: the
//! clean background is known exactly, so background estimators can be scored.
//!
//! The background is a smooth, seeded mix of gradients and low-frequency
//! waves. Each shape (a solid rectangle or disc) crosses the image once per
//! clip along a straight line, entering and leaving off screen, so a pixel
//! is covered for only a few frames per shape: with the default parameters
//! no pixel is covered in more than a quarter of the frames, and the temporal
//! median recovers the background exactly. Shapes have hard edges (a pixel
//! is covered when its centre is inside), which makes [`ShapesScene::truth_mask`]
//! exact. Optional Gaussian noise comes from a seeded per-row generator, so
//! any frame or row range renders on demand, identically every time, in
//! memory bounded by one frame.

use image::Rgb;
use serde::{Deserialize, Serialize};
use vsynth_core::geometry::BinaryMask;
use vsynth_core::rng::SplitMix64;
use vsynth_core::video::{FrameSource, VideoInfo};
use vsynth_core::{CoreError, Frame};

/// Parameters of [`ShapesScene`]. Out-of-range values are clamped by
/// [`ShapesScene::new`] (sizes and frames to at least 1, a non-positive or
/// non-finite fps to 25, negative noise to 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShapesParams {
    /// Frame width in pixels.
    pub width: u32,
    /// Frame height in pixels.
    pub height: u32,
    /// Number of frames.
    pub frames: u64,
    /// Frames per second reported by the source.
    pub fps: f64,
    /// Seed of the background texture, the shapes and the noise.
    pub seed: u64,
    /// Number of moving shapes.
    pub shapes: usize,
    /// Standard deviation of additive Gaussian noise, in 8-bit levels (0 = none).
    pub noise_sigma: f32,
}

impl Default for ShapesParams {
    fn default() -> Self {
        Self {
            width: 320,
            height: 240,
            frames: 60,
            fps: 25.0,
            seed: 1,
            shapes: 4,
            noise_sigma: 0.0,
        }
    }
}

/// One moving shape: it travels from `start` to `end` once per clip,
/// `phase` frames ahead of the clip's start.
#[derive(Debug, Clone)]
struct Shape {
    disc: bool,
    /// Half extents (the radius twice for discs).
    half: [f32; 2],
    start: [f32; 2],
    end: [f32; 2],
    phase: u64,
    color: [u8; 3],
}

/// The scene: background, shapes and noise, rendered on demand.
pub struct ShapesScene {
    params: ShapesParams,
    info: VideoInfo,
    background: Frame,
    shapes: Vec<Shape>,
}

impl ShapesScene {
    pub fn new(params: &ShapesParams) -> Self {
        let mut p = params.clone();
        p.width = p.width.max(1);
        p.height = p.height.max(1);
        p.frames = p.frames.max(1);
        if !(p.fps.is_finite() && p.fps > 0.0) {
            p.fps = 25.0;
        }
        if !(p.noise_sigma.is_finite() && p.noise_sigma > 0.0) {
            p.noise_sigma = 0.0;
        }
        let mut rng = SplitMix64::new(p.seed ^ 0x5348_4150_4553_0001);
        let background = render_background(p.width, p.height, &mut rng);
        let shapes = (0..p.shapes).map(|k| make_shape(k, &p, &mut rng)).collect();
        let info = VideoInfo {
            width: p.width,
            height: p.height,
            frame_count: p.frames,
            fps: p.fps,
            container: "procedural".into(),
            codec: None,
        };
        Self {
            params: p,
            info,
            background,
            shapes,
        }
    }

    /// The parameters after clamping.
    pub fn params(&self) -> &ShapesParams {
        &self.params
    }

    /// The clean background (what a perfect estimator returns).
    pub fn background(&self) -> &Frame {
        &self.background
    }

    /// Frame `i`: background, shapes, then noise. Indices past the end
    /// wrap around (the motion is periodic over the clip).
    pub fn frame(&self, i: u64) -> Frame {
        self.render_rows(i, 0, self.params.height)
    }

    /// Pixels covered by a shape in frame `i` (exact: pixel centre inside).
    pub fn truth_mask(&self, i: u64) -> BinaryMask {
        let (w, h) = (self.params.width as usize, self.params.height as usize);
        let placed: Vec<([f32; 2], &Shape)> =
            self.shapes.iter().map(|s| (self.center(s, i), s)).collect();
        BinaryMask::from_fn(w, h, |x, y| {
            let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
            placed.iter().any(|(c, s)| covers(s, *c, px, py))
        })
    }

    /// Centre of shape `s` at frame `i`.
    fn center(&self, s: &Shape, i: u64) -> [f32; 2] {
        let n = self.params.frames;
        let t = ((i % n + s.phase) % n) as f32 / n as f32;
        [
            s.start[0] + (s.end[0] - s.start[0]) * t,
            s.start[1] + (s.end[1] - s.start[1]) * t,
        ]
    }

    /// Rows `y0..y0 + rows` of frame `i` as a `width`×`rows` image.
    fn render_rows(&self, i: u64, y0: u32, rows: u32) -> Frame {
        let w = self.params.width;
        let row_bytes = w as usize * 3;
        let bg = self.background.as_raw();
        let start = y0 as usize * row_bytes;
        let mut out = bg[start..start + rows as usize * row_bytes].to_vec();
        for s in &self.shapes {
            let c = self.center(s, i);
            // Only the rows and columns the shape's box can touch.
            let ya = ((c[1] - s.half[1]).floor().max(y0 as f32)) as u32;
            let yb = ((c[1] + s.half[1]).ceil().min((y0 + rows) as f32)).max(0.0) as u32;
            let xa = (c[0] - s.half[0]).floor().max(0.0) as u32;
            let xb = (c[0] + s.half[0]).ceil().clamp(0.0, w as f32) as u32;
            for y in ya..yb {
                let row = &mut out[(y - y0) as usize * row_bytes..][..row_bytes];
                for x in xa..xb {
                    if covers(s, c, x as f32 + 0.5, y as f32 + 0.5) {
                        row[x as usize * 3..x as usize * 3 + 3].copy_from_slice(&s.color);
                    }
                }
            }
        }
        let sigma = self.params.noise_sigma;
        if sigma > 0.0 {
            for (r, row) in out.chunks_exact_mut(row_bytes).enumerate() {
                let y = u64::from(y0) + r as u64;
                let mut rng = SplitMix64::new(
                    self.params.seed
                        ^ (i.wrapping_mul(0x9E37_79B9_7F4A_7C15))
                        ^ y.wrapping_mul(0xC2B2_AE3D_27D4_EB4F),
                );
                for v in row.iter_mut() {
                    let n = rng.normal_f32() * sigma;
                    *v = (f32::from(*v) + n).round().clamp(0.0, 255.0) as u8;
                }
            }
        }
        // The buffer is exactly width * rows * 3 bytes.
        Frame::from_raw(w, rows, out).unwrap_or_else(|| Frame::new(w, rows))
    }
}

impl FrameSource for ShapesScene {
    fn info(&self) -> &VideoInfo {
        &self.info
    }

    fn frame(&mut self, index: u64) -> Result<Frame, CoreError> {
        self.check(index)?;
        Ok(ShapesScene::frame(self, index))
    }

    fn frame_rows(&mut self, index: u64, y0: u32, rows: u32) -> Result<Frame, CoreError> {
        self.check(index)?;
        let h = self.params.height;
        if rows == 0 || y0.checked_add(rows).is_none_or(|e| e > h) {
            return Err(CoreError::invalid(
                "rows",
                format!("a non-empty range within 0..{h}"),
                format!("{y0}+{rows}"),
            ));
        }
        Ok(self.render_rows(index, y0, rows))
    }

    fn cheap_row_reads(&self) -> bool {
        true
    }
}

impl ShapesScene {
    fn check(&self, index: u64) -> Result<(), CoreError> {
        if index >= self.params.frames {
            return Err(CoreError::FrameOutOfRange {
                index,
                count: self.params.frames,
            });
        }
        Ok(())
    }
}

fn covers(s: &Shape, c: [f32; 2], px: f32, py: f32) -> bool {
    let (dx, dy) = (px - c[0], py - c[1]);
    if s.disc {
        dx * dx + dy * dy <= s.half[0] * s.half[0]
    } else {
        dx.abs() <= s.half[0] && dy.abs() <= s.half[1]
    }
}

/// Gradients plus two low-frequency waves per channel, all seeded.
fn render_background(w: u32, h: u32, rng: &mut SplitMix64) -> Frame {
    let tau = std::f32::consts::TAU;
    let mut f = [0f32; 6];
    let mut ph = [0f32; 6];
    for k in 0..6 {
        f[k] = 0.5 + 2.0 * rng.unit_f32();
        ph[k] = rng.unit_f32();
    }
    Frame::from_fn(w, h, |x, y| {
        let u = (x as f32 + 0.5) / w as f32;
        let v = (y as f32 + 0.5) / h as f32;
        let wave = |k: usize, a: f32| (tau * (f[k] * a + ph[k])).sin();
        let r = 95.0 + 60.0 * u + 22.0 * wave(0, u) * wave(1, v);
        let g = 105.0 + 55.0 * v + 20.0 * wave(2, u + v);
        let b = 150.0 - 45.0 * u + 18.0 * wave(3, u) * wave(4, v) + 10.0 * wave(5, u - v);
        Rgb([r, g, b].map(|c| c.round().clamp(0.0, 255.0) as u8))
    })
}

/// Saturated colours that stand out against the muted background.
const PALETTE: [[u8; 3]; 6] = [
    [230, 40, 40],
    [250, 220, 30],
    [30, 200, 230],
    [220, 40, 200],
    [40, 210, 60],
    [250, 130, 20],
];

fn make_shape(k: usize, p: &ShapesParams, rng: &mut SplitMix64) -> Shape {
    let (w, h) = (p.width as f32, p.height as f32);
    let m = w.min(h);
    let disc = rng.unit_f32() < 0.5;
    let half = if disc {
        let r = m * (0.05 + 0.05 * rng.unit_f32());
        [r, r]
    } else {
        [
            m * (0.04 + 0.06 * rng.unit_f32()),
            m * (0.04 + 0.06 * rng.unit_f32()),
        ]
    };
    // Cross the image left↔right or top↔bottom, fully off screen at both ends.
    let horizontal = k & 1 == 0;
    let forward = rng.unit_f32() < 0.5;
    let (start, end) = if horizontal {
        let y = h * (0.15 + 0.7 * rng.unit_f32());
        let drift = h * 0.2 * (rng.unit_f32() - 0.5);
        let (a, b) = (-half[0] - 1.0, w + half[0] + 1.0);
        if forward {
            ([a, y - drift], [b, y + drift])
        } else {
            ([b, y - drift], [a, y + drift])
        }
    } else {
        let x = w * (0.15 + 0.7 * rng.unit_f32());
        let drift = w * 0.2 * (rng.unit_f32() - 0.5);
        let (a, b) = (-half[1] - 1.0, h + half[1] + 1.0);
        if forward {
            ([x - drift, a], [x + drift, b])
        } else {
            ([x - drift, b], [x + drift, a])
        }
    };
    let base = PALETTE[(k + (rng.next_u64() % 6) as usize) % PALETTE.len()];
    let color =
        base.map(|c| (i32::from(c) + (rng.next_u64() % 21) as i32 - 10).clamp(0, 255) as u8);
    Shape {
        disc,
        half,
        start,
        end,
        phase: rng.next_u64() % p.frames.max(1),
        color,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vsynth_core::background::{temporal_median, MedianParams};
    use vsynth_core::NoProgress;

    fn psnr(a: &Frame, b: &Frame) -> f64 {
        vsynth_core::metrics::psnr_u8(a.as_raw(), b.as_raw())
    }

    #[test]
    fn median_of_the_clean_scene_is_the_background_at_every_pixel() {
        let mut scene = ShapesScene::new(&ShapesParams::default());
        let n = scene.params().frames;
        // The premise: every pixel is background in most frames.
        let (w, h) = (320usize, 240usize);
        let mut covered = vec![0u64; w * h];
        for i in 0..n {
            for (c, m) in covered.iter_mut().zip(&scene.truth_mask(i).data) {
                *c += u64::from(*m);
            }
        }
        let worst = covered.iter().copied().max().unwrap_or(0);
        assert!(
            worst > 0 && worst * 4 <= n,
            "a pixel is covered in {worst} of {n} frames"
        );
        let median = temporal_median(&mut scene, &MedianParams::default(), &NoProgress).unwrap();
        assert_eq!(&median, scene.background());
    }

    #[test]
    fn shapes_move_and_the_truth_mask_marks_exactly_the_changed_pixels() {
        let scene = ShapesScene::new(&ShapesParams::default());
        let bg = scene.background();
        let mut seen = 0;
        for i in [0, 17, 59] {
            let f = scene.frame(i);
            let mask = scene.truth_mask(i);
            for (k, (p, q)) in f.pixels().zip(bg.pixels()).enumerate() {
                if p != q {
                    assert!(mask.data[k], "frame {i} pixel {k} changed outside the mask");
                }
            }
            seen += mask.data.iter().filter(|&&m| m).count();
        }
        assert!(seen > 500, "shapes are visible ({seen} covered pixels)");
        assert_ne!(scene.truth_mask(0), scene.truth_mask(10));
    }

    #[test]
    fn rendering_is_deterministic_and_rows_match_whole_frames() {
        let p = ShapesParams {
            noise_sigma: 6.0,
            seed: 42,
            ..ShapesParams::default()
        };
        let mut a = ShapesScene::new(&p);
        let b = ShapesScene::new(&p);
        assert_eq!(a.frame(13), b.frame(13));
        let whole = b.frame(31);
        let rows = FrameSource::frame_rows(&mut a, 31, 100, 7).unwrap();
        assert_eq!(
            rows.as_raw()[..],
            whole.as_raw()[100 * 320 * 3..107 * 320 * 3]
        );
        assert!(FrameSource::frame(&mut a, 60).is_err());
        assert!(FrameSource::frame_rows(&mut a, 0, 239, 2).is_err());
        let other = ShapesScene::new(&ShapesParams { seed: 43, ..p });
        assert_ne!(other.background(), a.background());
    }

    #[test]
    fn median_of_the_noisy_scene_is_close_to_the_background() {
        let mut scene = ShapesScene::new(&ShapesParams {
            noise_sigma: 8.0,
            ..ShapesParams::default()
        });
        let median = temporal_median(&mut scene, &MedianParams::default(), &NoProgress).unwrap();
        let q = psnr(&median, scene.background());
        // Measured 44.4 dB (sigma 8 alone would give 30 dB); one frame, with
        // its shapes, measures 20.6 dB.
        assert!(q > 42.0, "PSNR {q:.2}");
        let single = psnr(&scene.frame(0), scene.background());
        assert!(single < 25.0, "PSNR of one frame {single:.2}");
    }
}
