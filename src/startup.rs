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
    listener: Option<TcpListener>,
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

/// On first start with no keys: create one (or take `VSYNTH_BOOTSTRAP_KEY`),
/// print it once and write it to `<data-dir>/bootstrap-key` (mode 0600).
async fn bootstrap_key(db: &db::Db, dir: &Path) -> Result<(), StartupError> {
    if db::keys::count(db).await? > 0 {
        return Ok(());
    }
    let preset = std::env::var("VSYNTH_BOOTSTRAP_KEY")
        .ok()
        .filter(|k| !k.is_empty());
    let key = match db::keys::create(db, "bootstrap", Some("default"), preset).await {
        Ok(k) => k,
        // Another process of the deployment bootstrapped at the same moment.
        Err(_) if db::keys::count(db).await? > 0 => return Ok(()),
        Err(e) => return Err(e.into()),
    };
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
    storage: Option<&str>,
    cache_max_bytes: Option<u64>,
) -> Result<(db::Db, BlobStore), StartupError> {
    std::fs::create_dir_all(data_dir).map_err(|source| StartupError::DataDir {
        path: data_dir.display().to_string(),
        source,
    })?;
    let pool = db::connect(database_url).await?;
    let blobs = BlobStore::open_capped(data_dir, storage, cache_max_bytes)?;
    Ok((pool, blobs))
}

impl Application {
    pub async fn build(settings: Settings) -> Result<Self, StartupError> {
        std::fs::create_dir_all(&settings.data_dir).map_err(|source| StartupError::DataDir {
            path: settings.data_dir.display().to_string(),
            source,
        })?;
        // Every process has its own data dir (caches, temporaries); shared
        // state lives in the database and the object store.
        let lock = lock_data_dir(&settings.data_dir)?;
        let (pool, blobs) = open_data(
            &settings.data_dir,
            &settings.database_url,
            settings.storage.as_deref(),
            settings.cache_max_bytes,
        )
        .await?;
        let backend = db::backend(&pool);
        bootstrap_key(&pool, &settings.data_dir).await?;
        // With SQLite this process is the only one: whatever is marked running
        // was left by a dead process. With PostgreSQL other workers may be alive,
        // so only expired leases are recovered (by the reaper).
        let recovered = db::jobs::recover(&pool, backend == db::Backend::Sqlite).await?;
        if !recovered.is_empty() {
            tracing::warn!(
                count = recovered.len(),
                "re-queued jobs left running by a previous process"
            );
        }
        let listener = match settings.bind {
            Some(addr) => {
                Some(
                    TcpListener::bind(addr)
                        .await
                        .map_err(|source| StartupError::Bind {
                            addr: addr.to_string(),
                            source,
                        })?,
                )
            }
            None => None,
        };
        let port = match &listener {
            Some(l) => l.local_addr()?.port(),
            None => 0,
        };
        let (job_changes, _) = broadcast::channel(4096);
        let (notify_tx, notify_rx) = match backend {
            db::Backend::Postgres => {
                let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
                (Some(tx), Some(rx))
            }
            db::Backend::Sqlite => (None, None),
        };
        let state = AppState {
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
            notify: notify_tx,
            upload_rate: Arc::default(),
            sources: Arc::default(),
        };
        if let Some(rx) = notify_rx {
            crate::notify::start(&state, rx);
        }
        if state.settings.run_worker {
            let pool = Arc::new(runner::build_pool(state.settings.workers)?);
            tokio::spawn(runner::run(state.clone(), pool));
        }
        tokio::spawn(runner::reaper(state.clone()));
        tokio::spawn(runner::collect_garbage(state.clone()));
        tokio::spawn(close_idle_sources(state.clone()));
        tokio::spawn(webhooks::deliver_forever(state.clone()));
        if let Some(ttl) = state.settings.output_ttl {
            tokio::spawn(crate::retention::expire_forever(state.clone(), ttl));
        }
        if let Some(addr) = state.settings.metrics_addr {
            let listener = TcpListener::bind(addr)
                .await
                .map_err(|source| StartupError::Bind {
                    addr: addr.to_string(),
                    source,
                })?;
            println!(
                "vsynth metrics on http://{}/metrics",
                listener.local_addr()?
            );
            let app = crate::routes::health::metrics_app(state.clone());
            tokio::spawn(async move {
                if let Err(e) = axum::serve(listener, app).await {
                    tracing::error!(error = %e, "the metrics listener stopped");
                }
            });
        }
        Ok(Self {
            port,
            listener,
            state,
            _lock: lock,
        })
    }

    /// The HTTP port (0 for a worker process, which has no listener).
    pub fn port(&self) -> u16 {
        self.port
    }

    pub fn state(&self) -> &AppState {
        &self.state
    }

    /// Serve until SIGINT/SIGTERM; in-flight jobs are re-queued (SQLite: by
    /// the next start; PostgreSQL: when their lease expires).
    pub async fn run_until_stopped(self) -> std::io::Result<()> {
        match self.listener {
            Some(listener) => {
                let app = crate::routes::app(self.state.clone());
                axum::serve(listener, app)
                    .with_graceful_shutdown(shutdown_signal())
                    .await
            }
            None => {
                shutdown_signal().await;
                Ok(())
            }
        }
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

/// Every few seconds: close the decoders frame requests left open and idle
/// (they hold a file and its cache pin).
async fn close_idle_sources(state: AppState) {
    loop {
        tokio::time::sleep(std::time::Duration::from_secs(5)).await;
        state.sources.sweep();
    }
}
