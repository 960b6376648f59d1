//! Service configuration: CLI flags, each also a `VSYNTH_*` environment variable.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use clap::Args;
use vsynth_core::video::MediaLimits;

/// Flags shared by every subcommand that touches state.
#[derive(Debug, Clone, Args)]
pub struct DataArgs {
    /// Folder for the database, blobs and caches.
    #[arg(long, env = "VSYNTH_DATA_DIR", default_value = "./data")]
    pub data_dir: PathBuf,
    /// Database URL; defaults to SQLite at `<data-dir>/vsynth.db`.
    #[arg(long, env = "VSYNTH_DATABASE_URL")]
    pub database_url: Option<String>,
    /// Blob storage: `s3://bucket/prefix` (endpoint, region and credentials from
    /// the usual `AWS_*` variables) or `file:///shared/folder`; default: the
    /// data dir's own `blobs/` folder. Several processes must share one.
    #[arg(long, env = "VSYNTH_STORAGE")]
    pub storage: Option<String>,
    /// Byte cap of this process's cache: frame indexes and, with a shared
    /// store, local copies of its objects; least recently used entries not
    /// in use are evicted. Default: 10 % of the data dir's free disk at startup.
    #[arg(long, env = "VSYNTH_CACHE_MAX_BYTES")]
    pub cache_max_bytes: Option<u64>,
}

impl DataArgs {
    pub fn database_url(&self) -> String {
        self.database_url
            .clone()
            .unwrap_or_else(|| format!("sqlite://{}", self.data_dir.join("vsynth.db").display()))
    }
}

/// Flags of `vsynth serve`.
#[derive(Debug, Clone, Args)]
pub struct ServeArgs {
    #[command(flatten)]
    pub run: RunArgs,
    /// Address to listen on (port 0 picks a free port).
    #[arg(long, env = "VSYNTH_BIND", default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,
    /// Serve the API only; jobs run in `vsynth worker` processes (PostgreSQL).
    #[arg(long, env = "VSYNTH_NO_WORKER")]
    pub no_worker: bool,
    /// Origins allowed to call the API from a browser (CORS), comma-separated,
    /// or `*`; default: none (CORS off, only same-origin pages such as the studio).
    #[arg(
        long = "cors-origin",
        env = "VSYNTH_CORS_ORIGINS",
        value_delimiter = ','
    )]
    pub cors_origins: Vec<String>,
    /// Largest total size of a request's headers (431 beyond).
    #[arg(long, env = "VSYNTH_MAX_HEADER_BYTES", default_value_t = 16 << 10)]
    pub max_header_bytes: usize,
    /// Longest request URI (414 beyond).
    #[arg(long, env = "VSYNTH_MAX_URI_BYTES", default_value_t = 8 << 10)]
    pub max_uri_bytes: usize,
    /// Bytes one tenant may store in assets and pending uploads (0: no limit); more is a 507.
    #[arg(long, env = "VSYNTH_TENANT_MAX_STORAGE_BYTES", default_value_t = 0)]
    pub tenant_max_storage_bytes: u64,
    /// New uploads (assets and tus creations) one tenant may start per minute
    /// and API process (0: no limit); more is a 429 with Retry-After.
    #[arg(long, env = "VSYNTH_TENANT_UPLOADS_PER_MINUTE", default_value_t = 0)]
    pub tenant_uploads_per_minute: u32,
}

/// Flags shared by `vsynth serve` and `vsynth worker`.
#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub data: DataArgs,
    /// CPU threads for jobs (default: number of cores).
    #[arg(long, env = "VSYNTH_WORKERS")]
    pub workers: Option<usize>,
    /// Largest accepted upload in bytes.
    #[arg(long, env = "VSYNTH_MAX_UPLOAD_BYTES", default_value_t = 8 << 30)]
    pub max_upload_bytes: u64,
    /// Attempts before a job whose worker keeps dying is failed.
    #[arg(long, env = "VSYNTH_MAX_ATTEMPTS", default_value_t = 3)]
    pub max_attempts: i64,
    /// Job lease length in seconds (heartbeats renew it).
    #[arg(long, env = "VSYNTH_LEASE_SECS", default_value_t = 30)]
    pub lease_secs: u64,
    /// Largest video width/height accepted.
    #[arg(long, env = "VSYNTH_MAX_DIMENSION", default_value_t = 8192)]
    pub max_dimension: u32,
    /// Largest frame count accepted.
    #[arg(long, env = "VSYNTH_MAX_FRAMES", default_value_t = 100_000)]
    pub max_frames: u64,
    /// Wall-clock limit for one ffmpeg run, in seconds.
    #[arg(long, env = "VSYNTH_FFMPEG_TIMEOUT_SECS", default_value_t = 600)]
    pub ffmpeg_timeout_secs: u64,
    /// Accept webhook URLs that resolve to loopback, private or link-local
    /// addresses (refused by default: SSRF). For tests and closed networks.
    #[arg(long, env = "VSYNTH_ALLOW_PRIVATE_WEBHOOKS")]
    pub allow_private_webhooks: bool,
    /// First webhook retry delay in milliseconds; each retry doubles it (with jitter).
    #[arg(long, env = "VSYNTH_WEBHOOK_RETRY_BASE_MS", default_value_t = 5_000)]
    pub webhook_retry_base_ms: u64,
    /// Longest delay between two webhook attempts, in milliseconds.
    #[arg(long, env = "VSYNTH_WEBHOOK_RETRY_MAX_MS", default_value_t = 1_800_000)]
    pub webhook_retry_max_ms: u64,
    /// Give up a webhook delivery this many seconds after its event (then
    /// the job's `webhook.status` is `failed`).
    #[arg(long, env = "VSYNTH_WEBHOOK_GIVE_UP_SECS", default_value_t = 90_000)]
    pub webhook_give_up_secs: u64,
    /// Remove job outputs this long after the job finished (e.g. `7d`,
    /// `12h`); off by default. The job record stays.
    #[arg(long, env = "VSYNTH_OUTPUT_TTL", value_parser = humantime::parse_duration)]
    pub output_ttl: Option<Duration>,
    /// Serve `/metrics` without a key on this separate address (e.g. an
    /// internal interface); the API port's `/metrics` always needs a key.
    #[arg(long, env = "VSYNTH_METRICS_ADDR")]
    pub metrics_addr: Option<SocketAddr>,
    /// Most jobs one tenant may have running at once (0: no limit).
    #[arg(long, env = "VSYNTH_TENANT_MAX_RUNNING", default_value_t = 0)]
    pub tenant_max_running: i64,
    /// Most jobs one tenant may have queued or running (0: no limit); more is a 429.
    #[arg(long, env = "VSYNTH_TENANT_MAX_ACTIVE", default_value_t = 0)]
    pub tenant_max_active: i64,
    /// Wall-clock limit of one attempt of a job kind, as `kind=seconds`
    /// (repeatable; e.g. `--max-runtime traffic.analyze=900`). Each kind has a default.
    #[arg(
        long = "max-runtime",
        env = "VSYNTH_MAX_RUNTIME",
        value_delimiter = ','
    )]
    pub max_runtime: Vec<String>,
    /// Memory a worker may give one job, in MiB (default: 80 % of RAM). Jobs
    /// estimated to need more are refused at submission.
    #[arg(long, env = "VSYNTH_MEMORY_BUDGET_MB")]
    pub memory_budget_mb: Option<u64>,
    /// Fault injection for tests: pause this long between storing a job's
    /// output blobs and committing them, so a kill can land in between.
    #[arg(long, hide = true, default_value_t = 0)]
    pub fault_publish_delay_ms: u64,
}

/// Resolved settings the running service uses.
#[derive(Debug, Clone)]
pub struct Settings {
    /// None for a worker process (no HTTP listener).
    pub bind: Option<SocketAddr>,
    pub data_dir: PathBuf,
    pub database_url: String,
    pub storage: Option<String>,
    /// `--cache-max-bytes` (None: the default share of free disk).
    pub cache_max_bytes: Option<u64>,
    pub workers: usize,
    pub max_upload_bytes: u64,
    pub max_json_bytes: usize,
    pub max_attempts: i64,
    pub lease: Duration,
    pub media: MediaLimits,
    /// Accept webhook URLs resolving to non-public addresses.
    pub allow_private_webhooks: bool,
    /// Webhook retry schedule: first delay, largest delay, give-up age.
    pub webhook_retry_base: Duration,
    pub webhook_retry_max: Duration,
    pub webhook_give_up: Duration,
    /// Remove outputs this long after their job finished (None: keep).
    pub output_ttl: Option<Duration>,
    /// Separate, keyless listener for `/metrics`.
    pub metrics_addr: Option<SocketAddr>,
    /// Claim and run jobs in this process.
    pub run_worker: bool,
    pub tenant_max_running: i64,
    pub tenant_max_active: i64,
    /// Per-kind overrides of [`crate::jobs::JobKind::max_runtime`].
    pub max_runtime: HashMap<String, Duration>,
    pub memory_budget_bytes: u64,
    /// CORS origins (empty: off).
    pub cors_origins: Vec<String>,
    pub max_header_bytes: usize,
    pub max_uri_bytes: usize,
    pub tenant_max_storage_bytes: u64,
    pub tenant_uploads_per_minute: u32,
    /// See `RunArgs::fault_publish_delay_ms` (zero in production).
    pub fault_publish_delay: Duration,
}

impl Settings {
    pub fn from_serve_args(a: &ServeArgs) -> Result<Self, String> {
        let mut s = Self::from_run_args(&a.run)?;
        s.bind = Some(a.bind);
        s.run_worker = !a.no_worker;
        s.cors_origins = a
            .cors_origins
            .iter()
            .map(|o| o.trim().to_string())
            .filter(|o| !o.is_empty())
            .collect();
        for o in &s.cors_origins {
            if o != "*" && axum::http::HeaderValue::from_str(o).is_err() {
                return Err(format!("--cors-origin {o:?} is not a valid origin"));
            }
        }
        s.max_header_bytes = a.max_header_bytes.max(1024);
        s.max_uri_bytes = a.max_uri_bytes.max(256);
        s.tenant_max_storage_bytes = a.tenant_max_storage_bytes;
        s.tenant_uploads_per_minute = a.tenant_uploads_per_minute;
        Ok(s)
    }

    /// Settings of a `vsynth worker` process: no listener, runs jobs.
    pub fn from_run_args(a: &RunArgs) -> Result<Self, String> {
        let media = MediaLimits {
            max_width: a.max_dimension,
            max_height: a.max_dimension,
            max_frames: a.max_frames,
            ffmpeg_timeout: Duration::from_secs(a.ffmpeg_timeout_secs),
            ..MediaLimits::default()
        };
        let mut max_runtime = HashMap::new();
        for item in &a.max_runtime {
            let (kind, secs) = item
                .split_once('=')
                .and_then(|(k, v)| Some((k.trim(), v.trim().parse::<f64>().ok()?)))
                .filter(|(_, v)| v.is_finite() && *v > 0.0)
                .ok_or_else(|| format!("--max-runtime expects kind=seconds, got {item:?}"))?;
            max_runtime.insert(kind.to_string(), Duration::from_secs_f64(secs));
        }
        Ok(Self {
            bind: None,
            data_dir: a.data.data_dir.clone(),
            database_url: a.data.database_url(),
            storage: a.data.storage.clone(),
            cache_max_bytes: a.data.cache_max_bytes,
            workers: a.workers.unwrap_or_else(default_workers).max(1),
            max_upload_bytes: a.max_upload_bytes,
            max_json_bytes: 16 << 20,
            max_attempts: a.max_attempts.max(1),
            lease: Duration::from_secs(a.lease_secs.max(2)),
            media,
            allow_private_webhooks: a.allow_private_webhooks,
            webhook_retry_base: Duration::from_millis(a.webhook_retry_base_ms.max(1)),
            webhook_retry_max: Duration::from_millis(
                a.webhook_retry_max_ms.max(a.webhook_retry_base_ms.max(1)),
            ),
            webhook_give_up: Duration::from_secs(a.webhook_give_up_secs),
            output_ttl: a.output_ttl.filter(|d| !d.is_zero()),
            metrics_addr: a.metrics_addr,
            run_worker: true,
            tenant_max_running: a.tenant_max_running.max(0),
            tenant_max_active: a.tenant_max_active.max(0),
            max_runtime,
            memory_budget_bytes: a
                .memory_budget_mb
                .map(|m| m << 20)
                .unwrap_or_else(default_memory_budget),
            cors_origins: Vec::new(),
            max_header_bytes: 16 << 10,
            max_uri_bytes: 8 << 10,
            tenant_max_storage_bytes: 0,
            tenant_uploads_per_minute: 0,
            fault_publish_delay: Duration::from_millis(a.fault_publish_delay_ms),
        })
    }
}

/// 80 % of physical memory (4 GiB when it cannot be read).
pub fn default_memory_budget() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|m| {
            m.lines()
                .find(|l| l.starts_with("MemTotal:"))?
                .split_whitespace()
                .nth(1)?
                .parse::<u64>()
                .ok()
        })
        .map(|kib| kib * 1024 / 5 * 4)
        .unwrap_or(4 << 30)
}

pub fn default_workers() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(2)
}
