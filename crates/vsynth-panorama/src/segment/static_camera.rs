//! Foreground segmentation for a static camera (thesis §4.3.4–4.3.5 without
//! the registration of §4.3.2): no `register` step — every frame is the
//! reference — so the per-pixel colour distribution over time is read
//! directly from the frames.
//!
//! 1. **Flicker** (optional, `flicker_compensation`, off by default): a
//!    static camera shows illumination changes (auto-exposure, mains-powered
//!    light) as a gain on every pixel of a frame. Each frame's per-channel
//!    gain against the per-pixel temporal median (the median of the ratios,
//!    robust to actors and dynamic texture) is divided out first. Measured on
//!    `vsynth_scenes::dynamic_bg` with ±15 % flicker, the MAD of step 2
//!    already absorbs the flicker (σ grows where it matters) and dividing
//!    out the gain does not help where bright pixels clip, hence off.
//! 2. **Static background and MAD** (eq. 4.19): `bg` is the per-pixel
//!    temporal median (the degenerate case of §4.3.3 when every frame sees
//!    every pixel), `MAD_c = med_t |I_t,c − bg_c|`, `σ_c = 1.4826·MAD_c`
//!    clamped to `[min_sigma, max_sigma]`.
//! 3. **X84 rule** (eq. 4.20): `s = Σ_c ((I_c − bg_c)/σ_c)²` against
//!    `τ = χ²₃⁻¹(confidence)`.
//! 4. **Dynamic labels** (eq. 4.23): lattice windows whose `κ = (mean MAD)²`
//!    exceeds `dynamic_kappa` are dynamic background.
//! 5. **Multi-modal model on dynamic labels** (§4.3.5's reasoning: dynamic
//!    background keeps returning to the same colours, an actor passes
//!    once): a pixel flagged by the X84 rule is tested against the pixel's
//!    *other* observations. Its own run — the frames around `t` whose colour
//!    matches within `τ`, with gaps of at most `run_gap` frames — is left
//!    out (widened by `run_gap`); the statistic becomes the `k`-th smallest
//!    normalised distance to the remaining observations of the pixel and its
//!    `neighbourhood`, `k = max(min_support_frames, min_support · N)`, provided
//!    the matches come from at least `min_runs` separate visits. Foliage,
//!    ripples and glints recur in other runs and fall below `τ`; an actor
//!    walking by or standing still for a while is one run and stays above
//!    it, and two other actors of similar colour are fewer than `min_runs`.
//!    Steps 2–5 run on the frames rearranged pixel-major (`super::series`);
//!    the test itself is `super::multimodal` (only matching observations are
//!    visited, with the same result as visiting all of them).
//! 6. **MRF clean-up** ([`super::smooth`]): binary labels with a unary from
//!    the statistic and a colour-edge-aware Potts term, solved by BP (the
//!    two-label Potts kernels), one frame per work item. The candidates of
//!    every frame are bit-packed in one pass over the pixel-major statistic,
//!    which the clean-up then reads only inside the grown candidates.

use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vsynth_core::geometry::{BinaryMask, PackedMask};
use vsynth_core::progress::{checkpoint, Progress};
use vsynth_core::video::FrameSource;
use vsynth_core::Frame;

use super::chi2::chi2_3_inv;
use super::multimodal::{statistics, ModeTest};
use super::series::{median_mad, PixelSeries};
use super::smooth::smooth_candidates;
use crate::error::PanoramaError;

/// Parameters of [`segment_static`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[serde(default, deny_unknown_fields)]
pub struct StaticSegmentParams {
    /// Confidence `α` of the χ²₃ threshold (default 0.999 → 16.27).
    pub confidence: f64,
    /// Lower bound of σ, 0..255 units (sensor noise where the MAD is ~0).
    pub min_sigma: f32,
    /// Upper bound of σ, 0..255 units (so actors over water stay visible).
    pub max_sigma: f32,
    /// κ threshold of eq. 4.23, (0..255 units)²: windows above it are dynamic.
    pub dynamic_kappa: f32,
    /// Side of the κ windows (lattice spacing), pixels.
    pub window: usize,
    /// Frames without a match that end a pixel's run of a colour.
    pub run_gap: usize,
    /// Share of the frames outside its own run that must match a colour for
    /// it to be background on a dynamic label.
    pub min_support: f64,
    /// At least this many matching frames outside the run.
    pub min_support_frames: usize,
    /// Separate visits (runs of matching frames) of the colour outside its
    /// own run needed for it to be background on a dynamic label.
    pub min_runs: usize,
    /// Radius of the neighbourhood whose observations support a colour on
    /// a dynamic label (0 = the pixel alone): glints and leaves that visit a
    /// pixel rarely visit its neighbours too.
    pub neighbourhood: usize,
    /// Weight `λ` of the MRF clean-up's Potts term (0 = raw X84 decision).
    pub smoothness: f32,
    /// BP iterations of the clean-up.
    pub smooth_iterations: usize,
    /// Divide out a per-frame, per-channel illumination gain first.
    pub flicker_compensation: bool,
    /// Largest frame count accepted (every frame is held in memory).
    pub max_frames: usize,
}

impl Default for StaticSegmentParams {
    fn default() -> Self {
        Self {
            confidence: 0.999,
            min_sigma: 4.0,
            max_sigma: 12.0,
            dynamic_kappa: 16.0,
            window: 16,
            run_gap: 3,
            min_support: 0.08,
            min_support_frames: 3,
            min_runs: 3,
            neighbourhood: 2,
            smoothness: 1.5,
            smooth_iterations: 15,
            flicker_compensation: false,
            max_frames: 2000,
        }
    }
}

impl StaticSegmentParams {
    /// The bounds of the settings, for a clip of `frames` frames
    /// (`usize::MAX` when not known yet): the only check of them.
    pub fn validate(&self, frames: usize) -> Result<(), PanoramaError> {
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return Err(PanoramaError::invalid(
                "confidence",
                "a value in (0, 1)",
                self.confidence,
            ));
        }
        if !(self.min_sigma > 0.0 && self.max_sigma >= self.min_sigma && self.max_sigma <= 255.0) {
            return Err(PanoramaError::invalid(
                "min_sigma/max_sigma",
                "0 < min_sigma ≤ max_sigma ≤ 255",
                format!("{}/{}", self.min_sigma, self.max_sigma),
            ));
        }
        if !(self.dynamic_kappa.is_finite() && self.dynamic_kappa >= 0.0) {
            return Err(PanoramaError::invalid(
                "dynamic_kappa",
                "a finite number ≥ 0",
                self.dynamic_kappa,
            ));
        }
        if !(2..=256).contains(&self.window) {
            return Err(PanoramaError::invalid("window", "2..=256", self.window));
        }
        if self.run_gap > 1000 {
            return Err(PanoramaError::invalid("run_gap", "≤ 1000", self.run_gap));
        }
        if !(self.min_support.is_finite() && (0.0..=1.0).contains(&self.min_support)) {
            return Err(PanoramaError::invalid(
                "min_support",
                "a value in [0, 1]",
                self.min_support,
            ));
        }
        if !(1..=10_000).contains(&self.min_support_frames) {
            return Err(PanoramaError::invalid(
                "min_support_frames",
                "1..=10000",
                self.min_support_frames,
            ));
        }
        if self.min_runs > 10_000 {
            return Err(PanoramaError::invalid("min_runs", "≤ 10000", self.min_runs));
        }
        if self.neighbourhood > 8 {
            return Err(PanoramaError::invalid(
                "neighbourhood",
                "0..=8",
                self.neighbourhood,
            ));
        }
        if !(self.smoothness.is_finite() && (0.0..=100.0).contains(&self.smoothness)) {
            return Err(PanoramaError::invalid(
                "smoothness",
                "0..=100",
                self.smoothness,
            ));
        }
        if self.smooth_iterations > 1000 {
            return Err(PanoramaError::invalid(
                "smooth_iterations",
                "≤ 1000",
                self.smooth_iterations,
            ));
        }
        if !(2..=100_000).contains(&self.max_frames) {
            return Err(PanoramaError::invalid(
                "max_frames",
                "2..=100000",
                self.max_frames,
            ));
        }
        if frames < 2 {
            return Err(PanoramaError::TooFewFrames {
                expected: 2,
                got: frames,
            });
        }
        if frames != usize::MAX && frames > self.max_frames {
            return Err(PanoramaError::invalid(
                "frames",
                format!("at most max_frames = {} frames", self.max_frames),
                frames,
            ));
        }
        Ok(())
    }
}

/// Masks of a static-camera clip.
#[derive(Debug, Clone)]
pub struct StaticSegmentation {
    /// Per frame, the foreground mask in frame pixels.
    pub masks: Vec<BinaryMask>,
    /// The static background (per-pixel temporal median after flicker compensation).
    pub background: Frame,
    /// Per frame, the per-channel gain divided out (1 without compensation).
    pub gains: Vec<[f32; 3]>,
    /// Per pixel, true where the κ window is dynamic (eq. 4.23).
    pub dynamic: BinaryMask,
    /// Fraction of κ windows that are dynamic.
    pub dynamic_fraction: f64,
    /// The χ²₃ threshold used.
    pub threshold: f64,
    /// Wall-clock seconds of the segmentation (not decoding).
    pub seconds: f64,
}

/// [`segment_static_frames`] over a frame source (decoded into memory once).
pub fn segment_static(
    source: &mut dyn FrameSource,
    params: &StaticSegmentParams,
    progress: &dyn Progress,
) -> Result<StaticSegmentation, PanoramaError> {
    let n = source.info().frame_count as usize;
    params.validate(n)?;
    let mut frames = Vec::with_capacity(n);
    for i in 0..n {
        if i % 16 == 0 {
            checkpoint(progress)?;
            progress.report("decode", 0.3 * i as f64 / n as f64, "reading frames");
        }
        frames.push(source.frame(i as u64)?);
    }
    segment_static_frames(&frames, params, progress)
}

/// Segment the actors of a static-camera clip held in memory (all frames of
/// one size; see the module docs). Returns the masks and the time it took.
pub fn segment_static_frames(
    frames: &[Frame],
    params: &StaticSegmentParams,
    progress: &dyn Progress,
) -> Result<StaticSegmentation, PanoramaError> {
    params.validate(frames.len())?;
    let (w, h) = frames[0].dimensions();
    if let Some(i) = frames.iter().position(|f| f.dimensions() != (w, h)) {
        return Err(PanoramaError::invalid(
            format!("frames[{i}]"),
            format!("{w}×{h}"),
            format!("{}×{}", frames[i].width(), frames[i].height()),
        ));
    }
    let t0 = Instant::now();
    let (w, h, n) = (w as usize, h as usize, frames.len());
    progress.report("segment", 0.3, "illumination and background");
    let (frames, gains): (std::borrow::Cow<[Frame]>, Vec<[f32; 3]>) = if params.flicker_compensation
    {
        let (f, g) = compensate_flicker(frames);
        (std::borrow::Cow::Owned(f), g)
    } else {
        (std::borrow::Cow::Borrowed(frames), vec![[1.0; 3]; n])
    };
    let raw: Vec<&[u8]> = frames.iter().map(|f| f.as_raw().as_slice()).collect();
    let series = PixelSeries::from_frames(&raw, w * h);
    // Per pixel: temporal median and MAD per channel (eq. 4.19).
    let stats: Vec<([u8; 3], [f32; 3])> = (0..w * h)
        .into_par_iter()
        .map(|j| {
            let mut bg = [0u8; 3];
            let mut mad = [0f32; 3];
            for c in 0..3 {
                let (m, d) = median_mad(&series.channel(j, c)[..n]);
                bg[c] = m;
                mad[c] = d as f32;
            }
            (bg, mad)
        })
        .collect();
    checkpoint(progress)?;
    let threshold = chi2_3_inv(params.confidence);
    let tau = threshold as f32;
    // κ windows (eq. 4.23).
    let s = params.window;
    let (nx, ny) = (w.div_ceil(s), h.div_ceil(s));
    let dyn_windows: Vec<bool> = (0..nx * ny)
        .map(|k| {
            let (wx, wy) = (k % nx, k / nx);
            let (mut sum, mut cnt) = (0f64, 0usize);
            for y in wy * s..((wy + 1) * s).min(h) {
                for x in wx * s..((wx + 1) * s).min(w) {
                    let m = stats[y * w + x].1;
                    sum += ((m[0] + m[1] + m[2]) / 3.0) as f64;
                    cnt += 1;
                }
            }
            (sum / cnt.max(1) as f64).powi(2) > params.dynamic_kappa as f64
        })
        .collect();
    let dynamic = BinaryMask::from_fn(w, h, |x, y| dyn_windows[(y / s) * nx + x / s]);
    let sigma: Vec<[f32; 3]> = stats
        .iter()
        .map(|(_, m)| m.map(|v| (1.4826 * v).clamp(params.min_sigma, params.max_sigma)))
        .collect();
    let support = params
        .min_support_frames
        .max((params.min_support * n as f64).ceil() as usize);
    // Per pixel and frame, the statistic (X84, then the multi-modal test on
    // dynamic labels), pixel-major.
    progress.report("segment", 0.5, "per-pixel colour distributions");
    let bg: Vec<[u8; 3]> = stats.iter().map(|(b, _)| *b).collect();
    let test = ModeTest {
        tau,
        run_gap: params.run_gap,
        support,
        min_runs: params.min_runs,
        radius: params.neighbourhood,
    };
    let per_pixel = statistics(&series, w, &bg, &sigma, &dynamic, &test);
    drop(series);
    // The candidates `s > τ` of every frame, bit-packed by rows and built in
    // one pixel-major pass: word `i` of row `y` of frame `t` is
    // `cand[(y · wpr + i) · n + t]`. The clean-up reads the statistic only
    // inside the grown candidates, straight from the pixel-major series.
    let wpr = PackedMask::words_per_row(w);
    let mut cand = vec![0u64; h * wpr * n];
    cand.par_chunks_mut(wpr * n)
        .zip(per_pixel.par_chunks(w * n))
        .for_each(|(words, row)| {
            for (x, v) in row.chunks_exact(n).enumerate() {
                let (words, bit) = (&mut words[(x / 64) * n..(x / 64 + 1) * n], x % 64);
                for (word, &s) in words.iter_mut().zip(v) {
                    *word |= u64::from(s > tau) << bit;
                }
            }
        });
    checkpoint(progress)?;
    progress.report("segment", 0.8, "MRF clean-up");
    let masks: Vec<BinaryMask> = (0..n)
        .into_par_iter()
        .map(|t| {
            let frame_cand = PackedMask::from_fn(w, h, |y, i| cand[(y * wpr + i) * n + t]);
            if params.smoothness > 0.0 {
                smooth_candidates(
                    &frame_cand,
                    |j| Some(per_pixel[j * n + t]),
                    raw[t],
                    tau,
                    params.smoothness,
                    params.smooth_iterations,
                )
            } else {
                Ok(frame_cand.to_mask())
            }
        })
        .collect::<Result<_, _>>()?;
    let bgraw: Vec<u8> = stats.iter().flat_map(|(b, _)| *b).collect();
    let background = Frame::from_raw(w as u32, h as u32, bgraw)
        .unwrap_or_else(|| Frame::new(w as u32, h as u32));
    progress.report("segment", 1.0, "done");
    Ok(StaticSegmentation {
        masks,
        background,
        gains,
        dynamic_fraction: dyn_windows.iter().filter(|d| **d).count() as f64
            / dyn_windows.len().max(1) as f64,
        dynamic,
        threshold,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Per-frame, per-channel gains against the per-pixel temporal median
/// (median of the ratios over pixels bright enough to measure), and the
/// frames with the gains divided out.
fn compensate_flicker(frames: &[Frame]) -> (Vec<Frame>, Vec<[f32; 3]>) {
    use rayon::prelude::*;
    let n = frames.len();
    let raw: Vec<&[u8]> = frames.iter().map(|f| f.as_raw().as_slice()).collect();
    let len = raw[0].len();
    // Temporal median of a subsample of the pixels (every 7th value).
    let idx: Vec<usize> = (0..len).step_by(7).collect();
    let med: Vec<u8> = idx
        .par_iter()
        .map(|&k| {
            let mut v: Vec<u8> = raw.iter().map(|r| r[k]).collect();
            let mid = v.len() / 2;
            *v.select_nth_unstable(mid).1
        })
        .collect();
    let gains: Vec<[f32; 3]> = raw
        .par_iter()
        .map(|r| {
            let mut ratios: [Vec<f32>; 3] = [Vec::new(), Vec::new(), Vec::new()];
            for (j, &k) in idx.iter().enumerate() {
                let m = med[j];
                if (24..=240).contains(&m) && r[k] < 250 {
                    ratios[k % 3].push(r[k] as f32 / m as f32);
                }
            }
            ratios.map(|mut v| {
                if v.len() < 16 {
                    return 1.0;
                }
                let mid = v.len() / 2;
                *v.select_nth_unstable_by(mid, f32::total_cmp).1
            })
        })
        .collect();
    let out = frames
        .par_iter()
        .zip(&gains)
        .map(|(f, g)| {
            if g.iter().all(|&v| (v - 1.0).abs() < 0.005) {
                return f.clone();
            }
            let mut o = f.clone();
            for (k, v) in o.iter_mut().enumerate() {
                *v = (*v as f32 / g[k % 3]).round().clamp(0.0, 255.0) as u8;
            }
            o
        })
        .collect();
    let _ = n;
    (out, gains)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accuracy::fg_f1;
    use vsynth_core::NoProgress;
    use vsynth_scenes::dynamic_bg::{render, DynamicBgParams, DynamicBgScene};

    fn scene(flicker: f64) -> DynamicBgScene {
        render(&DynamicBgParams {
            width: 160,
            height: 90,
            frames: 48,
            flicker,
            ..DynamicBgParams::default()
        })
        .unwrap()
    }

    /// False positives per dynamic-background pixel and frame.
    fn dynamic_fp_rate(seg: &StaticSegmentation, s: &DynamicBgScene) -> f64 {
        let (mut fp, mut n) = (0usize, 0usize);
        for (e, t) in seg.masks.iter().zip(&s.fg_masks) {
            for ((a, b), d) in e.data.iter().zip(&t.data).zip(&s.dynamic_mask.data) {
                if *d && !*b {
                    n += 1;
                    fp += usize::from(*a);
                }
            }
        }
        fp as f64 / n.max(1) as f64
    }

    #[test]
    fn walkers_in_front_of_waving_foliage_and_water_are_found_and_the_background_is_not() {
        let s = scene(0.0);
        let seg =
            segment_static_frames(&s.frames, &StaticSegmentParams::default(), &NoProgress).unwrap();
        let f1 = fg_f1(&seg.masks, &s.fg_masks);
        let fp = dynamic_fp_rate(&seg, &s);
        assert!(f1 > 0.95, "F1 {f1}");
        assert!(fp < 0.01, "dynamic false positives {fp}");
        // The foliage and the water are dynamic labels (eq. 4.23), the wall is not.
        assert!(seg.dynamic.get(20, 40) && seg.dynamic.get(80, 62));
        assert!(!seg.dynamic.get(150, 30));
        // The X84 rule alone (every label static) marks the moving background.
        let x84 = StaticSegmentParams {
            dynamic_kappa: f32::MAX,
            ..StaticSegmentParams::default()
        };
        let plain = segment_static_frames(&s.frames, &x84, &NoProgress).unwrap();
        let fp_plain = dynamic_fp_rate(&plain, &s);
        let f1_plain = fg_f1(&plain.masks, &s.fg_masks);
        eprintln!("F1 {f1} vs {f1_plain}, fp {fp} vs {fp_plain}");
        assert!(fp_plain > 3.0 * fp, "{fp_plain} vs {fp}");
        assert!(f1_plain < f1 - 0.03, "{f1_plain} vs {f1}");
    }

    #[test]
    fn flicker_gains_are_estimated_and_flicker_does_not_break_the_segmentation() {
        let s = scene(0.15);
        let comp = StaticSegmentParams {
            flicker_compensation: true,
            ..StaticSegmentParams::default()
        };
        let on = segment_static_frames(&s.frames, &comp, &NoProgress).unwrap();
        // The estimated gains follow the rendered ones up to a common factor.
        let ratio = |i: usize| on.gains[i][1] as f64 / s.gains[i];
        for i in 0..s.frames.len() {
            assert!((ratio(i) / ratio(0) - 1.0).abs() < 0.02, "frame {i}");
        }
        let raw =
            segment_static_frames(&s.frames, &StaticSegmentParams::default(), &NoProgress).unwrap();
        let (f_on, f_off) = (
            fg_f1(&on.masks, &s.fg_masks),
            fg_f1(&raw.masks, &s.fg_masks),
        );
        eprintln!("F1 {f_on} with the compensation, {f_off} without");
        assert!(f_on > 0.95 && f_off > 0.95, "{f_on} vs {f_off}");
    }

    #[test]
    fn bad_settings_and_mixed_frame_sizes_are_errors() {
        let f = Frame::new(32, 32);
        let p = StaticSegmentParams::default();
        for (bad, field) in [
            (
                StaticSegmentParams {
                    confidence: 1.0,
                    ..p.clone()
                },
                "confidence",
            ),
            (
                StaticSegmentParams {
                    neighbourhood: 9,
                    ..p.clone()
                },
                "neighbourhood",
            ),
            (
                StaticSegmentParams {
                    min_support: 2.0,
                    ..p.clone()
                },
                "min_support",
            ),
        ] {
            let e = segment_static_frames(&[f.clone(), f.clone()], &bad, &NoProgress).unwrap_err();
            assert!(
                matches!(&e, PanoramaError::InvalidInput { field: got, .. } if got == field),
                "{e}"
            );
        }
        let e =
            segment_static_frames(&[f.clone(), Frame::new(16, 32)], &p, &NoProgress).unwrap_err();
        assert!(e.to_string().contains("frames[1]"), "{e}");
        assert!(matches!(
            segment_static_frames(std::slice::from_ref(&f), &p, &NoProgress),
            Err(PanoramaError::TooFewFrames { .. })
        ));
    }
}
