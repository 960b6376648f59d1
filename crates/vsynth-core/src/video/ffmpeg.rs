//! ffmpeg and ffprobe as subprocesses: spawning with a wall-clock
//! watchdog, bounded stderr capture, and the probe.
//!
//! Inputs are opened with `-protocol_whitelist file,pipe` and a demuxer
//! whitelist of video containers, and text files are refused before any
//! tool runs, so a playlist or concat list can never make ffmpeg open
//! other files.
//!
//! Frames are reported upright: ffmpeg applies the display rotation when
//! decoding, so a quarter-turned stream is probed with width and height
//! swapped.

use std::io::{Read, Write};
use std::path::Path;
use std::process::{Child, ChildStderr, ChildStdin, ChildStdout, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::Deserialize;

use super::limits::{check_frames, check_size};
use super::sniff::looks_like_text;
use super::{MediaLimits, VideoInfo};
use crate::CoreError;

/// Demuxers ffmpeg may use on uploads: video containers and elementary
/// streams only (no playlists, manifests, concat lists or image patterns).
pub(crate) const FORMAT_WHITELIST: &str =
    "mov,mp4,m4a,3gp,3g2,mj2,matroska,webm,avi,flv,mpegts,mpeg,asf,ogg,gif,h264,hevc,m4v,mxf,nut,dv,ivf,obu,mjpeg,yuv4mpegpipe";

/// Stderr bytes kept for error messages (the tail: the cause is usually last).
const STDERR_KEEP: usize = 16 << 10;

/// Frame rate assumed when the container does not give one.
const DEFAULT_FPS: f64 = 25.0;

pub(crate) fn available(limits: &MediaLimits) -> bool {
    let ok = |exe: &Path| {
        Command::new(exe)
            .arg("-version")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .map(|s| s.success())
            .unwrap_or(false)
    };
    ok(&limits.ffmpeg) && ok(&limits.ffprobe)
}

/// Input options shared by every ffmpeg/ffprobe invocation on untrusted files.
pub(crate) fn input_guard_args() -> [&'static str; 4] {
    [
        "-protocol_whitelist",
        "file,pipe",
        "-format_whitelist",
        FORMAT_WHITELIST,
    ]
}

/// `file:` plus the absolute path, so no part of a file name is ever read
/// as a protocol prefix (`concat:`, `pipe:`...).
pub(crate) fn file_url(path: &Path) -> Result<std::ffi::OsString, CoreError> {
    let mut url = std::ffi::OsString::from("file:");
    url.push(std::path::absolute(path)?);
    Ok(url)
}

/// Refuse files that are text (playlists, concat lists) before ffmpeg sees them.
pub(crate) fn refuse_text(path: &Path) -> Result<(), CoreError> {
    let mut head = Vec::new();
    std::fs::File::open(path)?
        .take(4096)
        .read_to_end(&mut head)?;
    if head.is_empty() {
        return Err(CoreError::Corrupt("the file is empty".into()));
    }
    if looks_like_text(&head) {
        return Err(CoreError::Unsupported(
            "the file is text (a playlist or list of files?), not a video".into(),
        ));
    }
    Ok(())
}

/// A running child with a watchdog thread that kills it at the deadline
/// (or on request) and a thread draining stderr.
pub(crate) struct Running {
    pub(crate) stdin: Option<ChildStdin>,
    pub(crate) stdout: Option<ChildStdout>,
    kill: Arc<AtomicBool>,
    timed_out: Arc<AtomicBool>,
    watchdog: Option<JoinHandle<std::io::Result<ExitStatus>>>,
    stderr: Option<JoinHandle<Vec<u8>>>,
    timeout: Duration,
}

/// Spawn `cmd` with piped stdio; a missing executable is [`CoreError::FfmpegMissing`].
pub(crate) fn spawn(
    mut cmd: Command,
    timeout: Duration,
    with_stdin: bool,
) -> Result<Running, CoreError> {
    cmd.stdin(if with_stdin {
        Stdio::piped()
    } else {
        Stdio::null()
    })
    .stdout(Stdio::piped())
    .stderr(Stdio::piped());
    let mut child = cmd.spawn().map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound | std::io::ErrorKind::PermissionDenied => {
            CoreError::FfmpegMissing
        }
        _ => CoreError::Io(e),
    })?;
    let stdin = child.stdin.take();
    let stdout = child.stdout.take();
    let stderr = child.stderr.take().map(drain_stderr);
    let kill = Arc::new(AtomicBool::new(false));
    let timed_out = Arc::new(AtomicBool::new(false));
    let watchdog = {
        let (kill, timed_out) = (kill.clone(), timed_out.clone());
        std::thread::spawn(move || watch(child, timeout, &kill, &timed_out))
    };
    Ok(Running {
        stdin,
        stdout,
        kill,
        timed_out,
        watchdog: Some(watchdog),
        stderr,
        timeout,
    })
}

fn watch(
    mut child: Child,
    timeout: Duration,
    kill: &AtomicBool,
    timed_out: &AtomicBool,
) -> std::io::Result<ExitStatus> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(status);
        }
        let late = Instant::now() >= deadline;
        if late || kill.load(Ordering::Relaxed) {
            timed_out.store(late, Ordering::Relaxed);
            let _ = child.kill();
            return child.wait();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn drain_stderr(mut err: ChildStderr) -> JoinHandle<Vec<u8>> {
    std::thread::spawn(move || {
        let mut kept = Vec::new();
        let mut buf = [0u8; 8192];
        while let Ok(n) = err.read(&mut buf) {
            if n == 0 {
                break;
            }
            kept.extend_from_slice(&buf[..n]);
            if kept.len() > 2 * STDERR_KEEP {
                kept.drain(..kept.len() - STDERR_KEEP);
            }
        }
        if kept.len() > STDERR_KEEP {
            kept.drain(..kept.len() - STDERR_KEEP);
        }
        kept
    })
}

/// How a child ended.
pub(crate) struct Finished {
    pub(crate) status: ExitStatus,
    pub(crate) stderr: String,
}

impl Running {
    /// Ask the watchdog to kill the child now.
    pub(crate) fn kill(&self) {
        self.kill.store(true, Ordering::Relaxed);
    }

    /// Close our pipe ends, wait for the exit and collect stderr.
    /// A timeout is [`CoreError::Timeout`].
    pub(crate) fn wait(mut self) -> Result<Finished, CoreError> {
        drop(self.stdin.take());
        drop(self.stdout.take());
        let status = self
            .watchdog
            .take()
            .and_then(|w| w.join().ok())
            .ok_or_else(|| CoreError::Io(std::io::Error::other("ffmpeg watchdog panicked")))??;
        let stderr = self
            .stderr
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        if self.timed_out.load(Ordering::Relaxed) {
            return Err(CoreError::Timeout(self.timeout));
        }
        Ok(Finished {
            status,
            stderr: String::from_utf8_lossy(&stderr).trim().to_string(),
        })
    }

    /// Write all of `data` to stdin, mapping a closed pipe to the child's error.
    pub(crate) fn write_stdin(&mut self, data: &[u8]) -> std::io::Result<()> {
        match self.stdin.as_mut() {
            Some(s) => s.write_all(data),
            None => Err(std::io::Error::from(std::io::ErrorKind::BrokenPipe)),
        }
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        // An abandoned child must not outlive us, nor keep writing files
        // its owner is about to delete: kill it and wait for the exit.
        if let Some(w) = self.watchdog.take() {
            self.kill();
            drop(self.stdin.take());
            drop(self.stdout.take());
            let _ = w.join();
        }
    }
}

#[derive(Debug, Deserialize)]
struct ProbeOut {
    #[serde(default)]
    streams: Vec<ProbeStream>,
    format: Option<ProbeFormat>,
}

#[derive(Debug, Deserialize)]
struct ProbeStream {
    codec_type: Option<String>,
    codec_name: Option<String>,
    width: Option<u32>,
    height: Option<u32>,
    avg_frame_rate: Option<String>,
    r_frame_rate: Option<String>,
    nb_frames: Option<String>,
    nb_read_packets: Option<String>,
    #[serde(default)]
    side_data_list: Vec<SideData>,
    #[serde(default)]
    tags: std::collections::BTreeMap<String, serde_json::Value>,
}

#[derive(Debug, Deserialize)]
struct SideData {
    rotation: Option<f64>,
}

impl ProbeStream {
    /// True when ffmpeg's autorotation turns the picture by a quarter turn,
    /// so decoded frames have width and height swapped.
    fn quarter_turn(&self) -> bool {
        let from_matrix = self.side_data_list.iter().filter_map(|d| d.rotation);
        let from_tag = self.tags.get("rotate").and_then(|v| match v {
            serde_json::Value::String(s) => s.parse::<f64>().ok(),
            other => other.as_f64(),
        });
        from_matrix
            .chain(from_tag)
            .next()
            .is_some_and(|r| (r.round() as i64).rem_euclid(180) == 90)
    }
}

#[derive(Debug, Deserialize)]
struct ProbeFormat {
    format_name: Option<String>,
    nb_streams: Option<u64>,
}

/// Probe with ffprobe, counting the video packets (a demux pass, no decode)
/// for an exact frame count.
pub(crate) fn probe(path: &Path, limits: &MediaLimits) -> Result<VideoInfo, CoreError> {
    refuse_text(path)?;
    let mut cmd = Command::new(&limits.ffprobe);
    cmd.args(["-v", "error"])
        .args(input_guard_args())
        .args(["-print_format", "json", "-show_streams", "-show_format"])
        .args(["-select_streams", "v:0", "-count_packets"])
        .arg("-i")
        .arg(file_url(path)?);
    let mut run = spawn(cmd, limits.ffmpeg_timeout, false)?;
    let mut json = Vec::new();
    if let Some(out) = run.stdout.as_mut() {
        out.take(4 << 20).read_to_end(&mut json)?;
    }
    let done = run.wait()?;
    if !done.status.success() {
        return Err(CoreError::Corrupt(ffmpeg_message(
            &done.stderr,
            "ffprobe failed",
        )));
    }
    let parsed: ProbeOut = serde_json::from_slice(&json)
        .map_err(|e| CoreError::Corrupt(format!("unreadable ffprobe output: {e}")))?;
    if parsed.format.as_ref().and_then(|f| f.nb_streams) == Some(0) {
        return Err(CoreError::Corrupt(ffmpeg_message(
            &done.stderr,
            "the container holds no streams (truncated?)",
        )));
    }
    let stream = parsed
        .streams
        .iter()
        .find(|s| s.codec_type.as_deref() == Some("video"))
        .ok_or_else(|| CoreError::Unsupported("the file has no video stream".into()))?;
    let (width, height) = match (stream.width, stream.height) {
        (Some(w), Some(h)) if stream.quarter_turn() => (h, w),
        (Some(w), Some(h)) => (w, h),
        _ => {
            return Err(CoreError::Corrupt(
                "the video stream has no frame size".into(),
            ))
        }
    };
    check_size(width, height, limits)?;
    let read: u64 = stream
        .nb_read_packets
        .as_deref()
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    let declared: Option<u64> = stream.nb_frames.as_deref().and_then(|n| n.parse().ok());
    if says_truncated(&done.stderr) || declared.is_some_and(|d| read < d) {
        return Err(CoreError::Corrupt(format!(
            "truncated: {read} of {} frames readable: {}",
            declared.map_or("?".to_string(), |d| d.to_string()),
            ffmpeg_message(&done.stderr, "")
        )));
    }
    if read == 0 {
        return Err(CoreError::NoFrames);
    }
    check_frames(read, limits)?;
    let fps = [&stream.avg_frame_rate, &stream.r_frame_rate]
        .into_iter()
        .filter_map(|r| r.as_deref().and_then(parse_rate))
        .next()
        .unwrap_or(DEFAULT_FPS);
    Ok(VideoInfo {
        width,
        height,
        frame_count: read,
        fps,
        container: parsed
            .format
            .and_then(|f| f.format_name)
            .unwrap_or_else(|| "unknown".into()),
        codec: stream.codec_name.clone(),
    })
}

/// True when ffmpeg's errors say the data ends early (demuxers report it
/// but still exit 0: mov "partial file", matroska "File ended prematurely").
fn says_truncated(stderr: &str) -> bool {
    let s = stderr.to_ascii_lowercase();
    ["partial file", "ended prematurely", "truncat"]
        .iter()
        .any(|m| s.contains(m))
}

/// `"30000/1001"` → 29.97; zero or invalid rates → None.
fn parse_rate(r: &str) -> Option<f64> {
    let (n, d) = r.split_once('/')?;
    let (n, d): (f64, f64) = (n.parse().ok()?, d.parse().ok()?);
    let fps = n / d;
    (fps.is_finite() && fps > 0.0 && fps <= 1000.0).then_some(fps)
}

/// The last few lines of ffmpeg's stderr, or `fallback` when it said nothing.
pub(crate) fn ffmpeg_message(stderr: &str, fallback: &str) -> String {
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    if lines.is_empty() {
        return fallback.to_string();
    }
    lines[lines.len().saturating_sub(4)..].join("; ")
}
