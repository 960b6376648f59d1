//! Gathering frames band by band within a memory budget, and solving each band.

use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;

use super::select::{select_lanes, LANES};
use super::MedianParams;
use crate::progress::checkpoint;
use crate::video::report::Reporter;
use crate::video::FrameSource;
use crate::{CoreError, Frame, Progress};

/// Lane blocks per rayon task: big enough to amortise scheduling, small
/// enough that cancellation is noticed quickly.
const BLOCKS_PER_TASK: usize = 4;

/// Bytes of all frames' rows gathered per band when partial reads are cheap.
const CHEAP_GROUP_BYTES: usize = 16 << 20;

pub(super) fn temporal_median(
    src: &mut dyn FrameSource,
    params: &MedianParams,
    progress: &dyn Progress,
) -> Result<Frame, CoreError> {
    let info = src.info().clone();
    let mut indices = selected_frames(info.frame_count, params)?;
    let (w, h) = (info.width, info.height);
    let row_bytes = w as usize * 3;
    let frame_bytes = row_bytes as u64 * u64::from(h);
    if src.sequential_reads_preferred() {
        // A decoder reads each band's frames again from the video: keep to
        // one pass, with as many evenly spread frames as the budget holds.
        let fit = params.memory_budget_bytes.saturating_sub(2 * frame_bytes) / frame_bytes.max(1);
        indices = spread(indices, fit.max(1) as usize);
    }
    let n = indices.len();
    let mut rows_per_group = rows_per_group(
        n as u64,
        row_bytes as u64,
        h,
        frame_bytes,
        params.memory_budget_bytes,
    )?;
    if src.cheap_row_reads() {
        // Thin bands keep the working set small and reuse the same memory,
        // which beats holding every frame (page faults, cache misses).
        let thin = (CHEAP_GROUP_BYTES / (n * row_bytes).max(1)).max(1);
        rows_per_group = rows_per_group.min(thin);
    }
    let groups = (h as usize).div_ceil(rows_per_group);
    let rank = ((n - 1) / 2) as u32;
    let mut out = vec![0u8; frame_bytes as usize];
    let canceled = AtomicBool::new(false);
    let total = (groups * n) as f64;
    let mut reporter = Reporter::new(progress, "median");
    for g in 0..groups {
        let y0 = g * rows_per_group;
        let y1 = (y0 + rows_per_group).min(h as usize);
        let band = (y1 - y0) * row_bytes;
        // The bands are kept as the sources return them: no second copy.
        let mut bands: Vec<Frame> = Vec::with_capacity(n);
        for (j, &idx) in indices.iter().enumerate() {
            checkpoint(progress)?;
            let part = src.frame_rows(idx, y0 as u32, (y1 - y0) as u32)?;
            if part.as_raw().len() != band {
                return Err(CoreError::Corrupt(format!(
                    "frame {idx} rows {y0}..{y1} are {}x{}, expected {w}x{}",
                    part.width(),
                    part.height(),
                    y1 - y0
                )));
            }
            bands.push(part);
            reporter.report((g * n + j + 1) as f64 / total, "reading frames");
        }
        let rows: Vec<&[u8]> = bands.iter().map(|b| b.as_raw().as_slice()).collect();
        let out_band = &mut out[y0 * row_bytes..y1 * row_bytes];
        out_band
            .par_chunks_mut(LANES * BLOCKS_PER_TASK)
            .enumerate()
            .for_each(|(t, chunk)| {
                if canceled.load(Ordering::Relaxed) || progress.is_canceled() {
                    canceled.store(true, Ordering::Relaxed);
                    return;
                }
                let base = t * LANES * BLOCKS_PER_TASK;
                for (b, lanes) in chunk.chunks_mut(LANES).enumerate() {
                    select_lanes(&rows, base + b * LANES, rank, lanes);
                }
            });
        drop(rows);
        drop(bands);
        if canceled.load(Ordering::Relaxed) {
            return Err(CoreError::Canceled);
        }
    }
    reporter.done("done");
    Frame::from_raw(w, h, out).ok_or_else(|| CoreError::Corrupt("median buffer size".into()))
}

/// Indices of the frames the parameters select.
fn selected_frames(count: u64, params: &MedianParams) -> Result<Vec<u64>, CoreError> {
    params.validate()?;
    let max = params.max_frames.unwrap_or(u64::MAX);
    let selected = count.div_ceil(params.step).min(max);
    if selected == 0 {
        return Err(CoreError::NoFrames);
    }
    if selected > u64::from(u32::MAX) {
        return Err(CoreError::LimitExceeded {
            what: "median frames".into(),
            limit: u32::MAX.into(),
            got: selected,
        });
    }
    Ok((0..selected).map(|i| i * params.step).collect())
}

/// At most `max` of `indices`, evenly spread over the whole list (all of
/// them when they fit).
fn spread(indices: Vec<u64>, max: usize) -> Vec<u64> {
    let n = indices.len();
    if n <= max {
        return indices;
    }
    (0..max).map(|j| indices[j * n / max]).collect()
}

/// How many image rows of all `n` frames fit in the budget, next to one
/// decoded frame and the output.
fn rows_per_group(
    n: u64,
    row_bytes: u64,
    height: u32,
    frame_bytes: u64,
    budget: u64,
) -> Result<usize, CoreError> {
    let per_row = n.saturating_mul(row_bytes);
    let fixed = frame_bytes.saturating_mul(2);
    let rows = budget.saturating_sub(fixed) / per_row.max(1);
    if rows == 0 {
        return Err(CoreError::LimitExceeded {
            what: "memory needed for one row of every selected frame".into(),
            limit: budget,
            got: per_row.saturating_add(fixed),
        });
    }
    Ok(rows.min(u64::from(height)) as usize)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::background::temporal_median;
    use crate::video::MemorySource;
    use crate::NoProgress;

    fn random_frames(n: usize, w: u32, h: u32, seed: u64) -> Vec<Frame> {
        let mut s = seed | 1;
        (0..n)
            .map(|_| {
                Frame::from_fn(w, h, |_, _| {
                    let mut px = [0u8; 3];
                    for c in &mut px {
                        s ^= s << 13;
                        s ^= s >> 7;
                        s ^= s << 17;
                        *c = (s >> 24) as u8;
                    }
                    image::Rgb(px)
                })
            })
            .collect()
    }

    #[test]
    fn spreading_keeps_the_ends_apart_and_the_count_bounded() {
        assert_eq!(spread((0..10).collect(), 20), (0..10).collect::<Vec<_>>());
        assert_eq!(spread((0..10).collect(), 5), [0, 2, 4, 6, 8]);
        assert_eq!(spread((0..1000).collect(), 3), [0, 333, 666]);
    }

    fn naive_median(frames: &[&Frame]) -> Frame {
        let (w, h) = frames[0].dimensions();
        let mut out = Frame::new(w, h);
        for (i, v) in out.iter_mut().enumerate() {
            let mut s: Vec<u8> = frames.iter().map(|f| f.as_raw()[i]).collect();
            s.sort_unstable();
            *v = s[(s.len() - 1) / 2];
        }
        out
    }

    #[test]
    fn median_equals_a_naive_sort_with_banding_step_and_max_frames() {
        let frames = random_frames(12, 37, 23, 99);
        let all: Vec<&Frame> = frames.iter().collect();
        let picked: Vec<&Frame> = frames.iter().step_by(3).take(3).collect();
        let mut src = MemorySource::new(frames.clone(), 25.0).unwrap();
        let full = temporal_median(&mut src, &MedianParams::default(), &NoProgress).unwrap();
        assert_eq!(full, naive_median(&all));
        // A budget of a few rows forces many band groups.
        let frame_bytes = 37 * 23 * 3;
        let tight = MedianParams {
            memory_budget_bytes: 2 * frame_bytes + 12 * 37 * 3 * 4,
            ..MedianParams::default()
        };
        assert_eq!(
            temporal_median(&mut src, &tight, &NoProgress).unwrap(),
            full
        );
        let sub = MedianParams {
            step: 3,
            max_frames: Some(3),
            ..MedianParams::default()
        };
        assert_eq!(
            temporal_median(&mut src, &sub, &NoProgress).unwrap(),
            naive_median(&picked)
        );
    }

    #[test]
    fn bad_parameters_and_a_too_small_budget_are_errors() {
        let mut src = MemorySource::new(random_frames(3, 8, 8, 1), 25.0).unwrap();
        let p = |step, max_frames, memory_budget_bytes| MedianParams {
            step,
            max_frames,
            memory_budget_bytes,
        };
        assert!(matches!(
            temporal_median(&mut src, &p(0, None, 1 << 20), &NoProgress),
            Err(CoreError::InvalidInput { .. })
        ));
        assert!(matches!(
            temporal_median(&mut src, &p(1, Some(0), 1 << 20), &NoProgress),
            Err(CoreError::InvalidInput { .. })
        ));
        assert!(matches!(
            temporal_median(&mut src, &p(1, None, 100), &NoProgress),
            Err(CoreError::LimitExceeded { .. })
        ));
    }

    /// A source with only whole-frame reads, to exercise budget-sized bands.
    struct WholeFrames(MemorySource);
    impl FrameSource for WholeFrames {
        fn info(&self) -> &crate::video::VideoInfo {
            self.0.info()
        }
        fn frame(&mut self, index: u64) -> Result<Frame, CoreError> {
            self.0.frame(index)
        }
    }

    #[test]
    fn whole_frame_sources_give_the_same_median_in_one_or_many_bands() {
        let frames = random_frames(9, 70, 31, 5);
        let all: Vec<&Frame> = frames.iter().collect();
        let expected = naive_median(&all);
        let mut src = WholeFrames(MemorySource::new(frames.clone(), 25.0).unwrap());
        for budget in [1 << 30, 2 * 70 * 31 * 3 + 9 * 70 * 3 * 5] {
            let p = MedianParams {
                memory_budget_bytes: budget,
                ..MedianParams::default()
            };
            assert_eq!(
                temporal_median(&mut src, &p, &NoProgress).unwrap(),
                expected
            );
        }
    }

    struct CancelAfter(std::sync::atomic::AtomicUsize);
    impl Progress for CancelAfter {
        fn report(&self, _: &str, _: f64, _: &str) {}
        fn is_canceled(&self) -> bool {
            self.0.fetch_add(1, Ordering::Relaxed) >= 2
        }
    }

    #[test]
    fn cancellation_stops_the_median() {
        let mut src = MemorySource::new(random_frames(5, 8, 8, 2), 25.0).unwrap();
        let r = temporal_median(&mut src, &MedianParams::default(), &CancelAfter(0.into()));
        assert!(matches!(r, Err(CoreError::Canceled)));
    }
}
