//! Service configuration: CLI flags, each also a `VSYNTH_*` environment variable.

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
    pub data: DataArgs,
    /// Address to listen on (port 0 picks a free port).
    #[arg(long, env = "VSYNTH_BIND", default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,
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
    /// Secret for webhook signatures (default: generated into `<data-dir>/webhook-secret`).
    #[arg(long, env = "VSYNTH_WEBHOOK_SECRET", hide_env_values = true)]
    pub webhook_secret: Option<String>,
}

/// Resolved settings the running service uses.
#[derive(Debug, Clone)]
pub struct Settings {
    pub bind: SocketAddr,
    pub data_dir: PathBuf,
    pub database_url: String,
    pub workers: usize,
    pub max_upload_bytes: u64,
    pub max_json_bytes: usize,
    pub max_attempts: i64,
    pub lease: Duration,
    pub media: MediaLimits,
    pub webhook_secret: Option<String>,
    /// Start the in-process worker (always on for SQLite).
    pub run_worker: bool,
}

impl Settings {
    pub fn from_serve_args(a: &ServeArgs) -> Self {
        let media = MediaLimits {
            max_width: a.max_dimension,
            max_height: a.max_dimension,
            max_frames: a.max_frames,
            ffmpeg_timeout: Duration::from_secs(a.ffmpeg_timeout_secs),
            ..MediaLimits::default()
        };
        Self {
            bind: a.bind,
            data_dir: a.data.data_dir.clone(),
            database_url: a.data.database_url(),
            workers: a.workers.unwrap_or_else(default_workers).max(1),
            max_upload_bytes: a.max_upload_bytes,
            max_json_bytes: 16 << 20,
            max_attempts: a.max_attempts.max(1),
            lease: Duration::from_secs(a.lease_secs.max(2)),
            media,
            webhook_secret: a.webhook_secret.clone(),
            run_worker: true,
        }
    }
}

pub fn default_workers() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(2)
}
