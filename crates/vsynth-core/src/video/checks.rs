//! Input checks that warn before a user wastes an afternoon (issue #16): scene
//! cuts, a moving camera (the traffic pipeline, thesis §2.3.1, and the temporal
//! median background, §2.3.1.1, assume a static one), too few frames for a
//! reliable median, and, for panorama registration (§4.3.2), no camera motion
//! at all. One detector each, shared by every pipeline.
//!
//! Both detectors work on small grey thumbnails (the luma halved until at most
//! [`InputCheckParams::thumb_width`] wide):
//! * **Scene cut** at frame `t`: the motion-compensated difference of thumbnails
//!   `t − 1` and `t` (the least mean absolute difference over small shifts, on
//!   half-size thumbnails) is at least `cut_min_difference` and `cut_ratio`
//!   times the median of all examined consecutive pairs (so panning, steady
//!   motion or noise does not count).
//! * **Camera motion** at `motion_pairs` frames `t` spread over the clip: the
//!   best integer shift (|dx|, |dy| ≤ `max_shift`) of thumbnail `t` onto `t + 1`
//!   explains the change markedly better than no shift, or more than
//!   `changed_fraction` of the pixels changed between `t` and `t + motion_gap`
//!   (a zoom, a fast pan). Moving objects over a static background change a
//!   minority of pixels and are best explained by no shift. The camera moves
//!   when most examined frames say so.

use serde::{Deserialize, Serialize};

use super::FrameSource;
use crate::background::MedianParams;
use crate::imgproc::pyramid::downsample;
use crate::imgproc::Plane;
use crate::progress::checkpoint;
use crate::{CoreError, Progress};

/// Settings of the input checks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InputCheckParams {
    /// Thumbnails are at most this wide (pixels).
    pub thumb_width: usize,
    /// Most consecutive frame pairs examined for cuts (spread evenly; every pair when the
    /// clip is shorter).
    pub max_cut_pairs: usize,
    /// Largest shift (half-size thumbnail pixels) compensated before comparing frames for cuts.
    pub cut_max_shift: usize,
    /// Smallest mean absolute thumbnail difference (0..1) of a cut.
    pub cut_min_difference: f64,
    /// A cut's difference is at least this many times the median pair difference.
    pub cut_ratio: f64,
    /// Frame pairs examined for camera motion.
    pub motion_pairs: usize,
    /// Frames between the two frames of a motion pair.
    pub motion_gap: u64,
    /// Largest shift tried, in thumbnail pixels.
    pub max_shift: usize,
    /// A pair moves when the best shift leaves at most this fraction of the unshifted difference.
    pub shift_gain: f64,
    /// ...or when more than this fraction of the pixels changed (by more than 6 % of full
    /// scale) over `motion_gap` frames.
    pub changed_fraction: f64,
    /// Fewest frames the temporal median should see to be reliable.
    pub min_median_frames: u64,
}

impl Default for InputCheckParams {
    fn default() -> Self {
        Self {
            thumb_width: 96,
            max_cut_pairs: 400,
            cut_max_shift: 3,
            cut_min_difference: 0.06,
            cut_ratio: 4.0,
            motion_pairs: 9,
            motion_gap: 4,
            max_shift: 6,
            shift_gain: 0.75,
            changed_fraction: 0.25,
            min_median_frames: 15,
        }
    }
}

impl InputCheckParams {
    /// Check the settings.
    pub fn validate(&self) -> Result<(), CoreError> {
        let bad =
            |field: &str, expected: &str, got: String| CoreError::invalid(field, expected, got);
        if !(8..=1024).contains(&self.thumb_width) {
            return Err(bad("thumb_width", "8..=1024", self.thumb_width.to_string()));
        }
        if self.max_cut_pairs > 100_000 || self.motion_pairs > 10_000 {
            return Err(bad(
                "max_cut_pairs/motion_pairs",
                "at most 100000 / 10000",
                format!("{} / {}", self.max_cut_pairs, self.motion_pairs),
            ));
        }
        if self.motion_gap == 0 || self.max_shift > 64 || self.cut_max_shift > 64 {
            return Err(bad(
                "motion_gap/max_shift",
                "a gap >= 1 and a shift <= 64",
                format!("{} / {}", self.motion_gap, self.max_shift),
            ));
        }
        for (name, v) in [
            ("cut_min_difference", self.cut_min_difference),
            ("cut_ratio", self.cut_ratio),
            ("shift_gain", self.shift_gain),
            ("changed_fraction", self.changed_fraction),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(name, "a finite number >= 0", v.to_string()));
            }
        }
        Ok(())
    }
}

/// What [`camera_motion`] found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraMotion {
    /// Pairs examined.
    pub pairs: usize,
    /// Pairs that showed camera motion.
    pub moving_pairs: usize,
    /// Median best shift over the pairs, in source pixels per frame.
    pub median_shift_px_per_frame: f64,
}

impl CameraMotion {
    /// True when most examined pairs show camera motion.
    pub fn is_moving(&self) -> bool {
        self.pairs > 0 && 2 * self.moving_pairs > self.pairs
    }
}

/// A grey thumbnail of frame `index` and its scale (source pixels per thumbnail pixel).
fn thumb(
    source: &mut dyn FrameSource,
    index: u64,
    max_w: usize,
) -> Result<(Plane, f64), CoreError> {
    let mut p = Plane::luma(&source.frame(index)?);
    let w0 = p.width as f64;
    while p.width > max_w && p.height > 8 {
        p = downsample(&p);
    }
    let scale = w0 / p.width as f64;
    Ok((p, scale))
}

/// Mean absolute difference of `a` shifted by `(dx, dy)` against `b`, over the overlap,
/// and the fraction of overlap pixels differing by more than `0.06`.
fn shifted_difference(a: &Plane, b: &Plane, dx: isize, dy: isize) -> (f64, f64) {
    let (w, h) = (
        a.width.min(b.width) as isize,
        a.height.min(b.height) as isize,
    );
    let (mut sum, mut changed, mut n) = (0.0f64, 0usize, 0usize);
    for y in dy.max(0)..(h + dy.min(0)) {
        for x in dx.max(0)..(w + dx.min(0)) {
            let d = (a.get((x - dx) as usize, (y - dy) as usize) - b.get(x as usize, y as usize))
                .abs() as f64;
            sum += d;
            changed += usize::from(d > 0.06);
            n += 1;
        }
    }
    if n == 0 {
        (f64::INFINITY, 1.0)
    } else {
        (sum / n as f64, changed as f64 / n as f64)
    }
}

/// The least [`shifted_difference`] of `a` onto `b` over shifts up to `r`: the
/// difference and the shift.
fn best_shift(a: &Plane, b: &Plane, r: usize) -> (f64, isize, isize) {
    let r = r as isize;
    let mut best = (shifted_difference(a, b, 0, 0).0, 0, 0);
    for dy in -r..=r {
        for dx in -r..=r {
            if (dx, dy) != (0, 0) {
                let d = shifted_difference(a, b, dx, dy).0;
                if d < best.0 {
                    best = (d, dx, dy);
                }
            }
        }
    }
    best
}

/// Frames `t` where a new shot starts (a cut between `t − 1` and `t`).
pub fn scene_cuts(
    source: &mut dyn FrameSource,
    params: &InputCheckParams,
    progress: &dyn Progress,
) -> Result<Vec<u64>, CoreError> {
    params.validate()?;
    let n = source.info().frame_count;
    if n < 2 || params.max_cut_pairs == 0 {
        return Ok(Vec::new());
    }
    let pairs = (n - 1).min(params.max_cut_pairs as u64);
    let mut diffs: Vec<(u64, f64)> = Vec::with_capacity(pairs as usize);
    let mut prev: Option<(u64, Plane)> = None;
    let tw = (params.thumb_width / 2).max(8);
    for i in 0..pairs {
        checkpoint(progress)?;
        // Pair i ends at frame t (evenly spread over 1..n).
        let t = 1 + i * (n - 1) / pairs;
        let a = match prev.take() {
            Some((f, p)) if f == t - 1 => p,
            _ => thumb(source, t - 1, tw)?.0,
        };
        let b = thumb(source, t, tw)?.0;
        diffs.push((t, best_shift(&a, &b, params.cut_max_shift).0));
        prev = Some((t, b));
        progress.report("checks: scene cuts", (i + 1) as f64 / pairs as f64, "");
    }
    let mut sorted: Vec<f64> = diffs.iter().map(|d| d.1).collect();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    Ok(diffs
        .into_iter()
        .filter(|&(_, d)| d >= params.cut_min_difference && d >= params.cut_ratio * median)
        .map(|(t, _)| t)
        .collect())
}

/// Whether the camera moves (see the module docs), from pairs of frames spread over the clip.
pub fn camera_motion(
    source: &mut dyn FrameSource,
    params: &InputCheckParams,
    progress: &dyn Progress,
) -> Result<CameraMotion, CoreError> {
    params.validate()?;
    let n = source.info().frame_count;
    let gap = params.motion_gap.min(n.saturating_sub(1));
    if gap == 0 || params.motion_pairs == 0 {
        return Ok(CameraMotion {
            pairs: 0,
            moving_pairs: 0,
            median_shift_px_per_frame: 0.0,
        });
    }
    let starts = n - gap;
    let count = (params.motion_pairs as u64).min(starts);
    let (mut moving, mut shifts) = (0usize, Vec::with_capacity(count as usize));
    for i in 0..count {
        checkpoint(progress)?;
        let t = (2 * i + 1) * starts / (2 * count);
        let (a, scale) = thumb(source, t, params.thumb_width)?;
        let (next, _) = thumb(source, t + 1, params.thumb_width)?;
        let still = shifted_difference(&a, &next, 0, 0).0;
        let best = best_shift(&a, &next, params.max_shift);
        let changed = if gap > 1 {
            let (b, _) = thumb(source, t + gap, params.thumb_width)?;
            shifted_difference(&a, &b, 0, 0).1
        } else {
            shifted_difference(&a, &next, 0, 0).1
        };
        let shifted = (best.1, best.2) != (0, 0) && best.0 <= params.shift_gain * still;
        if shifted || changed > params.changed_fraction {
            moving += 1;
        }
        let len = ((best.1 * best.1 + best.2 * best.2) as f64).sqrt();
        shifts.push(if shifted { len * scale } else { 0.0 });
        progress.report("checks: camera motion", (i + 1) as f64 / count as f64, "");
    }
    shifts.sort_by(f64::total_cmp);
    Ok(CameraMotion {
        pairs: count as usize,
        moving_pairs: moving,
        median_shift_px_per_frame: shifts.get(shifts.len() / 2).copied().unwrap_or(0.0),
    })
}

/// The warning for a temporal median over too few frames, if it is one.
pub fn median_frames_warning(
    frame_count: u64,
    median: &MedianParams,
    params: &InputCheckParams,
) -> Option<String> {
    let used = frame_count.div_ceil(median.step.max(1));
    let used = median.max_frames.map_or(used, |m| used.min(m));
    (used < params.min_median_frames).then(|| {
        format!(
            "the background median sees only {used} frames (at least {} are advised): anything present in half of them stays in the background",
            params.min_median_frames
        )
    })
}

/// The warnings of a pipeline that assumes a static camera and one shot: scene cuts
/// and a moving camera.
pub fn static_camera_warnings(
    source: &mut dyn FrameSource,
    params: &InputCheckParams,
    progress: &dyn Progress,
) -> Result<Vec<String>, CoreError> {
    let mut out = Vec::new();
    let cuts = scene_cuts(source, params, progress)?;
    if !cuts.is_empty() {
        let list: Vec<String> = cuts.iter().take(10).map(|c| c.to_string()).collect();
        out.push(format!(
            "the video has {} scene cut(s) (a new shot starts at frame {}{}); this pipeline assumes one shot from a static camera: trim the video to one shot",
            cuts.len(),
            list.join(", "),
            if cuts.len() > 10 { ", ..." } else { "" }
        ));
    }
    let m = camera_motion(source, params, progress)?;
    if m.is_moving() {
        out.push(format!(
            "the camera seems to move ({} of {} frame pairs spread over the clip, median shift {:.1} px/frame); this pipeline assumes a static camera (use the panorama pipeline for a moving one)",
            m.moving_pairs, m.pairs, m.median_shift_px_per_frame
        ));
    }
    Ok(out)
}

/// The warning of a pipeline that needs camera motion (panorama registration), if any.
pub fn moving_camera_warning(
    source: &mut dyn FrameSource,
    params: &InputCheckParams,
    progress: &dyn Progress,
) -> Result<Option<String>, CoreError> {
    let m = camera_motion(source, params, progress)?;
    Ok((m.pairs > 0 && m.moving_pairs == 0).then(|| {
        format!(
            "no camera motion found in {} frame pairs spread over the clip: a panorama of a static camera is just its background (background.median does that directly)",
            m.pairs
        )
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::video::MemorySource;
    use crate::{Frame, NoProgress};

    /// A smooth texture of seed `seed` at world point (x, y), 0..255.
    fn texture(seed: u64, x: f64, y: f64) -> u8 {
        let s = seed as f64 * 1.7;
        let v = (x * 0.11 + s).sin() * (y * 0.07 - s).cos()
            + 0.6 * (x * 0.031 + y * 0.047 + 2.0 * s).sin()
            + 0.4 * ((x - y) * 0.19 + s).cos();
        (128.0 + 50.0 * v).clamp(0.0, 255.0) as u8
    }

    /// `n` frames of 160×120 looking at world offset `pan(t)`, with a 20×14 box
    /// crossing at 3 px/frame, from texture `seed(t)`.
    fn clip(n: u64, pan: impl Fn(u64) -> (f64, f64), seed: impl Fn(u64) -> u64) -> MemorySource {
        let frames: Vec<Frame> = (0..n)
            .map(|t| {
                let (ox, oy) = pan(t);
                let bx = ((3 * t) % 160) as u32;
                image::RgbImage::from_fn(160, 120, |x, y| {
                    let inside = (bx..bx + 20).contains(&x) && (60..74).contains(&y);
                    let v = if inside {
                        30
                    } else {
                        texture(seed(t), x as f64 + ox, y as f64 + oy)
                    };
                    image::Rgb([v, v, v])
                })
            })
            .collect();
        MemorySource::new(frames, 25.0).unwrap()
    }

    #[test]
    fn a_cut_between_two_shots_is_found_at_the_first_frame_of_the_second() {
        let mut src = clip(40, |_| (0.0, 0.0), |t| if t < 23 { 1 } else { 2 });
        let p = InputCheckParams::default();
        assert_eq!(scene_cuts(&mut src, &p, &NoProgress).unwrap(), vec![23]);
    }

    #[test]
    fn one_shot_with_a_moving_object_or_a_steady_pan_has_no_cut() {
        let p = InputCheckParams::default();
        let mut still = clip(40, |_| (0.0, 0.0), |_| 1);
        assert!(scene_cuts(&mut still, &p, &NoProgress).unwrap().is_empty());
        let mut pan = clip(40, |t| (2.0 * t as f64, 0.5 * t as f64), |_| 1);
        assert!(scene_cuts(&mut pan, &p, &NoProgress).unwrap().is_empty());
    }

    #[test]
    fn a_panning_camera_is_moving_and_a_static_one_with_traffic_is_not() {
        let p = InputCheckParams::default();
        let mut pan = clip(40, |t| (1.5 * t as f64, 0.0), |_| 1);
        let m = camera_motion(&mut pan, &p, &NoProgress).unwrap();
        assert!(m.is_moving(), "{m:?}");
        assert!((m.median_shift_px_per_frame - 1.5).abs() < 0.6, "{m:?}");
        let mut still = clip(40, |_| (0.0, 0.0), |_| 1);
        let m = camera_motion(&mut still, &p, &NoProgress).unwrap();
        assert!(!m.is_moving() && m.moving_pairs == 0, "{m:?}");
        // The warnings follow: a static pipeline warns on the pan, panorama on the still.
        assert_eq!(
            static_camera_warnings(&mut pan, &p, &NoProgress)
                .unwrap()
                .len(),
            1
        );
        assert!(static_camera_warnings(&mut still, &p, &NoProgress)
            .unwrap()
            .is_empty());
        assert!(moving_camera_warning(&mut still, &p, &NoProgress)
            .unwrap()
            .is_some());
        assert!(moving_camera_warning(&mut pan, &p, &NoProgress)
            .unwrap()
            .is_none());
    }

    #[test]
    fn a_median_over_few_frames_is_warned_about_and_one_over_many_is_not() {
        let p = InputCheckParams::default();
        let m = MedianParams::default();
        assert!(median_frames_warning(8, &m, &p)
            .unwrap()
            .contains("only 8 frames"));
        assert!(median_frames_warning(300, &m, &p).is_none());
        let sparse = MedianParams {
            max_frames: Some(10),
            ..MedianParams::default()
        };
        assert!(median_frames_warning(300, &sparse, &p).is_some());
    }
}
