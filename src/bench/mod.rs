//! `vsynth bench <suite> --json`: the measured goals of the issues.
//!
//! Timings are medians of repeated runs; baselines are measured in the same run.

use std::collections::BTreeMap;
use std::time::Instant;

type BenchResult = Result<BTreeMap<String, f64>, Box<dyn std::error::Error + Send + Sync>>;

pub async fn run(suite: &str, quick: bool, long: bool, load_secs: Option<u64>) -> BenchResult {
    if long && suite == "media" {
        // Real length through the real server: its own process and metrics.
        return long_media::run(quick).await;
    }
    let mut metrics = run_suite(suite, quick, load_secs).await?;
    if long && suite == "traffic" {
        let m = tokio::task::spawn_blocking(move || {
            vsynth_bench::traffic::bench::long_analysis_metrics(quick)
        })
        .await??;
        metrics.extend(m);
    }
    // The service suite's work happens in the server child process, not here.
    if suite != "service" {
        if let Some(mb) = peak_rss_mb() {
            metrics.insert("peak_rss_mb".into(), mb);
        }
    }
    Ok(metrics)
}

/// Peak resident set size of this process (Linux `VmHWM`), in MB.
fn peak_rss_mb() -> Option<f64> {
    proc_status_mb("self", "VmHWM")
}

/// A memory line (`VmRSS`, `VmHWM`, ...) of `/proc/<pid>/status`, in MB.
pub fn proc_status_mb(pid: &str, field: &str) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb / 1024.0)
}

async fn run_suite(suite: &str, quick: bool, load_secs: Option<u64>) -> BenchResult {
    match suite {
        "media" => tokio::task::spawn_blocking(move || media(quick)).await?,
        "service" => service::run(quick, load_secs).await,
        "traffic" => {
            tokio::task::spawn_blocking(move || {
                vsynth_bench::traffic::bench_metrics(quick).map_err(Into::into)
            })
            .await?
        }
        "sprites" => {
            tokio::task::spawn_blocking(move || {
                vsynth_bench::sprites::bench_metrics(quick).map_err(Into::into)
            })
            .await?
        }
        "pose" => {
            tokio::task::spawn_blocking(move || {
                flatten(&vsynth_bench::pose::bench_metrics(quick).map_err(|e| e.to_string())?)
            })
            .await?
        }
        "panorama" => {
            tokio::task::spawn_blocking(move || {
                flatten(&vsynth_bench::panorama::bench::bench(quick).map_err(|e| e.to_string())?)
            })
            .await?
        }
        "peers" => tokio::task::spawn_blocking(move || peers::run(quick)).await?,
        other => Err(format!(
            "unknown bench suite `{other}`; suites: media, service, traffic, sprites, pose, panorama, peers"
        )
        .into()),
    }
}

/// The numeric fields of a crate's bench report as `name → value`
/// (nested objects joined with `.`, booleans as 0/1).
fn flatten(report: &impl serde::Serialize) -> BenchResult {
    fn walk(prefix: &str, v: &serde_json::Value, out: &mut BTreeMap<String, f64>) {
        let key = |k: &str| {
            if prefix.is_empty() {
                k.to_string()
            } else {
                format!("{prefix}.{k}")
            }
        };
        match v {
            serde_json::Value::Number(n) => {
                if let Some(x) = n.as_f64() {
                    out.insert(prefix.to_string(), x);
                }
            }
            serde_json::Value::Bool(b) => {
                out.insert(prefix.to_string(), f64::from(u8::from(*b)));
            }
            serde_json::Value::Object(m) => {
                for (k, v) in m {
                    walk(&key(k), v, out);
                }
            }
            _ => {}
        }
    }
    let mut out = BTreeMap::new();
    walk("", &serde_json::to_value(report)?, &mut out);
    Ok(out)
}

pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        return f64::NAN;
    }
    v[v.len() / 2]
}

pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let idx = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[idx.min(sorted.len() - 1)]
}

/// Temporal median of 200 frames of 1920×1080 RGB.
fn media(quick: bool) -> BenchResult {
    use vsynth_core::background::{temporal_median, MedianParams};
    use vsynth_core::video::MemorySource;
    let (w, h, n) = if quick {
        (640, 360, 50)
    } else {
        (1920, 1080, 200)
    };
    let mut seed = 0x9e3779b97f4a7c15u64;
    let frames: Vec<vsynth_core::Frame> = (0..n)
        .map(|_| {
            let mut f = vsynth_core::Frame::new(w, h);
            for p in f.iter_mut() {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                *p = (seed >> 56) as u8;
            }
            f
        })
        .collect();
    let mut src = MemorySource::new(frames, 25.0)?;
    let mut times = Vec::new();
    for _ in 0..3 {
        let t = Instant::now();
        let bg = temporal_median(&mut src, &MedianParams::default(), &vsynth_core::NoProgress)?;
        times.push(t.elapsed().as_secs_f64());
        std::hint::black_box(bg);
    }
    let key = if quick {
        "median_bg_s_50x360p"
    } else {
        "median_bg_s_200x1080p"
    };
    let mut m = BTreeMap::from([(key.to_string(), median(times))]);
    if !quick {
        if let Some(np) = numpy_median_seconds(w, h, n) {
            m.insert("numpy_median_s_200x1080p".into(), np);
            m.insert("speedup_vs_numpy".into(), np / m[key]);
        }
    }
    Ok(m)
}

/// The same median with numpy, when python3 with numpy is installed (the baseline).
fn numpy_median_seconds(w: u32, h: u32, n: u32) -> Option<f64> {
    let script = format!(
        "import numpy as np, time\na = np.random.randint(0, 256, size=({n}, {h}, {w}, 3), dtype=np.uint8)\nt = time.perf_counter()\nnp.median(a, axis=0)\nprint(time.perf_counter() - t)"
    );
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    String::from_utf8_lossy(&out.stdout).trim().parse().ok()
}

pub mod load;
pub mod long_media;
pub mod peers;
pub mod service;
