//! Automatic annotation proposals (the "automatic technique" thesis §2.3.1.3
//! anticipates): background difference → shadow-aware foreground masks,
//! cleaned by morphology → connected components → tracked across frames by
//! box overlap → per track five keyframes (early to late) with a window
//! around vehicle and shadow and a Douglas–Peucker-simplified traced contour
//! as the mask polygon, ranked by isolation from other vehicles (weighted by
//! track length). The output
//! annotations are valid [`crate::analyze`] input: every proposal passes the
//! checks analysis makes ([`crate::analyze::fit_trajectory`], the same code),
//! repaired by leaving out keyframes when needed, and proposals whose window
//! does not move (static structures: posts, facades) are dropped; each drop is
//! a warning on the `progress` handle.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vsynth_core::background::{temporal_median, MedianParams};
use vsynth_core::geometry::{
    close, connected_components, convex_hull, douglas_peucker, open, self_intersects,
    trace_outer_contour, BinaryMask, Point,
};
use vsynth_core::progress::SubProgress;
use vsynth_core::video::FrameSource;
use vsynth_core::{Frame, Progress};

use crate::analyze::{fit_trajectory, AnalyzeParams};
use crate::annotation::{validate_annotations, Keyframe, Rect, VehicleAnnotation};
use crate::occlusion::ssd;
use crate::TrafficError;
use vsynth_core::progress::checkpoint;

/// Parameters of [`propose`].
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProposeParams {
    #[cfg_attr(feature = "schema", schema(default))]
    pub background: MedianParams,
    /// Foreground threshold on the per-pixel sum of squared RGB differences (0..1 scale).
    pub threshold: f64,
    /// Examine every `step`-th frame.
    pub step: u64,
    /// Shadow pixels: every channel ratio to the background within this range...
    pub shadow_ratio: [f64; 2],
    /// ...and channel ratios differing by at most this much (grey darkening).
    pub shadow_chroma_tol: f64,
    /// Opening radius (removes noise and interlacing specks).
    pub open_radius: usize,
    /// Closing radius (joins vehicle parts).
    pub close_radius: usize,
    /// Smallest vehicle blob in pixels.
    pub min_area: usize,
    /// Shortest track (observations) that yields a proposal.
    pub min_track_len: usize,
    /// Window margin around vehicle and shadow, as a fraction of the box size.
    pub margin: f64,
    /// Douglas–Peucker tolerance (pixels) for the mask polygons.
    pub simplify_eps: f64,
    /// Most proposals returned.
    pub max_proposals: usize,
    /// Videos wider than this are analysed at this width (decoder-side area
    /// scaling) and the proposals scaled back: vehicles are tens of pixels
    /// wide at any camera resolution, and a 1080p clip costs a ninth of the
    /// work. Pixel-sized settings (`min_area`, `simplify_eps`) keep their
    /// full-resolution meaning. 0 = always full resolution.
    pub max_analysis_width: u32,
}

impl Default for ProposeParams {
    fn default() -> Self {
        Self {
            background: MedianParams::default(),
            threshold: 0.02,
            step: 1,
            shadow_ratio: [0.3, 0.92],
            shadow_chroma_tol: 0.08,
            open_radius: 1,
            close_radius: 2,
            min_area: 80,
            min_track_len: 8,
            margin: 0.12,
            simplify_eps: 1.2,
            max_proposals: 20,
            max_analysis_width: 640,
        }
    }
}

/// One proposed vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Proposal {
    pub annotation: VehicleAnnotation,
    /// Fraction of the track's frames with no other blob touching its window (1 = isolated).
    pub isolation: f64,
    /// Number of observations in the track.
    pub track_len: usize,
    /// Ranking score: isolation times track completeness (`min(track_len, 60) / 60`).
    pub score: f64,
    pub first_frame: u64,
    pub last_frame: u64,
}

#[derive(Clone)]
struct Obs {
    frame: u64,
    body: (usize, usize, usize, usize),
    full: (usize, usize, usize, usize),
    poly: Vec<Point>,
    border: bool,
    crowded: bool,
}

struct Track {
    obs: Vec<Obs>,
    last_seen: u64,
    open: bool,
}

fn box_iou(a: (usize, usize, usize, usize), b: (usize, usize, usize, usize)) -> f64 {
    let ix = (a.2.min(b.2) as f64 - a.0.max(b.0) as f64 + 1.0).max(0.0);
    let iy = (a.3.min(b.3) as f64 - a.1.max(b.1) as f64 + 1.0).max(0.0);
    let area = |r: (usize, usize, usize, usize)| ((r.2 - r.0 + 1) * (r.3 - r.1 + 1)) as f64;
    let i = ix * iy;
    i / (area(a) + area(b) - i)
}

/// Propose annotations: temporal-median background, then [`propose_with_background`].
pub fn propose(
    source: &mut dyn FrameSource,
    params: &ProposeParams,
    progress: &dyn Progress,
) -> Result<Vec<Proposal>, TrafficError> {
    params.validate()?;
    let (w, h) = (source.info().width, source.info().height);
    let max_w = params.max_analysis_width;
    if max_w > 0 && w > max_w {
        let s = f64::from(max_w) / f64::from(w);
        let small_h = ((f64::from(h) * s).round() as u32).max(1);
        let mut small = vsynth_core::video::resized(source, max_w, small_h);
        let scaled = ProposeParams {
            min_area: ((params.min_area as f64 * s * s).round() as usize).max(1),
            simplify_eps: params.simplify_eps * s,
            max_analysis_width: 0,
            ..params.clone()
        };
        let bg = temporal_median(
            small.as_mut(),
            &scaled.background,
            &SubProgress::new(progress, 0.0, 0.3),
        )?;
        return propose_at(
            small.as_mut(),
            &bg,
            &scaled,
            Some((w, h)),
            &SubProgress::new(progress, 0.3, 1.0),
        );
    }
    let bg = temporal_median(
        source,
        &params.background,
        &SubProgress::new(progress, 0.0, 0.3),
    )?;
    propose_at(
        source,
        &bg,
        params,
        None,
        &SubProgress::new(progress, 0.3, 1.0),
    )
}

/// A proposal found at reduced resolution, in full-resolution pixels
/// (pixel centres map to pixel centres; windows stay inside the frame).
fn scale_proposal(mut p: Proposal, sx: f64, sy: f64, w: u32, h: u32) -> Proposal {
    let map = |v: f64, s: f64, max: u32| ((v + 0.5) * s - 0.5).clamp(-0.5, f64::from(max) - 0.5);
    for k in &mut p.annotation.keyframes {
        k.window = Rect::new(
            map(k.window.x0, sx, w),
            map(k.window.y0, sy, h),
            map(k.window.x1, sx, w),
            map(k.window.y1, sy, h),
        );
        for pt in &mut k.mask {
            *pt = [map(pt[0], sx, w), map(pt[1], sy, h)];
        }
    }
    p
}

/// Largest morphology radius (pixels): a vehicle mask is cleaned, not erased.
const MAX_MORPHOLOGY_RADIUS: usize = 64;

impl ProposeParams {
    /// Check every field's range (done by [`propose`] first; job adapters
    /// call it at submission).
    pub fn validate(&self) -> Result<(), TrafficError> {
        check(self)
    }
}

fn check(p: &ProposeParams) -> Result<(), TrafficError> {
    for (name, v) in [
        ("open_radius", p.open_radius),
        ("close_radius", p.close_radius),
    ] {
        if v > MAX_MORPHOLOGY_RADIUS {
            return Err(TrafficError::invalid(
                name,
                format!("0..={MAX_MORPHOLOGY_RADIUS}"),
                v,
            ));
        }
    }
    for (name, v) in [
        ("shadow_chroma_tol", p.shadow_chroma_tol),
        ("simplify_eps", p.simplify_eps),
        ("shadow_ratio[0]", p.shadow_ratio[0]),
        ("shadow_ratio[1]", p.shadow_ratio[1]),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(TrafficError::invalid(name, "a finite number >= 0", v));
        }
    }
    if p.background.step == 0 {
        return Err(TrafficError::invalid("background.step", "at least 1", 0));
    }
    if !(p.threshold.is_finite() && p.threshold > 0.0) {
        return Err(TrafficError::invalid(
            "threshold",
            "a positive number",
            p.threshold,
        ));
    }
    if p.step == 0 {
        return Err(TrafficError::invalid("step", "at least 1", 0));
    }
    if p.max_analysis_width != 0 && !(64..=8192).contains(&p.max_analysis_width) {
        return Err(TrafficError::invalid(
            "max_analysis_width",
            "0 (full resolution) or 64..=8192",
            p.max_analysis_width,
        ));
    }
    if p.min_track_len < 3 {
        return Err(TrafficError::invalid(
            "min_track_len",
            "at least 3",
            p.min_track_len,
        ));
    }
    if !(p.margin >= 0.0 && p.margin < 2.0) {
        return Err(TrafficError::invalid("margin", "0..2", p.margin));
    }
    Ok(())
}

/// Foreground (vehicle) and shadow masks of one frame.
fn masks(frame: &Frame, bg: &Frame, p: &ProposeParams) -> (BinaryMask, BinaryMask) {
    let (w, h) = (frame.width() as usize, frame.height() as usize);
    let mut body = BinaryMask::new(w, h, false);
    let mut all = BinaryMask::new(w, h, false);
    for (i, (a, b)) in frame.pixels().zip(bg.pixels()).enumerate() {
        if ssd(a, b) <= p.threshold {
            continue;
        }
        all.data[i] = true;
        let r: [f64; 3] = std::array::from_fn(|c| (a[c] as f64 + 1.0) / (b[c] as f64 + 1.0));
        let m = (r[0] + r[1] + r[2]) / 3.0;
        let shadow = r
            .iter()
            .all(|v| *v >= p.shadow_ratio[0] && *v <= p.shadow_ratio[1])
            && r.iter().all(|v| (v - m).abs() <= p.shadow_chroma_tol);
        body.data[i] = !shadow;
    }
    let body = close(&open(&body, p.open_radius), p.close_radius);
    let all = close(&open(&all, p.open_radius), p.close_radius);
    (body, all)
}

/// Propose annotations against a known background.
pub fn propose_with_background(
    source: &mut dyn FrameSource,
    bg: &Frame,
    params: &ProposeParams,
    progress: &dyn Progress,
) -> Result<Vec<Proposal>, TrafficError> {
    propose_at(source, bg, params, None, progress)
}

/// Proposals found on `source` (against `bg`), given in `full` resolution pixels when set
/// (the source is then a reduced copy), checked against what analysis accepts.
fn propose_at(
    source: &mut dyn FrameSource,
    bg: &Frame,
    params: &ProposeParams,
    full: Option<(u32, u32)>,
    progress: &dyn Progress,
) -> Result<Vec<Proposal>, TrafficError> {
    params.validate()?;
    let info = source.info().clone();
    if bg.dimensions() != (info.width, info.height) {
        return Err(TrafficError::invalid(
            "background",
            format!("{}x{}", info.width, info.height),
            format!("{}x{}", bg.width(), bg.height()),
        ));
    }
    let (w, h) = (info.width as usize, info.height as usize);
    let mut tracks: Vec<Track> = Vec::new();
    let frames: Vec<u64> = (0..info.frame_count)
        .step_by(params.step as usize)
        .collect();
    // Frames are read in order and observed in parallel batches; tracking is sequential.
    let batch = rayon::current_num_threads().max(1) * 2;
    for chunk in frames.chunks(batch) {
        let mut read = Vec::with_capacity(chunk.len());
        for &f in chunk {
            checkpoint(progress)?;
            read.push((f, source.frame(f)?));
        }
        let observed: Vec<(u64, Vec<Obs>)> = read
            .par_iter()
            .map(|(f, frame)| (*f, observe(frame, *f, bg, params, w, h)))
            .collect();
        drop(read);
        for (f, obs) in observed {
            associate(&mut tracks, obs, f, params);
        }
        let f = chunk[chunk.len() - 1];
        progress.report(
            "proposals: tracking",
            f as f64 / info.frame_count as f64,
            "",
        );
    }
    let (fw, fh) = full.unwrap_or((info.width, info.height));
    let (sx, sy) = (
        f64::from(fw) / f64::from(info.width),
        f64::from(fh) / f64::from(info.height),
    );
    let mut found: Vec<Proposal> = tracks
        .iter()
        .filter_map(|t| proposal_of(t, params, info.width, info.height))
        .map(|p| match full {
            Some(_) => scale_proposal(p, sx, sy, fw, fh),
            None => p,
        })
        .collect();
    found.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then(b.track_len.cmp(&a.track_len))
    });
    // In rank order, keep what analysis accepts until `max_proposals` are kept.
    let mut out = Vec::with_capacity(params.max_proposals.min(found.len()));
    for p in found {
        if out.len() == params.max_proposals {
            break;
        }
        match accepted(p, fw, fh, info.frame_count) {
            Ok(p) => out.push(p),
            Err(why) => progress.warn(&why),
        }
    }
    for (i, p) in out.iter_mut().enumerate() {
        p.annotation.id = Some(format!("proposal{i}"));
    }
    progress.report("proposals", 1.0, "done");
    Ok(out)
}

/// Smallest movement (pixels, and fraction of the window's size) of some window edge
/// between a proposal's first and last keyframes; below both it is a static structure.
const MIN_MOVE_PX: f64 = 3.0;
const MIN_MOVE_FRACTION: f64 = 0.2;

/// `p` as analysis accepts it (possibly with keyframes left out), or why it cannot be.
/// The checks are analysis's own: [`validate_annotations`] and [`fit_trajectory`] with
/// the default [`AnalyzeParams`].
fn accepted(mut p: Proposal, w: u32, h: u32, frame_count: u64) -> Result<Proposal, String> {
    let what = format!(
        "dropped a proposal over frames {}..{} (track of {} observations)",
        p.first_frame, p.last_frame, p.track_len
    );
    let kf = &p.annotation.keyframes;
    let (Some(a), Some(b)) = (kf.first(), kf.last()) else {
        return Err(format!("{what}: no keyframes"));
    };
    let size = (a.window.width() + a.window.height() + b.window.width() + b.window.height()) / 4.0;
    let moved = [
        b.window.x0 - a.window.x0,
        b.window.y0 - a.window.y0,
        b.window.x1 - a.window.x1,
        b.window.y1 - a.window.y1,
    ]
    .iter()
    .fold(0.0f64, |m, d| m.max(d.abs()));
    if moved < MIN_MOVE_PX.max(MIN_MOVE_FRACTION * size) {
        return Err(format!(
            "{what}: a static structure, not a vehicle (its window moves {moved:.1} px between frames {} and {})",
            a.frame, b.frame
        ));
    }
    let params = AnalyzeParams::default();
    let check = |v: &VehicleAnnotation| -> Result<(), TrafficError> {
        validate_annotations(std::slice::from_ref(v), w, h, frame_count)?;
        fit_trajectory(0, v, &params, frame_count).map(|_| ())
    };
    let first_error = match check(&p.annotation) {
        Ok(()) => return Ok(p),
        Err(e) => e,
    };
    // Repair: the largest subset of the keyframes (at least 3, widest span first) that passes.
    let n = kf.len();
    let mut subsets: Vec<Vec<usize>> = (1u32..(1 << n))
        .map(|m| (0..n).filter(|i| m & (1 << i) != 0).collect::<Vec<_>>())
        .filter(|s: &Vec<usize>| s.len() >= 3 && s.len() < n)
        .collect();
    let span = |s: &Vec<usize>| kf[s[s.len() - 1]].frame - kf[s[0]].frame;
    subsets.sort_by(|x, y| y.len().cmp(&x.len()).then(span(y).cmp(&span(x))));
    for s in subsets {
        let trial = VehicleAnnotation {
            keyframes: s.iter().map(|&i| kf[i].clone()).collect(),
            ..p.annotation.clone()
        };
        if check(&trial).is_ok() {
            p.annotation = trial;
            return Ok(p);
        }
    }
    Err(format!("{what}: analysis would refuse it ({first_error})"))
}

/// The vehicle blobs of frame `f`, with their crowding flags.
fn observe(
    frame: &Frame,
    f: u64,
    bg: &Frame,
    params: &ProposeParams,
    w: usize,
    h: usize,
) -> Vec<Obs> {
    let (body, all) = masks(frame, bg, params);
    let (_, comps) = connected_components(&body, true);
    let (all_labels, all_comps) = connected_components(&all, true);
    let blobs: Vec<_> = comps.iter().filter(|c| c.area >= params.min_area).collect();
    let mut obs: Vec<Obs> = Vec::with_capacity(blobs.len());
    for c in &blobs {
        let lab = all_labels[c.seed.1 * w + c.seed.0];
        let full = if lab > 0 {
            all_comps[lab as usize - 1].bbox
        } else {
            c.bbox
        };
        let full = (
            full.0.min(c.bbox.0),
            full.1.min(c.bbox.1),
            full.2.max(c.bbox.2),
            full.3.max(c.bbox.3),
        );
        let contour = trace_outer_contour(&body, c.seed);
        let mut poly = douglas_peucker(&contour, params.simplify_eps, true);
        if poly.len() < 3 || self_intersects(&poly) {
            poly = convex_hull(&contour);
        }
        let border = full.0 == 0 || full.1 == 0 || full.2 + 1 >= w || full.3 + 1 >= h;
        obs.push(Obs {
            frame: f,
            body: c.bbox,
            full,
            poly,
            border,
            crowded: false,
        });
    }
    // Crowding: another blob touches the margin-expanded full box.
    for i in 0..obs.len() {
        let b = obs[i].full;
        let mx = ((b.2 - b.0) as f64 * params.margin) as usize + 2;
        let my = ((b.3 - b.1) as f64 * params.margin) as usize + 2;
        let e = (
            b.0.saturating_sub(mx),
            b.1.saturating_sub(my),
            b.2 + mx,
            b.3 + my,
        );
        obs[i].crowded = obs
            .iter()
            .enumerate()
            .any(|(j, o)| j != i && box_iou(e, o.full) > 0.0);
    }
    obs
}

/// Extend the open tracks with frame `f`'s observations (greedy by box
/// overlap), start tracks for the rest, and close tracks not seen lately.
fn associate(tracks: &mut Vec<Track>, obs: Vec<Obs>, f: u64, params: &ProposeParams) {
    // Greedy association by box overlap with each open track's last observation.
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (ti, t) in tracks.iter().enumerate().filter(|(_, t)| t.open) {
        let last = t.obs.last().map(|o| o.full).unwrap_or((0, 0, 0, 0));
        for (oi, o) in obs.iter().enumerate() {
            let iou = box_iou(last, o.full);
            if iou > 0.05 {
                pairs.push((iou, ti, oi));
            }
        }
    }
    pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut used_t = vec![false; tracks.len()];
    let mut used_o = vec![false; obs.len()];
    for (_, ti, oi) in pairs {
        if !used_t[ti] && !used_o[oi] {
            used_t[ti] = true;
            used_o[oi] = true;
            tracks[ti].obs.push(obs[oi].clone());
            tracks[ti].last_seen = f;
        }
    }
    for (oi, o) in obs.into_iter().enumerate() {
        if !used_o[oi] {
            tracks.push(Track {
                obs: vec![o],
                last_seen: f,
                open: true,
            });
        }
    }
    for t in tracks.iter_mut() {
        if t.open && f.saturating_sub(t.last_seen) > 3 * params.step {
            t.open = false;
        }
    }
}

fn proposal_of(t: &Track, p: &ProposeParams, w: u32, h: u32) -> Option<Proposal> {
    if t.obs.len() < p.min_track_len {
        return None;
    }
    let cand: Vec<&Obs> = t
        .obs
        .iter()
        .filter(|o| !o.border && o.poly.len() >= 3 && !o.crowded)
        .collect();
    // Drop observations whose box size jumps against its neighbours (split or merged blobs,
    // partial occlusion): keyframes must follow the smooth growth of eq. 2.1.
    let dims = |o: &Obs| {
        (
            (o.full.2 - o.full.0 + 1) as f64,
            (o.full.3 - o.full.1 + 1) as f64,
        )
    };
    let ok: Vec<&Obs> = (0..cand.len())
        .filter(|&i| {
            let lo = i.saturating_sub(2);
            let hi = (i + 3).min(cand.len());
            let mut ws: Vec<f64> = (lo..hi).map(|j| dims(cand[j]).0).collect();
            let mut hs: Vec<f64> = (lo..hi).map(|j| dims(cand[j]).1).collect();
            ws.sort_by(|a, b| a.total_cmp(b));
            hs.sort_by(|a, b| a.total_cmp(b));
            let (mw, mh) = (ws[ws.len() / 2], hs[hs.len() / 2]);
            let (w0, h0) = dims(cand[i]);
            (w0 - mw).abs() <= 0.12 * mw + 1.0 && (h0 - mh).abs() <= 0.12 * mh + 1.0
        })
        .map(|i| cand[i])
        .collect();
    if ok.len() < 3 {
        return None;
    }
    // Five keyframes (early to late): the trajectory is then a least-squares fit,
    // robust to the pixel noise of automatic boxes.
    let n = ok.len() - 1;
    let mut picks: Vec<usize> = [0.1, 0.3, 0.5, 0.7, 0.9]
        .iter()
        .map(|f| (f * n as f64).round() as usize)
        .collect();
    picks.dedup();
    if picks.len() < 3 {
        return None;
    }
    let mut keyframes = Vec::new();
    for &i in &picks {
        let o = ok[i];
        let b = o.full;
        let mx = (b.2 - b.0 + 1) as f64 * p.margin + 1.0;
        let my = (b.3 - b.1 + 1) as f64 * p.margin + 1.0;
        let win = Rect::new(
            (b.0 as f64 - 0.5 - mx).max(-0.5),
            (b.1 as f64 - 0.5 - my).max(-0.5),
            (b.2 as f64 + 0.5 + mx).min(w as f64 - 0.5),
            (b.3 as f64 + 0.5 + my).min(h as f64 - 0.5),
        );
        let _ = o.body;
        keyframes.push(Keyframe {
            frame: o.frame,
            window: win,
            mask: o.poly.clone(),
        });
    }
    let isolation = t.obs.iter().filter(|o| !o.crowded).count() as f64 / t.obs.len() as f64;
    Some(Proposal {
        annotation: VehicleAnnotation {
            id: None,
            lane: None,
            keyframes,
        },
        isolation,
        score: isolation * (t.obs.len().min(60) as f64 / 60.0),
        track_len: t.obs.len(),
        first_frame: t.obs[0].frame,
        last_frame: t.obs[t.obs.len() - 1].frame,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A proposal whose windows follow `xs` (left edge per keyframe, 10 frames apart).
    fn moving(xs: &[f64]) -> Proposal {
        let keyframes = xs
            .iter()
            .enumerate()
            .map(|(i, &x)| Keyframe {
                frame: 10 + 10 * i as u64,
                window: Rect::new(x, 20.0 + 4.0 * i as f64, x + 30.0, 45.0 + 6.0 * i as f64),
                mask: vec![
                    [x + 3.0, 24.0 + 4.0 * i as f64],
                    [x + 27.0, 24.0 + 4.0 * i as f64],
                    [x + 27.0, 41.0 + 6.0 * i as f64],
                    [x + 3.0, 41.0 + 6.0 * i as f64],
                ],
            })
            .collect();
        Proposal {
            annotation: VehicleAnnotation {
                id: None,
                lane: None,
                keyframes,
            },
            isolation: 1.0,
            track_len: 40,
            score: 1.0,
            first_frame: 10,
            last_frame: 10 + 10 * (xs.len() as u64 - 1),
        }
    }

    #[test]
    fn a_proposal_analysis_accepts_is_kept_unchanged() {
        let p = moving(&[10.0, 20.0, 30.0, 40.0, 50.0]);
        assert_eq!(accepted(p.clone(), 200, 150, 100).unwrap(), p);
    }

    #[test]
    fn one_wild_keyframe_is_left_out_so_that_analysis_accepts_the_rest() {
        let p = moving(&[10.0, 20.0, 120.0, 40.0, 50.0]);
        let v = &p.annotation;
        assert!(fit_trajectory(0, v, &AnalyzeParams::default(), 100).is_err());
        let fixed = accepted(p.clone(), 200, 150, 100).unwrap();
        let frames: Vec<u64> = fixed.annotation.keyframes.iter().map(|k| k.frame).collect();
        assert_eq!(frames, vec![10, 20, 40, 50]);
        assert!(fit_trajectory(0, &fixed.annotation, &AnalyzeParams::default(), 100).is_ok());
    }

    #[test]
    fn a_proposal_no_keyframe_subset_can_fix_is_dropped_with_the_reason() {
        let p = moving(&[10.0, 150.0, 0.0]);
        let why = accepted(p, 200, 150, 100).unwrap_err();
        assert!(
            why.contains("frames 10..30") && why.contains("refuse"),
            "{why}"
        );
    }

    #[test]
    fn a_proposal_whose_window_does_not_move_is_dropped_as_a_static_structure() {
        let mut p = moving(&[40.0, 40.0, 40.0]);
        for k in &mut p.annotation.keyframes {
            k.window = Rect::new(40.0, 20.0, 70.0, 45.0);
            k.mask = vec![[43.0, 24.0], [67.0, 24.0], [67.0, 41.0], [43.0, 41.0]];
        }
        let why = accepted(p, 200, 150, 100).unwrap_err();
        assert!(why.contains("static structure"), "{why}");
        // A slow but real mover is kept.
        assert!(accepted(moving(&[40.0, 43.0, 46.0, 49.0, 52.0]), 200, 150, 100).is_ok());
    }
}
