//! ffmpeg-decoded media as an on-disk cache of raw RGB frames.
//!
//! `open` decodes once into `cache_dir/frames.rgb` (all frames back to
//! back, `width * height * 3` bytes each) plus `cache_dir/index.json`
//! describing the source (path, size, mtime) and the frames. Both are
//! written under temporary names and renamed, the index last: the index is
//! the commit marker, so a crash mid-decode leaves nothing that is trusted.
//! A later open whose source identity and file length match reuses the cache.

use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::process::Command;

use serde::{Deserialize, Serialize};

use super::ffmpeg::{ffmpeg_message, file_url, input_guard_args, probe, spawn};
use super::limits::{rgb_frame_bytes, to_usize};
use super::report::Reporter;
use super::{FrameSource, MediaLimits, VideoInfo};
use crate::progress::checkpoint;
use crate::{CoreError, Frame, Progress};

const FRAMES_FILE: &str = "frames.rgb";
const INDEX_FILE: &str = "index.json";
const CACHE_VERSION: u32 = 1;

/// What the cache was built from and holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct CacheIndex {
    version: u32,
    source: SourceId,
    info: VideoInfo,
    frame_bytes: u64,
}

/// Identity of the source file: a changed file invalidates the cache.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SourceId {
    path: PathBuf,
    len: u64,
    mtime_ns: u128,
}

impl SourceId {
    fn of(path: &Path) -> Result<Self, CoreError> {
        let meta = std::fs::metadata(path)?;
        let mtime_ns = meta
            .modified()
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(0, |d| d.as_nanos());
        Ok(Self {
            path: std::path::absolute(path)?,
            len: meta.len(),
            mtime_ns,
        })
    }
}

/// Random access over a complete cache.
pub(crate) struct CachedSource {
    file: File,
    info: VideoInfo,
    frame_bytes: u64,
}

pub(crate) fn open_cached(
    path: &Path,
    limits: &MediaLimits,
    cache_dir: &Path,
    progress: &dyn Progress,
) -> Result<CachedSource, CoreError> {
    std::fs::create_dir_all(cache_dir)?;
    let source = SourceId::of(path)?;
    if let Some(src) = reuse(cache_dir, &source, limits)? {
        return Ok(src);
    }
    // Invalidate first, so a crash below cannot pair the old index with new frames.
    match std::fs::remove_file(cache_dir.join(INDEX_FILE)) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e.into()),
    }
    let probed = probe(path, limits)?;
    let frame_bytes = rgb_frame_bytes(probed.width, probed.height)?;
    check_cache_bytes(probed.frame_count, frame_bytes, limits)?;
    let (tmp, count) = decode_into(path, &probed, frame_bytes, limits, cache_dir, progress)?;
    // Containers such as AVI count a few packets that carry no picture (dropped or
    // duplicated frames), so a small shortfall is normal; a large one is truncation.
    let tolerated = (probed.frame_count / 100).max(3);
    if count == 0 || count + tolerated < probed.frame_count {
        return Err(CoreError::Corrupt(format!(
            "only {count} of {} frames decoded",
            probed.frame_count
        )));
    }
    if count < probed.frame_count {
        progress.warn(&format!(
            "the container announced {} frames but {count} decoded; using {count}",
            probed.frame_count
        ));
    }
    let info = VideoInfo {
        frame_count: count,
        ..probed
    };
    tmp.persist(cache_dir.join(FRAMES_FILE))
        .map_err(|e| CoreError::Io(e.error))?;
    let index = CacheIndex {
        version: CACHE_VERSION,
        source,
        info: info.clone(),
        frame_bytes,
    };
    let mut itmp = tempfile::Builder::new()
        .prefix(".index-")
        .tempfile_in(cache_dir)?;
    serde_json::to_writer(&mut itmp, &index).map_err(|e| CoreError::Io(e.into()))?;
    itmp.as_file().sync_all()?;
    itmp.persist(cache_dir.join(INDEX_FILE))
        .map_err(|e| CoreError::Io(e.error))?;
    Ok(CachedSource {
        file: File::open(cache_dir.join(FRAMES_FILE))?,
        info,
        frame_bytes,
    })
}

/// The existing cache when it is complete and built from this very source.
fn reuse(
    cache_dir: &Path,
    source: &SourceId,
    limits: &MediaLimits,
) -> Result<Option<CachedSource>, CoreError> {
    let Ok(bytes) = std::fs::read(cache_dir.join(INDEX_FILE)) else {
        return Ok(None);
    };
    let Ok(index) = serde_json::from_slice::<CacheIndex>(&bytes) else {
        return Ok(None);
    };
    let Ok(file) = File::open(cache_dir.join(FRAMES_FILE)) else {
        return Ok(None);
    };
    let expected = index.info.frame_count.checked_mul(index.frame_bytes);
    let fits = index.info.width <= limits.max_width
        && index.info.height <= limits.max_height
        && index.info.frame_count <= limits.max_frames;
    if index.version != CACHE_VERSION
        || &index.source != source
        || Some(file.metadata()?.len()) != expected
        || rgb_frame_bytes(index.info.width, index.info.height).ok() != Some(index.frame_bytes)
        || !fits
    {
        return Ok(None);
    }
    Ok(Some(CachedSource {
        file,
        info: index.info,
        frame_bytes: index.frame_bytes,
    }))
}

fn check_cache_bytes(frames: u64, frame_bytes: u64, limits: &MediaLimits) -> Result<(), CoreError> {
    let total = frames.saturating_mul(frame_bytes);
    if total > limits.max_cache_bytes {
        return Err(CoreError::LimitExceeded {
            what: "decoded frame cache bytes".into(),
            limit: limits.max_cache_bytes,
            got: total,
        });
    }
    Ok(())
}

/// Decode every frame through ffmpeg into a temporary file in `cache_dir`,
/// enforcing the frame and byte limits as the frames arrive.
fn decode_into(
    path: &Path,
    info: &VideoInfo,
    frame_bytes: u64,
    limits: &MediaLimits,
    cache_dir: &Path,
    progress: &dyn Progress,
) -> Result<(tempfile::NamedTempFile, u64), CoreError> {
    let mut cmd = Command::new(&limits.ffmpeg);
    cmd.args(["-nostdin", "-v", "error"])
        .args(input_guard_args())
        .arg("-i")
        .arg(file_url(path)?)
        .args(["-map", "0:v:0", "-an", "-sn", "-dn"])
        // One output frame per decoded frame: no duplication or dropping.
        .args(["-vsync", "passthrough"])
        // Force the probed (upright) size so every frame has exactly the
        // bytes we expect, whatever rotation or mid-stream size changes do.
        .args(["-vf", &format!("scale={}:{}", info.width, info.height)])
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"]);
    let mut run = spawn(cmd, limits.ffmpeg_timeout, false)?;
    let tmp = tempfile::Builder::new()
        .prefix(".frames-")
        .tempfile_in(cache_dir)?;
    let mut out = BufWriter::with_capacity(1 << 20, tmp);
    let mut frame = vec![0u8; to_usize(frame_bytes, "frame bytes")?];
    let mut count = 0u64;
    let mut stop = None;
    let mut partial = false;
    let mut reporter = Reporter::new(progress, "decode");
    let expected = info.frame_count.max(1) as f64;
    if let Some(stdout) = run.stdout.as_mut() {
        loop {
            match read_full(stdout, &mut frame)? {
                0 => break,
                n if n < frame.len() => {
                    partial = true;
                    break;
                }
                _ => {}
            }
            count += 1;
            if count > limits.max_frames {
                stop = Some(CoreError::LimitExceeded {
                    what: "decoded frame count".into(),
                    limit: limits.max_frames,
                    got: count,
                });
            } else if let Err(e) = check_cache_bytes(count, frame_bytes, limits) {
                stop = Some(e);
            } else if let Err(e) = checkpoint(progress) {
                stop = Some(e);
            }
            if stop.is_some() {
                run.kill();
                break;
            }
            out.write_all(&frame)?;
            reporter.report((count as f64 / expected).min(1.0), "decoding with ffmpeg");
        }
    }
    let done = run.wait()?;
    if let Some(e) = stop {
        return Err(e);
    }
    if !done.status.success() || partial {
        return Err(CoreError::Corrupt(ffmpeg_message(
            &done.stderr,
            "ffmpeg could not decode the video",
        )));
    }
    if count == 0 {
        return Err(CoreError::NoFrames);
    }
    let tmp = out
        .into_inner()
        .map_err(|e| CoreError::Io(e.into_error()))?;
    tmp.as_file().sync_all()?;
    Ok((tmp, count))
}

/// Fill `buf` unless the stream ends first; returns the bytes read.
fn read_full(r: &mut impl Read, buf: &mut [u8]) -> Result<usize, CoreError> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e.into()),
        }
    }
    Ok(n)
}

impl CachedSource {
    fn read_at(&mut self, index: u64, skip: u64, len: usize) -> Result<Vec<u8>, CoreError> {
        if index >= self.info.frame_count {
            return Err(CoreError::FrameOutOfRange {
                index,
                count: self.info.frame_count,
            });
        }
        self.file
            .seek(SeekFrom::Start(index * self.frame_bytes + skip))?;
        let mut buf = vec![0u8; len];
        self.file.read_exact(&mut buf)?;
        Ok(buf)
    }
}

impl FrameSource for CachedSource {
    fn info(&self) -> &VideoInfo {
        &self.info
    }

    fn frame(&mut self, index: u64) -> Result<Frame, CoreError> {
        let len = to_usize(self.frame_bytes, "frame bytes")?;
        let buf = self.read_at(index, 0, len)?;
        Frame::from_raw(self.info.width, self.info.height, buf)
            .ok_or_else(|| CoreError::Corrupt("cache frame size".into()))
    }

    fn frame_rows(&mut self, index: u64, y0: u32, rows: u32) -> Result<Frame, CoreError> {
        let h = self.info.height;
        if rows == 0 || y0.checked_add(rows).is_none_or(|e| e > h) {
            return Err(CoreError::invalid(
                "rows",
                format!("a non-empty range within 0..{h}"),
                format!("{y0}+{rows}"),
            ));
        }
        let row_bytes = u64::from(self.info.width) * 3;
        let len = to_usize(row_bytes * u64::from(rows), "band bytes")?;
        let buf = self.read_at(index, row_bytes * u64::from(y0), len)?;
        Frame::from_raw(self.info.width, rows, buf)
            .ok_or_else(|| CoreError::Corrupt("cache band size".into()))
    }

    fn cheap_row_reads(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decoding_stops_at_the_frame_limit_even_when_the_probe_said_less() {
        let lim = MediaLimits::default();
        if !super::super::ffmpeg_available(&lim) {
            eprintln!("NOTICE: ffmpeg/ffprobe not found; skipping ffmpeg test");
            return;
        }
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("a.mp4");
        let frames = super::super::tests::clip(12, 32, 16);
        let mut sink =
            super::super::create_writer(&path, super::super::OutputFormat::Mp4, 32, 16, 25.0, &lim)
                .unwrap();
        for f in &frames {
            sink.push(f).unwrap();
        }
        sink.finish().unwrap();
        // Pretend the container lied: the limit is checked on decoded frames.
        let info = probe(&path, &lim).unwrap();
        let strict = MediaLimits {
            max_frames: 5,
            ..MediaLimits::default()
        };
        let r = decode_into(
            &path,
            &info,
            32 * 16 * 3,
            &strict,
            d.path(),
            &crate::NoProgress,
        );
        assert!(
            matches!(r, Err(CoreError::LimitExceeded { got: 6, .. })),
            "{:?}",
            r.err()
        );
        // Nothing half-written is left behind.
        let names: Vec<_> = std::fs::read_dir(d.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("a.mp4")]);
    }
}
