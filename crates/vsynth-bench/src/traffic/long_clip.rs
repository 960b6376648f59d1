//! A long procedural traffic clip generated on demand, frame by frame, for
//! measuring the analysis of thesis §2.3.1 on long high-resolution footage
//! (10 minutes of 1080p) without holding the frames in memory. Frames are the
//! scene's background, the few vehicles present drawn only over the box they
//! touch ([`TrafficScene::render_patch`]) and sensor noise from a precomputed
//! Gaussian table; sequential reads generate small batches in parallel (the
//! stand-in for a parallel decoder).

use std::collections::VecDeque;
use std::time::Instant;

use rayon::prelude::*;
use vsynth_core::video::{FrameSource, VideoInfo};
use vsynth_core::{CoreError, Frame};
use vsynth_scenes::traffic::{
    PlacedVehicle, ScriptTrack, TrafficScene, TrafficSceneConfig, VehicleKind,
};

use super::procedural::annotate;
use vsynth_traffic::annotation::VehicleAnnotation;
use vsynth_traffic::scenario::rng;

/// Distinct noise offsets between frames (the table is this much longer than a frame).
const NOISE_OFFSETS: usize = 1 << 16;

/// The clip: script, annotations and the generator state.
pub struct LongClip {
    pub scene: TrafficScene,
    pub tracks: Vec<ScriptTrack>,
    /// Exact annotations (3 keyframes per vehicle).
    pub annotations: Vec<VehicleAnnotation>,
    info: VideoInfo,
    noise: Vec<i8>,
    batch: usize,
    cache: VecDeque<(u64, Frame)>,
    last: Option<u64>,
    /// Frames generated so far and the wall time spent generating them.
    pub generated: u64,
    pub generate_seconds: f64,
}

impl LongClip {
    /// `seconds` of `width`×`height` video at `fps` with `vehicles` vehicles, each crossing
    /// the road alone in about `crossing_s` seconds, spread evenly over the clip.
    pub fn new(
        width: u32,
        height: u32,
        fps: f64,
        seconds: f64,
        vehicles: usize,
        crossing_s: f64,
        seed: u64,
    ) -> Self {
        let mut cfg = TrafficSceneConfig::with_size(width, height);
        cfg.seed = seed;
        let scene = TrafficScene::new(cfg);
        let frames = (seconds * fps).round().max(1.0) as u64;
        let c = &scene.config;
        let z_start = 75.0;
        let z_end = scene.ground_z_at_row(c.height as f64 * 1.05);
        let cross = (crossing_s * fps).max(10.0);
        let tracks: Vec<ScriptTrack> = VehicleKind::palette(vehicles)
            .into_iter()
            .enumerate()
            .map(|(i, kind)| {
                let entry = ((i as f64 + 0.3) * frames as f64 / vehicles.max(1) as f64).round();
                let speed = (z_start - z_end) / cross;
                ScriptTrack::constant_speed(
                    i as u64,
                    kind,
                    i % c.lanes,
                    frames as usize,
                    entry,
                    speed,
                    z_start,
                    z_end,
                )
            })
            .collect();
        let annotations = tracks
            .iter()
            .filter_map(|t| annotate(&scene, t, 3))
            .collect();
        let bytes = 3 * width as usize * height as usize;
        let mut rng = rng(seed ^ 0x004E_015E);
        let sigma = scene.config.noise_sigma;
        let noise = (0..bytes + NOISE_OFFSETS)
            .map(|_| (rng.normal() * sigma).round().clamp(-127.0, 127.0) as i8)
            .collect();
        let info = VideoInfo {
            width,
            height,
            frame_count: frames,
            fps,
            container: "procedural".into(),
            codec: None,
        };
        Self {
            scene,
            tracks,
            annotations,
            info,
            noise,
            batch: 2 * rayon::current_num_threads().max(1),
            cache: VecDeque::new(),
            last: None,
            generated: 0,
            generate_seconds: 0.0,
        }
    }

    /// Render frame `f` (background, vehicles, noise).
    pub fn render(&self, f: u64) -> Frame {
        let placed: Vec<PlacedVehicle> = self
            .tracks
            .iter()
            .filter_map(|t| {
                let z = t.z_per_frame.get(f as usize).copied().flatten()?;
                Some(PlacedVehicle {
                    id: t.id,
                    kind: t.kind.clone(),
                    lane: t.lane,
                    z_m: z,
                })
            })
            .collect();
        let mut frame = self.scene.background().clone();
        let w = frame.width() as usize;
        if let Some((b, rgb)) = self.scene.render_patch(&placed) {
            let raw: &mut [u8] = frame.as_mut();
            let rw = 3 * (b[2] - b[0]);
            for (j, y) in (b[1]..b[3]).enumerate() {
                let o = 3 * (y * w + b[0]);
                raw[o..o + rw].copy_from_slice(&rgb[j * rw..(j + 1) * rw]);
            }
        }
        // Per-frame offset into the noise table (splitmix of the index).
        let off = (rng(f).next_u64() % NOISE_OFFSETS as u64) as usize;
        let raw: &mut [u8] = frame.as_mut();
        let n = raw.len();
        for (p, e) in raw.iter_mut().zip(&self.noise[off..off + n]) {
            *p = (*p as i16 + *e as i16).clamp(0, 255) as u8;
        }
        frame
    }
}

impl FrameSource for LongClip {
    fn info(&self) -> &VideoInfo {
        &self.info
    }

    fn frame(&mut self, index: u64) -> Result<Frame, CoreError> {
        vsynth_core::video::check_index(index, &self.info)?;
        while self.cache.front().is_some_and(|(i, _)| *i < index) {
            self.cache.pop_front();
        }
        if self.cache.front().is_some_and(|(i, _)| *i == index) {
            self.last = Some(index);
            return self
                .cache
                .pop_front()
                .map(|(_, f)| f)
                .ok_or(CoreError::FrameOutOfRange {
                    index,
                    count: self.info.frame_count,
                });
        }
        self.cache.clear();
        let t0 = Instant::now();
        // Sequential reads prefetch a batch rendered in parallel; random reads render one frame.
        let sequential = self.last.is_some_and(|l| l + 1 == index);
        let end = if sequential {
            (index + self.batch as u64).min(self.info.frame_count)
        } else {
            index + 1
        };
        let this = &*self;
        let mut frames: Vec<(u64, Frame)> = (index..end)
            .into_par_iter()
            .map(|f| (f, this.render(f)))
            .collect();
        self.generated += end - index;
        self.generate_seconds += t0.elapsed().as_secs_f64();
        let (_, first) = frames.remove(0);
        self.cache.extend(frames);
        self.last = Some(index);
        Ok(first)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_reproducible_whatever_the_read_order_and_show_each_vehicle_once() {
        let mut clip = LongClip::new(160, 120, 25.0, 12.0, 3, 2.0, 5);
        assert_eq!(clip.info().frame_count, 300);
        assert_eq!(clip.annotations.len(), 3);
        let a: Vec<Frame> = (40..50).map(|f| clip.frame(f).unwrap()).collect();
        let b = clip.frame(45).unwrap();
        assert_eq!(a[5], b);
        assert_eq!(b, clip.render(45));
        // Vehicles enter one after another and never overlap in time.
        let spans: Vec<(usize, usize)> = clip
            .tracks
            .iter()
            .map(|t| {
                let f: Vec<usize> = (0..300).filter(|&i| t.z_per_frame[i].is_some()).collect();
                (f[0], f[f.len() - 1])
            })
            .collect();
        for w in spans.windows(2) {
            assert!(w[0].1 < w[1].0, "{spans:?}");
        }
        // A frame without vehicles is the background up to the sensor noise.
        let empty = clip.render(0);
        let d: f64 = empty
            .as_raw()
            .iter()
            .zip(clip.scene.background().as_raw())
            .map(|(p, q)| (*p as f64 - *q as f64).powi(2))
            .sum::<f64>()
            / empty.as_raw().len() as f64;
        assert!(d > 1.0 && d < 9.0, "noise variance {d}");
        assert!(clip.frame(300).is_err());
    }
}
