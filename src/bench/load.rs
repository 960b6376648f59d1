//! The service load test: for a bounded time, 200 clients poll job status,
//! 20 clients upload (and delete) videos, and CPU jobs keep every worker
//! thread busy. Reports throughput, status latency percentiles, 5xx and
//! transport errors, and the server's memory trend after warm-up.
//!
//! Used by `vsynth bench service` (10 minutes; `--quick` 20 s; `--load-secs`)
//! and by `scripts/load.sh`.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

use super::{percentile, BenchResult};
use crate::spawn::ServerProcess;

/// Shape of the load; the defaults are the (200 pollers, 20 uploaders).
#[derive(Debug, Clone)]
pub struct LoadSpec {
    pub duration: Duration,
    pub pollers: usize,
    /// Pause between one poller's requests (a harness polling 4× a second).
    pub poll_interval: Duration,
    pub uploaders: usize,
    /// Pause between one uploader's uploads.
    pub upload_interval: Duration,
    /// Queued CPU jobs kept ahead of the workers.
    pub queue_depth: usize,
}

impl Default for LoadSpec {
    fn default() -> Self {
        Self {
            duration: Duration::from_secs(600),
            pollers: 200,
            poll_interval: Duration::from_millis(250),
            uploaders: 20,
            upload_interval: Duration::from_millis(500),
            queue_depth: 8,
        }
    }
}

#[derive(Default)]
struct Tally {
    status_ms: Mutex<Vec<f64>>,
    requests: AtomicU64,
    errors_5xx: AtomicU64,
    errors_transport: AtomicU64,
    errors_4xx: AtomicU64,
    uploads: AtomicU64,
    upload_bytes: AtomicU64,
}

impl Tally {
    fn count(&self, r: &Result<reqwest::Response, reqwest::Error>) {
        self.requests.fetch_add(1, Ordering::Relaxed);
        match r {
            Ok(r) if r.status().is_server_error() => {
                self.errors_5xx.fetch_add(1, Ordering::Relaxed);
            }
            // 429 is the service doing its job, not an error.
            Ok(r) if r.status().is_client_error() && r.status() != 429 => {
                self.errors_4xx.fetch_add(1, Ordering::Relaxed);
            }
            Ok(_) => {}
            Err(_) => {
                self.errors_transport.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// Resident set size of a process in MB (Linux `VmRSS`).
pub fn rss_mb(pid: u32) -> Option<f64> {
    super::proc_status_mb(&pid.to_string(), "VmRSS")
}

/// Least-squares slope of `(t, y)` samples.
fn slope(samples: &[(f64, f64)]) -> f64 {
    let n = samples.len() as f64;
    if n < 2.0 {
        return 0.0;
    }
    let mt = samples.iter().map(|s| s.0).sum::<f64>() / n;
    let my = samples.iter().map(|s| s.1).sum::<f64>() / n;
    let num: f64 = samples.iter().map(|s| (s.0 - mt) * (s.1 - my)).sum();
    let den: f64 = samples.iter().map(|s| (s.0 - mt).powi(2)).sum();
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// Run the load against `server`; `cpu_asset` is a video whose median jobs
/// keep a worker busy for a while, `upload` the bytes each uploader sends.
pub async fn run(
    server: &ServerProcess,
    spec: &LoadSpec,
    cpu_asset: &str,
    upload: Arc<Vec<u8>>,
    workers: usize,
) -> BenchResult {
    let client = reqwest::Client::builder()
        .pool_max_idle_per_host(spec.pollers + spec.uploaders + 8)
        .timeout(Duration::from_secs(60))
        .build()?;
    let auth = format!("Bearer {}", server.key);
    let tally = Arc::new(Tally::default());
    let stop = Arc::new(AtomicBool::new(false));
    let job_ids: Arc<Mutex<Vec<String>>> = Arc::default();
    let completed = Arc::new(AtomicU64::new(0));
    let mut tasks = tokio::task::JoinSet::new();

    // Keep `queue_depth` CPU jobs queued or running.
    {
        let (client, auth, stop, ids, tally, completed) = (
            client.clone(),
            auth.clone(),
            stop.clone(),
            job_ids.clone(),
            tally.clone(),
            completed.clone(),
        );
        let (jobs_url, asset) = (server.url("/v1/jobs"), cpu_asset.to_string());
        let depth = spec.queue_depth.max(workers + 1);
        tasks.spawn(async move {
            let mut live: Vec<String> = Vec::new();
            while !stop.load(Ordering::Relaxed) {
                let mut still = Vec::new();
                for id in live.drain(..) {
                    let r = client
                        .get(format!("{jobs_url}/{id}"))
                        .header("authorization", &auth)
                        .send()
                        .await;
                    tally.count(&r);
                    let done = match r {
                        Ok(r) => r
                            .json::<Value>()
                            .await
                            .map(|j| !matches!(j["status"].as_str(), Some("queued" | "running")))
                            .unwrap_or(false),
                        Err(_) => false,
                    };
                    if done {
                        completed.fetch_add(1, Ordering::Relaxed);
                    } else {
                        still.push(id);
                    }
                }
                live = still;
                while live.len() < depth {
                    let r = client
                        .post(&jobs_url)
                        .header("authorization", &auth)
                        .json(&json!({"kind": "background.median", "inputs": {"video": asset}}))
                        .send()
                        .await;
                    tally.count(&r);
                    let Ok(r) = r else { break };
                    let Ok(j) = r.json::<Value>().await else {
                        break;
                    };
                    let Some(id) = j["id"].as_str() else { break };
                    live.push(id.to_string());
                    if let Ok(mut all) = ids.lock() {
                        all.push(id.to_string());
                    }
                }
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
        });
    }
    // Wait until there is something to poll.
    let t0 = Instant::now();
    while job_ids.lock().map(|j| j.is_empty()).unwrap_or(true) && t0.elapsed().as_secs() < 30 {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    for c in 0..spec.pollers {
        let (client, auth, stop, ids, tally) = (
            client.clone(),
            auth.clone(),
            stop.clone(),
            job_ids.clone(),
            tally.clone(),
        );
        let (base, interval) = (server.url("/v1/jobs"), spec.poll_interval);
        tasks.spawn(async move {
            // Spread the pollers over one interval so they do not beat in step.
            tokio::time::sleep(interval.mul_f64(c as f64 / 200.0)).await;
            let mut n = c;
            while !stop.load(Ordering::Relaxed) {
                let id = ids
                    .lock()
                    .ok()
                    .and_then(|v| (!v.is_empty()).then(|| v[n % v.len()].clone()));
                n = n.wrapping_add(7);
                if let Some(id) = id {
                    let t = Instant::now();
                    let r = client
                        .get(format!("{base}/{id}"))
                        .header("authorization", &auth)
                        .send()
                        .await;
                    let ok = matches!(&r, Ok(r) if r.status().is_success());
                    tally.count(&r);
                    if ok {
                        if let Ok(mut l) = tally.status_ms.lock() {
                            l.push(t.elapsed().as_secs_f64() * 1000.0);
                        }
                    }
                }
                tokio::time::sleep(interval).await;
            }
        });
    }
    for _ in 0..spec.uploaders {
        let (client, auth, stop, tally, upload) = (
            client.clone(),
            auth.clone(),
            stop.clone(),
            tally.clone(),
            upload.clone(),
        );
        let (url, interval) = (server.url("/v1/assets"), spec.upload_interval);
        tasks.spawn(async move {
            while !stop.load(Ordering::Relaxed) {
                let r = client
                    .post(&url)
                    .header("authorization", &auth)
                    .header("content-type", "video/x-yuv4mpeg")
                    .body(upload.as_ref().clone())
                    .send()
                    .await;
                tally.count(&r);
                if let Ok(r) = r {
                    if r.status() == 201 {
                        tally.uploads.fetch_add(1, Ordering::Relaxed);
                        tally
                            .upload_bytes
                            .fetch_add(upload.len() as u64, Ordering::Relaxed);
                        // Delete it again so the disk does not fill over 10 minutes.
                        if let Ok(a) = r.json::<Value>().await {
                            if let Some(id) = a["id"].as_str() {
                                let d = client
                                    .delete(format!("{url}/{id}"))
                                    .header("authorization", &auth)
                                    .send()
                                    .await;
                                tally.count(&d);
                            }
                        }
                    }
                }
                tokio::time::sleep(interval).await;
            }
        });
    }

    // Sample the server's memory every 2 s; the trend counts after a 20 % warm-up.
    let pid = server.pid();
    let start = Instant::now();
    let mut rss = Vec::new();
    while start.elapsed() < spec.duration {
        tokio::time::sleep(Duration::from_secs(2).min(spec.duration)).await;
        if let Some(mb) = rss_mb(pid) {
            rss.push((start.elapsed().as_secs_f64(), mb));
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    while tasks.join_next().await.is_some() {}

    let warm = elapsed * 0.2;
    let after: Vec<(f64, f64)> = rss.iter().copied().filter(|s| s.0 >= warm).collect();
    let mut lat = tally
        .status_ms
        .lock()
        .map(|l| l.clone())
        .unwrap_or_default();
    lat.sort_by(|a, b| a.total_cmp(b));
    let mut m = BTreeMap::new();
    m.insert("load_seconds".into(), elapsed);
    m.insert("load_pollers".into(), spec.pollers as f64);
    m.insert("load_uploaders".into(), spec.uploaders as f64);
    m.insert("status_requests".into(), lat.len() as f64);
    m.insert("status_requests_per_s".into(), lat.len() as f64 / elapsed);
    m.insert(
        "load_requests_per_s".into(),
        tally.requests.load(Ordering::Relaxed) as f64 / elapsed,
    );
    m.insert("status_p50_ms".into(), percentile(&lat, 0.50));
    m.insert("status_p99_ms".into(), percentile(&lat, 0.99));
    m.insert("status_p999_ms".into(), percentile(&lat, 0.999));
    m.insert(
        "errors_5xx".into(),
        tally.errors_5xx.load(Ordering::Relaxed) as f64,
    );
    m.insert(
        "errors_transport".into(),
        tally.errors_transport.load(Ordering::Relaxed) as f64,
    );
    m.insert(
        "errors_4xx".into(),
        tally.errors_4xx.load(Ordering::Relaxed) as f64,
    );
    m.insert(
        "load_uploads".into(),
        tally.uploads.load(Ordering::Relaxed) as f64,
    );
    m.insert(
        "load_upload_mb_per_s".into(),
        tally.upload_bytes.load(Ordering::Relaxed) as f64 / 1e6 / elapsed,
    );
    m.insert(
        "load_jobs_completed".into(),
        completed.load(Ordering::Relaxed) as f64,
    );
    m.insert("rss_growth_mb_per_h".into(), slope(&after) * 3600.0);
    if let (Some(first), Some(last)) = (after.first(), rss.last()) {
        m.insert("rss_after_warmup_mb".into(), first.1);
        m.insert("rss_end_mb".into(), last.1);
    }
    if let Some(peak) = rss.iter().map(|s| s.1).reduce(f64::max) {
        m.insert("rss_peak_mb".into(), peak);
    }
    // Leave no work behind.
    let ids = job_ids.lock().map(|v| v.clone()).unwrap_or_default();
    for id in ids {
        let _ = client
            .post(server.url(&format!("/v1/jobs/{id}/cancel")))
            .header("authorization", &auth)
            .send()
            .await;
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_slope_of_a_line_is_its_gradient_and_flat_data_has_none() {
        let line: Vec<_> = (0..10).map(|i| (i as f64, 3.0 + 0.5 * i as f64)).collect();
        assert!((slope(&line) - 0.5).abs() < 1e-12);
        let flat: Vec<_> = (0..10).map(|i| (i as f64, 7.0)).collect();
        assert_eq!(slope(&flat), 0.0);
        assert_eq!(slope(&[(1.0, 2.0)]), 0.0);
    }
}
