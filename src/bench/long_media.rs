//! `vsynth bench media --long`: real footage at real length, through the
//! real server and API (issue "Real footage at real length").
//!
//! A 10-minute 1920×1080 25 fps clip is rendered from the procedural
//! traffic scene ([`vsynth_bench::traffic::long_clip::LongClip`], 5 vehicles with
//! exact annotations) and encoded with ffmpeg (libx264, keyframes every 2 s)
//! once into `target/bench-media/`; a second, 60 s clip with x264's default
//! keyframe interval (250 frames) measures random access on long groups of
//! pictures. A `vsynth serve` child process then receives the upload, serves
//! random frames, runs `traffic.propose`, `traffic.analyze` (the 5 exact
//! annotations) and a 60 s 1080p `traffic.synthesize` jam, while a sampler
//! thread records the data directory's size. `--quick` shrinks everything
//! to seconds of 320×180 (a smoke run of the same flow).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use vsynth_core::video::{self, FrameSource, MediaLimits};

use super::BenchResult;
use crate::spawn::ServerProcess;
use crate::storage::dir_bytes;

struct Sizes {
    w: u32,
    h: u32,
    secs: f64,
    synth_secs: f64,
}

pub async fn run(quick: bool) -> BenchResult {
    let s = if quick {
        Sizes {
            w: 320,
            h: 180,
            secs: 40.0,
            synth_secs: 6.0,
        }
    } else {
        Sizes {
            w: 1920,
            h: 1080,
            secs: 600.0,
            synth_secs: 60.0,
        }
    };
    let limits = MediaLimits::default();
    if !video::ffmpeg_available(&limits) {
        return Err("bench media --long needs ffmpeg and ffprobe".into());
    }
    let cache = bench_dir();
    std::fs::create_dir_all(&cache)?;
    let (w, h, secs) = (s.w, s.h, s.secs);
    let clip_path = cache.join(format!("long_{w}x{h}_{secs}s.mp4"));
    let clip_annotations = cache.join(format!("long_{w}x{h}_{secs}s.json"));
    let mut m = BTreeMap::new();
    {
        let (p, a) = (clip_path.clone(), clip_annotations.clone());
        let t = Instant::now();
        let made =
            tokio::task::spawn_blocking(move || render_clip(&p, &a, w, h, secs, None)).await??;
        if made {
            m.insert(
                "long_clip_render_encode_s".into(),
                t.elapsed().as_secs_f64(),
            );
        }
    }
    let gop_secs = if quick { 20.0 } else { 60.0 };
    let gop_path = cache.join(format!("gop250_{w}x{h}_{gop_secs}s.mp4"));
    {
        let p = gop_path.clone();
        let a = cache.join("gop250.json");
        tokio::task::spawn_blocking(move || render_clip(&p, &a, w, h, gop_secs, Some(250)))
            .await??;
    }
    let annotations: Value = serde_json::from_slice(&std::fs::read(&clip_annotations)?)?;
    let upload_bytes = std::fs::metadata(&clip_path)?.len();
    m.insert("long_clip_mb".into(), upload_bytes as f64 / 1e6);

    let dir = tempfile::tempdir_in(&cache)?;
    let data = dir.path().join("data");
    let exe = std::env::current_exe()?;
    let server = ServerProcess::start(&exe, &data, &[])?;
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(3600))
        .build()?;
    let auth = format!("Bearer {}", server.key);
    let api = Api {
        client: &client,
        server: &server,
        auth: &auth,
    };

    // The data directory's size, sampled while everything runs.
    let base = dir_bytes(&data);
    let peak = Arc::new(AtomicU64::new(base));
    let stop = Arc::new(AtomicBool::new(false));
    let sampler = {
        let (peak, stop, data) = (peak.clone(), stop.clone(), data.clone());
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                peak.fetch_max(dir_bytes(&data), Ordering::Relaxed);
                std::thread::sleep(Duration::from_millis(250));
            }
        })
    };

    let t0 = Instant::now();
    let asset = api.upload(&clip_path).await?;
    m.insert("long_upload_s".into(), t0.elapsed().as_secs_f64());
    let id = asset["id"].as_str().unwrap_or_default().to_string();
    let frames = asset["video"]["frame_count"].as_u64().unwrap_or(0);
    m.insert("long_frame_count".into(), frames as f64);

    // Random frames, cold, the first straight after the upload.
    let (times, first) = api.random_frames(&id, frames, 40, 7).await?;
    let (p50, p99) = (
        super::percentile(&times, 0.5),
        super::percentile(&times, 0.99),
    );
    m.insert("random_frame_ms_first".into(), first);
    m.insert("random_frame_ms_p50".into(), p50);
    m.insert("random_frame_ms_p99".into(), p99);

    let t = Instant::now();
    let propose = api
        .run(json!({"kind": "traffic.propose", "inputs": {"video": id}}))
        .await?;
    m.insert("long_propose_s".into(), t.elapsed().as_secs_f64());
    m.insert(
        "long_upload_to_proposals_s".into(),
        t0.elapsed().as_secs_f64(),
    );
    let proposals: Value = api.output_json(&propose, "proposals").await?;
    m.insert(
        "long_proposals".into(),
        proposals["vehicles"].as_array().map_or(0, Vec::len) as f64,
    );

    let t = Instant::now();
    let analyze = api
        .run(json!({"kind": "traffic.analyze", "inputs": {"video": id},
            "params": {"vehicles": annotations}}))
        .await?;
    m.insert("long_analyze_s".into(), t.elapsed().as_secs_f64());
    let scene = analyze["id"].as_str().unwrap_or_default().to_string();

    let t = Instant::now();
    let synth = api
        .run(json!({"kind": "traffic.synthesize", "inputs": {"scene": scene},
            "params": {"preset": "jam", "preset_options": {"duration_s": s.synth_secs, "seed": 3}}}))
        .await?;
    let key = if quick {
        "synth_quick"
    } else {
        "synth_60s_1080p"
    };
    m.insert(format!("{key}_s"), t.elapsed().as_secs_f64());
    let out = synth["outputs"]
        .as_array()
        .and_then(|o| o.iter().find(|o| o["name"] == "video"))
        .cloned()
        .unwrap_or(Value::Null);
    m.insert(
        format!("{key}_output_mb"),
        out["bytes"].as_f64().unwrap_or(f64::NAN) / 1e6,
    );
    let url = out["url"].as_str().unwrap_or_default().to_string();
    let n_out = out["video"]["frame_count"].as_u64().unwrap_or(1);
    let mut out_times = Vec::new();
    for k in 0..10u64 {
        let n = (k * 7919) % n_out;
        let t = Instant::now();
        api.get_ok(&format!("{url}/frames/{n}")).await?;
        out_times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    out_times.sort_by(|a, b| a.total_cmp(b));
    m.insert(
        "output_frame_ms_p50".into(),
        super::percentile(&out_times, 0.5),
    );

    stop.store(true, Ordering::Relaxed);
    let _ = sampler.join();
    let peak = peak.load(Ordering::Relaxed).max(dir_bytes(&data));
    // Growth beyond the uploaded file itself (which the store keeps).
    m.insert(
        "long_peak_extra_disk_mb".into(),
        peak.saturating_sub(base + upload_bytes) as f64 / 1e6,
    );
    if let Some(mb) = super::proc_status_mb(&server.pid().to_string(), "VmHWM") {
        m.insert("long_peak_rss_mb".into(), mb);
    }

    // Random access on a clip with 250-frame groups of pictures.
    let gop = api.upload(&gop_path).await?;
    let gid = gop["id"].as_str().unwrap_or_default().to_string();
    let gframes = gop["video"]["frame_count"].as_u64().unwrap_or(0);
    let (gtimes, _) = api.random_frames(&gid, gframes, 40, 11).await?;
    m.insert(
        "random_frame_ms_p50_gop250".into(),
        super::percentile(&gtimes, 0.5),
    );
    m.insert(
        "random_frame_ms_p99_gop250".into(),
        super::percentile(&gtimes, 0.99),
    );
    Ok(m)
}

struct Api<'a> {
    client: &'a reqwest::Client,
    server: &'a ServerProcess,
    auth: &'a str,
}

type Res<T> = Result<T, Box<dyn std::error::Error + Send + Sync>>;

impl Api<'_> {
    async fn upload(&self, path: &Path) -> Res<Value> {
        let file = tokio::fs::File::open(path).await?;
        let body = reqwest::Body::wrap_stream(tokio_util::io::ReaderStream::new(file));
        let r = self
            .client
            .post(self.server.url("/v1/assets"))
            .header("authorization", self.auth)
            .header("content-type", "video/mp4")
            .body(body)
            .send()
            .await?;
        let status = r.status();
        let v: Value = r.json().await?;
        if !status.is_success() {
            return Err(format!("upload: {status} {v}").into());
        }
        Ok(v)
    }

    async fn get_ok(&self, path: &str) -> Res<bytes::Bytes> {
        let r = self
            .client
            .get(self.server.url(path))
            .header("authorization", self.auth)
            .send()
            .await?;
        let status = r.status();
        let b = r.bytes().await?;
        if !status.is_success() {
            return Err(format!("GET {path}: {status} {}", String::from_utf8_lossy(&b)).into());
        }
        Ok(b)
    }

    /// `count` cold random frame reads: their times (ms) sorted, and the
    /// very first request's time.
    async fn random_frames(
        &self,
        id: &str,
        frames: u64,
        count: usize,
        seed: u64,
    ) -> Res<(Vec<f64>, f64)> {
        let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        let mut times = Vec::with_capacity(count);
        for _ in 0..count {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let n = s % frames.max(1);
            let t = Instant::now();
            self.get_ok(&format!("/v1/assets/{id}/frames/{n}")).await?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let first = times.first().copied().unwrap_or(f64::NAN);
        times.sort_by(|a, b| a.total_cmp(b));
        Ok((times, first))
    }

    /// Submit a job and poll it to a terminal status; errors unless it succeeded.
    async fn run(&self, body: Value) -> Res<Value> {
        let r = self
            .client
            .post(self.server.url("/v1/jobs"))
            .header("authorization", self.auth)
            .json(&body)
            .send()
            .await?;
        let status = r.status();
        let job: Value = r.json().await?;
        if !status.is_success() {
            return Err(format!("submit {}: {status} {job}", body["kind"]).into());
        }
        let id = job["id"].as_str().unwrap_or_default().to_string();
        loop {
            tokio::time::sleep(Duration::from_millis(250)).await;
            let j: Value = serde_json::from_slice(&self.get_ok(&format!("/v1/jobs/{id}")).await?)?;
            match j["status"].as_str() {
                Some("succeeded") => return Ok(j),
                Some("failed" | "canceled") => {
                    return Err(format!("{} {}: {}", body["kind"], j["status"], j["error"]).into())
                }
                _ => {}
            }
        }
    }

    async fn output_json(&self, job: &Value, name: &str) -> Res<Value> {
        let id = job["id"].as_str().unwrap_or_default();
        let b = self
            .get_ok(&format!("/v1/jobs/{id}/outputs/{name}"))
            .await?;
        Ok(serde_json::from_slice(&b)?)
    }
}

/// Where the rendered clips are kept between runs.
fn bench_dir() -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("target"));
    target.join("bench-media")
}

/// Render the long procedural clip and encode it (H.264, CRF 23, keyframes
/// every `gop` frames or 2 s), with its exact annotations beside it.
/// Returns false when both files already exist.
fn render_clip(
    path: &Path,
    annotations: &Path,
    w: u32,
    h: u32,
    secs: f64,
    gop: Option<u32>,
) -> Res<bool> {
    if path.is_file() && annotations.is_file() {
        return Ok(false);
    }
    let mut clip = vsynth_bench::traffic::long_clip::LongClip::new(w, h, 25.0, secs, 5, 6.0, 21);
    let tmp = path.with_extension("part.mp4");
    let gop = gop.unwrap_or(50).to_string();
    let mut cmd = std::process::Command::new("ffmpeg");
    cmd.args(["-nostdin", "-v", "error", "-y", "-f", "rawvideo"])
        .args(["-pix_fmt", "rgb24", "-s", &format!("{w}x{h}"), "-r", "25"])
        .args(["-i", "pipe:0", "-c:v", "libx264", "-preset", "veryfast"])
        .args(["-crf", "23", "-g", &gop, "-pix_fmt", "yuv420p"])
        .args(["-movflags", "+faststart"])
        .arg(&tmp)
        .stdin(std::process::Stdio::piped());
    let mut child = cmd.spawn()?;
    {
        use std::io::Write;
        let stdin = child.stdin.as_mut().ok_or("no ffmpeg stdin")?;
        for f in 0..clip.info().frame_count {
            stdin.write_all(clip.frame(f)?.as_raw())?;
        }
    }
    drop(child.stdin.take());
    if !child.wait()?.success() {
        return Err("ffmpeg failed to encode the bench clip".into());
    }
    std::fs::rename(&tmp, path)?;
    std::fs::write(annotations, serde_json::to_vec(&clip.annotations)?)?;
    Ok(true)
}
