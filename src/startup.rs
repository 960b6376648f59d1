//! Building and running the service: open the data dir, migrate, recover jobs,
//! start the worker, bind the listener.

use std::collections::HashMap;
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;
use std::sync::{Arc, Mutex};

use tokio::net::TcpListener;
use tokio::sync::{broadcast, Notify};

use crate::config::Settings;
use crate::db;
use crate::jobs::{runner, webhooks, Registry};
use crate::metrics::Metrics;
use crate::state::AppState;
use crate::storage::BlobStore;

#[derive(Debug, thiserror::Error)]
pub enum StartupError {
    #[error("data directory {path}: {source}")]
    DataDir {
        path: String,
        source: std::io::Error,
    },
    #[error("another vsynth server is using the data directory {0}")]
    Locked(String),
    #[error("database: {0}")]
    Database(#[from] sqlx::Error),
    #[error("database migration: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("binding {addr}: {source}")]
    Bind {
        addr: String,
        source: std::io::Error,
    },
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

pub struct Application {
    port: u16,
    listener: TcpListener,
    state: AppState,
    _lock: std::fs::File,
}

/// Hold an exclusive lock on the data dir for the life of the process: with the
/// embedded database exactly one server owns the queue, so on start-up every
/// job still marked running belonged to a dead process.
fn lock_data_dir(dir: &Path) -> Result<std::fs::File, StartupError> {
    let path = dir.join("lock");
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)?;
    use std::os::fd::AsRawFd;
    // SAFETY: flock on a file descriptor we own.
    let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if rc != 0 {
        return Err(StartupError::Locked(dir.display().to_string()));
    }
    Ok(file)
}

fn write_secret_file(path: &Path, secret: &str) -> std::io::Result<()> {
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .write(true)
        .truncate(true)
        .mode(0o600)
        .open(path)?;
    f.write_all(secret.as_bytes())?;
    f.write_all(b"\n")
}

fn webhook_secret(settings: &Settings) -> std::io::Result<String> {
    if let Some(s) = &settings.webhook_secret {
        return Ok(s.clone());
    }
    let path = settings.data_dir.join("webhook-secret");
    if let Ok(s) = std::fs::read_to_string(&path) {
        return Ok(s.trim().to_string());
    }
    let s = db::keys::generate_secret();
    write_secret_file(&path, &s)?;
    Ok(s)
}

/// On first start with no keys: create one (or take `VSYNTH_BOOTSTRAP_KEY`),
/// print it once and write it to `<data-dir>/bootstrap-key` (mode 0600).
async fn bootstrap_key(db: &db::Db, dir: &Path) -> Result<(), StartupError> {
    if db::keys::count(db).await? > 0 {
        return Ok(());
    }
    let preset = std::env::var("VSYNTH_BOOTSTRAP_KEY")
        .ok()
        .filter(|k| !k.is_empty());
    let key = db::keys::create(db, "bootstrap", Some("default"), preset).await?;
    write_secret_file(&dir.join("bootstrap-key"), &key.secret)?;
    println!(
        "created the first API key (also in {}):\n  {}",
        dir.join("bootstrap-key").display(),
        key.secret
    );
    Ok(())
}

/// Open the data dir and database, ready for either a server or a CLI command.
pub async fn open_data(
    data_dir: &Path,
    database_url: &str,
) -> Result<(db::Db, BlobStore), StartupError> {
    std::fs::create_dir_all(data_dir).map_err(|source| StartupError::DataDir {
        path: data_dir.display().to_string(),
        source,
    })?;
    let pool = db::connect(database_url).await?;
    let blobs = BlobStore::open(data_dir)?;
    Ok((pool, blobs))
}

impl Application {
    pub async fn build(settings: Settings) -> Result<Self, StartupError> {
        std::fs::create_dir_all(&settings.data_dir).map_err(|source| StartupError::DataDir {
            path: settings.data_dir.display().to_string(),
            source,
        })?;
        let lock = lock_data_dir(&settings.data_dir)?;
        let (pool, blobs) = open_data(&settings.data_dir, &settings.database_url).await?;
        bootstrap_key(&pool, &settings.data_dir).await?;
        let recovered = db::jobs::recover(&pool, true).await?;
        if !recovered.is_empty() {
            tracing::warn!(
                count = recovered.len(),
                "re-queued jobs left running by a previous process"
            );
        }
        let listener =
            TcpListener::bind(settings.bind)
                .await
                .map_err(|source| StartupError::Bind {
                    addr: settings.bind.to_string(),
                    source,
                })?;
        let port = listener.local_addr()?.port();
        let (job_changes, _) = broadcast::channel(4096);
        let state = AppState {
            webhook_secret: Arc::new(webhook_secret(&settings)?),
            settings: Arc::new(settings),
            db: pool,
            blobs,
            kinds: Arc::new(Registry::builtin()),
            metrics: Arc::new(Metrics::default()),
            job_changes,
            queue_wake: Arc::new(Notify::new()),
            webhook_wake: Arc::new(Notify::new()),
            running: Arc::new(Mutex::new(HashMap::new())),
            worker_id: Arc::new(format!(
                "{}-{}",
                std::process::id(),
                uuid::Uuid::new_v4().simple()
            )),
        };
        if state.settings.run_worker {
            let pool = Arc::new(runner::build_pool(state.settings.workers)?);
            tokio::spawn(runner::run(state.clone(), pool));
            tokio::spawn(runner::reaper(state.clone()));
        }
        tokio::spawn(webhooks::deliver_forever(state.clone()));
        Ok(Self {
            port,
            listener,
            state,
            _lock: lock,
        })
    }

    pub fn port(&self) -> u16 {
        self.port
    }

    pub fn state(&self) -> &AppState {
        &self.state
    }

    /// Serve until SIGINT/SIGTERM; in-flight jobs are re-queued by the next start.
    pub async fn run_until_stopped(self) -> std::io::Result<()> {
        let app = crate::routes::app(self.state.clone());
        axum::serve(self.listener, app)
            .with_graceful_shutdown(shutdown_signal())
            .await
    }
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        if let Ok(mut s) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        {
            s.recv().await;
        }
    };
    tokio::select! {
        _ = ctrl_c => {}
        _ = term => {}
    }
}
