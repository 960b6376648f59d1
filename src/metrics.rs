//! Prometheus text metrics: HTTP latencies, job durations, jobs by status, queue depth.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

const BUCKETS: [f64; 14] = [
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 10.0, 60.0, 600.0,
];

/// A fixed-bucket histogram in seconds.
#[derive(Default)]
pub struct Histogram {
    counts: [AtomicU64; BUCKETS.len()],
    count: AtomicU64,
    sum_micros: AtomicU64,
}

impl Histogram {
    pub fn observe(&self, seconds: f64) {
        for (i, b) in BUCKETS.iter().enumerate() {
            if seconds <= *b {
                self.counts[i].fetch_add(1, Ordering::Relaxed);
            }
        }
        self.count.fetch_add(1, Ordering::Relaxed);
        self.sum_micros
            .fetch_add((seconds * 1e6) as u64, Ordering::Relaxed);
    }

    fn render(&self, out: &mut String, name: &str, labels: &str) {
        let sep = if labels.is_empty() { "" } else { "," };
        for (i, b) in BUCKETS.iter().enumerate() {
            let _ = writeln!(
                out,
                "{name}_bucket{{{labels}{sep}le=\"{b}\"}} {}",
                self.counts[i].load(Ordering::Relaxed)
            );
        }
        let n = self.count.load(Ordering::Relaxed);
        let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"+Inf\"}} {n}");
        let _ = writeln!(
            out,
            "{name}_sum{{{labels}}} {}",
            self.sum_micros.load(Ordering::Relaxed) as f64 / 1e6
        );
        let _ = writeln!(out, "{name}_count{{{labels}}} {n}");
    }
}

#[derive(Default)]
pub struct Metrics {
    http: Mutex<BTreeMap<(String, String), std::sync::Arc<Histogram>>>,
    jobs: Mutex<BTreeMap<(String, String), std::sync::Arc<Histogram>>>,
}

fn get_or_insert(
    map: &Mutex<BTreeMap<(String, String), std::sync::Arc<Histogram>>>,
    key: (String, String),
) -> Option<std::sync::Arc<Histogram>> {
    let mut m = map.lock().ok()?;
    Some(m.entry(key).or_default().clone())
}

impl Metrics {
    pub fn observe_http(&self, route: &str, status: u16, seconds: f64) {
        let class = format!("{}xx", status / 100);
        if let Some(h) = get_or_insert(&self.http, (route.to_string(), class)) {
            h.observe(seconds);
        }
    }

    pub fn observe_job(&self, kind: &str, status: &str, seconds: f64) {
        if let Some(h) = get_or_insert(&self.jobs, (kind.to_string(), status.to_string())) {
            h.observe(seconds);
        }
    }

    /// Render all metrics; `jobs_by_status` comes from the database at scrape time.
    pub fn render(&self, jobs_by_status: &[(String, i64)], running_here: usize) -> String {
        let mut out = String::new();
        out.push_str("# HELP vsynth_jobs Jobs by status.\n# TYPE vsynth_jobs gauge\n");
        for s in ["queued", "running", "succeeded", "failed", "canceled"] {
            let n = jobs_by_status
                .iter()
                .find(|(k, _)| k == s)
                .map(|(_, n)| *n)
                .unwrap_or(0);
            let _ = writeln!(out, "vsynth_jobs{{status=\"{s}\"}} {n}");
        }
        let queued = jobs_by_status
            .iter()
            .find(|(k, _)| k == "queued")
            .map(|(_, n)| *n)
            .unwrap_or(0);
        let _ = writeln!(
            out,
            "# HELP vsynth_queue_depth Jobs waiting for a worker.\n# TYPE vsynth_queue_depth gauge\nvsynth_queue_depth {queued}"
        );
        let _ = writeln!(
            out,
            "# HELP vsynth_jobs_running_local Jobs running in this process.\n# TYPE vsynth_jobs_running_local gauge\nvsynth_jobs_running_local {running_here}"
        );
        out.push_str("# HELP vsynth_job_duration_seconds Wall time of finished job attempts.\n# TYPE vsynth_job_duration_seconds histogram\n");
        if let Ok(m) = self.jobs.lock() {
            for ((kind, status), h) in m.iter() {
                h.render(
                    &mut out,
                    "vsynth_job_duration_seconds",
                    &format!("kind=\"{kind}\",status=\"{status}\""),
                );
            }
        }
        out.push_str("# HELP vsynth_http_request_duration_seconds HTTP request latency.\n# TYPE vsynth_http_request_duration_seconds histogram\n");
        if let Ok(m) = self.http.lock() {
            for ((route, class), h) in m.iter() {
                h.render(
                    &mut out,
                    "vsynth_http_request_duration_seconds",
                    &format!("route=\"{route}\",status=\"{class}\""),
                );
            }
        }
        out
    }
}

/// The cache (derived data and local copies of shared objects): size, cap, evictions.
pub fn render_cache(s: crate::storage::CacheStats) -> String {
    format!(
        "# HELP vsynth_cache_bytes Bytes of cache (frame indexes, local copies of shared objects) in this process's data dir.\n# TYPE vsynth_cache_bytes gauge\nvsynth_cache_bytes {}\n\
         # HELP vsynth_cache_max_bytes The cache's byte cap (--cache-max-bytes).\n# TYPE vsynth_cache_max_bytes gauge\nvsynth_cache_max_bytes {}\n\
         # HELP vsynth_cache_evictions_total Cache entries evicted to stay under the cap.\n# TYPE vsynth_cache_evictions_total counter\nvsynth_cache_evictions_total {}\n",
        s.bytes, s.cap, s.evictions
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_buckets_are_cumulative_and_render_in_prometheus_format() {
        let m = Metrics::default();
        m.observe_http("/v1/jobs/{id}", 200, 0.003);
        m.observe_http("/v1/jobs/{id}", 200, 0.2);
        let text = m.render(&[("queued".into(), 4)], 1);
        assert!(text.contains("vsynth_queue_depth 4"));
        assert!(text.contains(
            "vsynth_http_request_duration_seconds_bucket{route=\"/v1/jobs/{id}\",status=\"2xx\",le=\"0.005\"} 1"
        ));
        assert!(text.contains(
            "vsynth_http_request_duration_seconds_bucket{route=\"/v1/jobs/{id}\",status=\"2xx\",le=\"+Inf\"} 2"
        ));
    }
}
