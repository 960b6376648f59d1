//! The frame index of an ffmpeg-decoded video: every frame that decodes,
//! with its presentation time and whether it is a keyframe.
//!
//! Built once by a decode pass of ffprobe (`-show_frames`, timestamps and
//! key flags only; no pixels leave the decoder), so the frame count is the
//! number of frames that really decode, not the container's packet count.
//! The index is a few bytes per frame (about 300 kB for 10 minutes at 25 fps)
//! and is kept in the asset's cache folder, written under a temporary name
//! and renamed. It is tied to its source by length and a fingerprint of the
//! file's first and last 64 KiB, so a changed file is re-indexed.

use std::io::{BufRead, BufReader, Read, Seek, SeekFrom};
use std::path::Path;
use std::process::Command;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::ffmpeg::{ffmpeg_message, file_url, input_guard_args, spawn};
use super::report::Reporter;
use super::{MediaLimits, VideoInfo};
use crate::progress::checkpoint;
use crate::{CoreError, Progress};

/// File name of the index in a cache folder.
const INDEX_FILE: &str = "frames.idx.json";
const INDEX_VERSION: u32 = 2;

/// Forward reads of at most this many frames continue an open decoder even
/// across a keyframe (cheaper than a seek).
const SHORT_GAP: u64 = 12;

/// Warnings listed one per gap before they are summed up.
const MAX_GAP_WARNINGS: usize = 5;

/// A run of pictures that did not decode, between two decoded frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gap {
    /// The decoded frame just before the gap (the next one is `after + 1`).
    pub after: u64,
    /// Time of frame `after`, seconds.
    pub from_s: f64,
    /// Time of frame `after + 1`, seconds.
    pub to_s: f64,
    /// Estimated number of pictures lost.
    pub missing: u64,
}

/// Where every decodable frame of a video is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameIndex {
    version: u32,
    fingerprint: String,
    /// What the probe found, with `frame_count` the number of frames that decode.
    info: VideoInfo,
    /// The container's video packet count (what it announced).
    packets: u64,
    /// Presentation time of each decoded frame, seconds, as ffmpeg reports it.
    times: Vec<f64>,
    /// Indices of the keyframes, ascending (always contains 0).
    keys: Vec<u64>,
    /// The container's start time (ffmpeg's `-ss` is relative to it).
    start_time: f64,
}

impl FrameIndex {
    /// Number of frames that decode.
    pub fn frame_count(&self) -> u64 {
        self.times.len() as u64
    }

    /// The video's metadata (exact frame count).
    pub fn info(&self) -> &VideoInfo {
        &self.info
    }

    /// The number of video packets the container announced.
    pub fn packets(&self) -> u64 {
        self.packets
    }

    /// Presentation time of frame `i`.
    pub(crate) fn time(&self, i: u64) -> f64 {
        self.times[i as usize]
    }

    /// The container start time.
    pub(crate) fn start_time(&self) -> f64 {
        self.start_time
    }

    /// The last keyframe at or before frame `i`.
    pub(crate) fn key_before(&self, i: u64) -> u64 {
        match self.keys.binary_search(&i) {
            Ok(k) => self.keys[k],
            Err(0) => 0,
            Err(k) => self.keys[k - 1],
        }
    }

    /// True when a decoder whose next frame is `next` should decode forward
    /// to frame `i` rather than seek: it is in `i`'s group of pictures, or at
    /// most [`SHORT_GAP`] frames short of it.
    pub(crate) fn continue_to(&self, next: u64, i: u64) -> bool {
        next <= i && (next >= self.key_before(i) || i - next <= SHORT_GAP)
    }

    /// Longest distance between consecutive keyframes (frames).
    pub fn max_key_interval(&self) -> u64 {
        let mut prev = 0;
        let mut max = 0;
        for &k in self.keys.iter().chain(std::iter::once(&self.frame_count())) {
            max = max.max(k - prev);
            prev = k;
        }
        max
    }

    /// Where pictures are missing between decoded frames: runs of the
    /// stream that did not decode (a damaged group of pictures), found as
    /// gaps in the presentation times of more than 1.5 frame intervals.
    pub fn gaps(&self) -> Vec<Gap> {
        let fps = if self.info.fps.is_finite() && self.info.fps > 0.0 {
            self.info.fps
        } else {
            return Vec::new();
        };
        let step = 1.0 / fps;
        self.times
            .windows(2)
            .enumerate()
            .filter_map(|(i, w)| {
                let dt = w[1] - w[0];
                (dt > 1.5 * step).then(|| Gap {
                    after: i as u64,
                    from_s: w[0],
                    to_s: w[1],
                    missing: ((dt * fps).round() as u64).saturating_sub(1).max(1),
                })
            })
            .collect()
    }

    /// Pictures the stream should hold but that are neither decoded nor
    /// inside a gap: frames lost at the end (a truncated file).
    pub fn missing_at_end(&self) -> u64 {
        let in_gaps: u64 = self.gaps().iter().map(|g| g.missing).sum();
        self.packets
            .saturating_sub(self.frame_count())
            .saturating_sub(in_gaps)
    }

    /// One warning per gap (at most [`MAX_GAP_WARNINGS`], then a total),
    /// naming the decoded frames on either side and the times that are lost.
    pub fn warnings(&self) -> Vec<String> {
        let gaps = self.gaps();
        let mut out: Vec<String> = gaps
            .iter()
            .take(MAX_GAP_WARNINGS)
            .map(|g| {
                format!(
                    "about {} frame(s) between {:.2} s and {:.2} s did not decode (a damaged \
                     part of the stream); frame {} is followed by frame {} here and the \
                     pipelines skip the lost pictures",
                    g.missing,
                    g.from_s,
                    g.to_s,
                    g.after,
                    g.after + 1
                )
            })
            .collect();
        if gaps.len() > MAX_GAP_WARNINGS {
            let total: u64 = gaps.iter().map(|g| g.missing).sum();
            out.push(format!(
                "{} damaged parts in all, about {total} frames lost",
                gaps.len()
            ));
        }
        out
    }

    /// Half the smaller gap to the neighbouring frames' times: a window
    /// around frame `i`'s time that holds no other frame.
    pub(crate) fn half_gap(&self, i: u64) -> f64 {
        let i = i as usize;
        let t = self.times[i];
        let before = i.checked_sub(1).map(|j| t - self.times[j]);
        let after = self.times.get(i + 1).map(|n| n - t);
        let gap = match (before, after) {
            (Some(a), Some(b)) => a.min(b),
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => 1.0,
        };
        (gap / 2.0).max(1e-6)
    }

    /// Load the index of `path` from `cache_dir` when it was built from
    /// this very file.
    pub fn load(cache_dir: &Path, path: &Path) -> Option<Self> {
        let bytes = std::fs::read(cache_dir.join(INDEX_FILE)).ok()?;
        let index: Self = serde_json::from_slice(&bytes).ok()?;
        let fp = fingerprint(path).ok()?;
        (index.version == INDEX_VERSION && index.fingerprint == fp && !index.times.is_empty())
            .then_some(index)
    }

    /// Store the index in `cache_dir` (created if missing), atomically.
    pub fn save(&self, cache_dir: &Path) -> Result<(), CoreError> {
        std::fs::create_dir_all(cache_dir)?;
        let mut tmp = tempfile::Builder::new()
            .prefix(".idx-")
            .tempfile_in(cache_dir)?;
        serde_json::to_writer(&mut tmp, self).map_err(|e| CoreError::Io(e.into()))?;
        tmp.as_file().sync_all()?;
        tmp.persist(cache_dir.join(INDEX_FILE))
            .map_err(|e| CoreError::Io(e.error))?;
        Ok(())
    }

    /// A hand-made index (tests).
    #[cfg(test)]
    pub(crate) fn from_parts(times: Vec<f64>, keys: Vec<u64>) -> Self {
        Self {
            version: INDEX_VERSION,
            fingerprint: String::new(),
            info: VideoInfo {
                width: 1,
                height: 1,
                frame_count: times.len() as u64,
                fps: 25.0,
                container: "test".into(),
                codec: None,
            },
            packets: times.len() as u64,
            times,
            keys,
            start_time: 0.0,
        }
    }
}

/// Identity of a file's content: its length and a hash of its first and
/// last 64 KiB (cheap for any size, and changes with any re-encode).
fn fingerprint(path: &Path) -> Result<String, CoreError> {
    const PART: u64 = 64 << 10;
    let mut f = std::fs::File::open(path)?;
    let len = f.metadata()?.len();
    let mut h = Sha256::new();
    h.update(len.to_le_bytes());
    let mut buf = Vec::with_capacity(PART as usize);
    (&mut f).take(PART).read_to_end(&mut buf)?;
    h.update(&buf);
    if len > PART {
        buf.clear();
        f.seek(SeekFrom::Start(len - PART.min(len)))?;
        f.take(PART).read_to_end(&mut buf)?;
        h.update(&buf);
    }
    Ok(hex(&h.finalize()))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Decode every frame of `path` once (ffprobe, no pixel output) and record
/// its time and key flag. `probed` is ffprobe's account (its packet count
/// scales progress). The frame limit applies to decoded frames as they arrive.
pub(crate) fn build(
    path: &Path,
    probed: VideoInfo,
    limits: &MediaLimits,
    progress: &dyn Progress,
) -> Result<FrameIndex, CoreError> {
    let mut cmd = Command::new(&limits.ffprobe);
    cmd.args(["-v", "error"])
        .args(input_guard_args())
        // ffprobe decodes on one thread unless asked (1.5x faster on 2 cores).
        .args(["-threads", "0"])
        .args(["-select_streams", "v:0", "-show_entries"])
        .arg("frame=key_frame,best_effort_timestamp_time:format=start_time")
        .args(["-of", "csv=p=0"])
        .arg("-i")
        .arg(file_url(path)?);
    let mut run = spawn(cmd, limits.ffmpeg_timeout, false)?;
    let mut times = Vec::new();
    let mut keys = Vec::new();
    let mut start_time = None;
    let mut stop = None;
    let mut reporter = Reporter::new(progress, "index");
    let packets = probed.frame_count;
    let expected = packets.max(1) as f64;
    if let Some(out) = run.stdout.take() {
        for line in BufReader::new(out).lines() {
            let line = line?;
            let mut parts = line.trim().split(',');
            let (a, b) = (parts.next().unwrap_or(""), parts.next());
            match b {
                // A frame: key flag, time.
                Some(t) => {
                    let key = a == "1";
                    // A frame without a timestamp (a B-frame flushed at the end of
                    // an AVI) is placed one frame interval after its predecessor,
                    // which is where ffmpeg puts it too.
                    let t = match t.trim().parse::<f64>() {
                        Ok(t) if t.is_finite() => t,
                        _ => times.last().map_or(0.0, |p: &f64| p + 1.0 / probed.fps),
                    };
                    if key || times.is_empty() {
                        keys.push(times.len() as u64);
                    }
                    times.push(t);
                    if times.len() as u64 > limits.max_frames {
                        stop = Some(CoreError::LimitExceeded {
                            what: "decoded frame count".into(),
                            limit: limits.max_frames,
                            got: times.len() as u64,
                        });
                        break;
                    }
                    if let Err(e) = checkpoint(progress) {
                        stop = Some(e);
                        break;
                    }
                    {
                        reporter.report(
                            (times.len() as f64 / expected).min(1.0),
                            "counting decodable frames",
                        );
                    }
                }
                // The format section: its start time.
                None if !a.is_empty() => start_time = a.parse::<f64>().ok(),
                None => {}
            }
        }
    }
    if stop.is_some() {
        run.kill();
    }
    let done = run.wait()?;
    if let Some(e) = stop {
        return Err(e);
    }
    if !done.status.success() {
        return Err(CoreError::Corrupt(ffmpeg_message(
            &done.stderr,
            "ffprobe could not decode the video",
        )));
    }
    if times.is_empty() {
        return Err(CoreError::NoFrames);
    }
    if let Some(i) = (1..times.len()).find(|&i| times[i] <= times[i - 1]) {
        return Err(CoreError::Unsupported(format!(
            "frame timestamps are not increasing at frame {i} ({} after {})",
            times[i],
            times[i - 1]
        )));
    }
    reporter.done("done");
    Ok(FrameIndex {
        version: INDEX_VERSION,
        fingerprint: fingerprint(path)?,
        info: VideoInfo {
            frame_count: times.len() as u64,
            ..probed
        },
        packets,
        times,
        keys,
        start_time: start_time.unwrap_or(0.0),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_keyframe_before_a_frame_is_found_by_search() {
        let idx = FrameIndex::from_parts((0..10).map(|i| i as f64 * 0.04).collect(), vec![0, 4, 8]);
        let got: Vec<u64> = (0..10).map(|i| idx.key_before(i)).collect();
        assert_eq!(got, [0, 0, 0, 0, 4, 4, 4, 4, 8, 8]);
        assert_eq!(idx.max_key_interval(), 4);
        assert!(idx.continue_to(5, 7) && idx.continue_to(1, 9) && !idx.continue_to(8, 7));
        assert!((idx.half_gap(3) - 0.02).abs() < 1e-12);
    }

    #[test]
    fn a_run_of_lost_pictures_is_a_gap_named_by_its_neighbours() {
        // 25 fps; pictures 5..=8 lost, then one more at 12.
        let times: Vec<f64> = (0..20)
            .filter(|i| !(5..=8).contains(i) && *i != 12)
            .map(|i| i as f64 * 0.04)
            .collect();
        let mut idx = FrameIndex::from_parts(times, vec![0]);
        idx.packets = 20;
        let gaps = idx.gaps();
        assert_eq!(gaps.len(), 2);
        assert_eq!((gaps[0].after, gaps[0].missing), (4, 4));
        assert_eq!((gaps[1].after, gaps[1].missing), (7, 1));
        assert_eq!(idx.missing_at_end(), 0);
        let w = idx.warnings();
        assert_eq!(w.len(), 2);
        assert!(
            w[0].contains("about 4 frame(s) between 0.16 s and 0.36 s"),
            "{}",
            w[0]
        );
    }

    #[test]
    fn pictures_lost_at_the_end_are_not_a_gap() {
        let mut idx = FrameIndex::from_parts((0..10).map(|i| i as f64 * 0.04).collect(), vec![0]);
        idx.packets = 30;
        assert!(idx.gaps().is_empty() && idx.warnings().is_empty());
        assert_eq!(idx.missing_at_end(), 20);
    }
}
