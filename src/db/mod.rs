//! Database access: connection set-up, migrations, and one module per table family.
//!
//! One code path serves both backends through sqlx's `Any` driver: SQLite
//! embedded by default, PostgreSQL when the URL says `postgres://` (several API
//! and worker processes on several machines). Queries use `$N` placeholders and
//! SQL that both dialects accept; the few statements that differ (claiming a
//! job) ask [`backend`]. Each backend has its own migrations folder.

pub mod assets;
pub mod drafts;
pub mod idempotency;
pub mod jobs;
pub mod keys;
pub mod settings;
pub mod uploads;
pub mod webhooks;

use std::time::Duration;

use sqlx::any::AnyPoolOptions;
use sqlx::migrate::MigrateDatabase;
use sqlx::{Any, Executor};

pub type Db = sqlx::AnyPool;

/// Which SQL engine a pool talks to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    Sqlite,
    Postgres,
}

impl Backend {
    pub fn from_url(url: &str) -> Result<Self, sqlx::Error> {
        if url.starts_with("sqlite:") {
            Ok(Self::Sqlite)
        } else if url.starts_with("postgres://") || url.starts_with("postgresql://") {
            Ok(Self::Postgres)
        } else {
            Err(sqlx::Error::Configuration(
                format!("unsupported database URL {url:?}: use sqlite://… or postgres://…").into(),
            ))
        }
    }
}

/// The backend behind a pool.
pub fn backend(db: &Db) -> Backend {
    let scheme = db.connect_options().database_url.scheme().to_string();
    if scheme.starts_with("postgres") {
        Backend::Postgres
    } else {
        Backend::Sqlite
    }
}

/// ` FOR UPDATE SKIP LOCKED` on PostgreSQL (rows another process is claiming
/// are skipped, not waited for); nothing on SQLite, whose writers are serialised.
pub fn skip_locked(db: &Db) -> &'static str {
    match backend(db) {
        Backend::Postgres => " FOR UPDATE SKIP LOCKED",
        Backend::Sqlite => "",
    }
}

/// Open (creating if needed) the database and apply pending migrations.
///
/// Pool size: 32 on SQLite, where a writer waiting for the database lock sits
/// in SQLite's busy handler holding its connection; with 8, status reads
/// queued behind such writers under upload load (load test p99 40 ms → 17 ms
/// with 32, see RELIABILITY.md). 8 per process on PostgreSQL, whose server
/// connection limit is shared by every API and worker process.
pub async fn connect(url: &str) -> Result<Db, sqlx::Error> {
    let n = match Backend::from_url(url)? {
        Backend::Sqlite => 32,
        Backend::Postgres => 8,
    };
    connect_with(url, n).await
}

/// [`connect`] with a pool size.
pub async fn connect_with(url: &str, max_connections: u32) -> Result<Db, sqlx::Error> {
    sqlx::any::install_default_drivers();
    let backend = Backend::from_url(url)?;
    create_if_missing(url).await?;
    let opts = AnyPoolOptions::new()
        .max_connections(max_connections)
        .min_connections(1)
        .acquire_timeout(Duration::from_secs(30));
    let pool = match backend {
        Backend::Sqlite => {
            opts.after_connect(|conn, _| {
                Box::pin(async move {
                    conn.execute(
                        "PRAGMA journal_mode = WAL; PRAGMA synchronous = NORMAL;
                         PRAGMA busy_timeout = 10000; PRAGMA foreign_keys = ON;",
                    )
                    .await?;
                    Ok(())
                })
            })
            .connect(url)
            .await?
        }
        Backend::Postgres => opts.connect(url).await?,
    };
    migrate(&pool).await?;
    Ok(pool)
}

/// Apply the migrations of the pool's backend.
pub async fn migrate(pool: &Db) -> Result<(), sqlx::migrate::MigrateError> {
    match backend(pool) {
        Backend::Sqlite => sqlx::migrate!("./migrations/sqlite").run(pool).await,
        Backend::Postgres => sqlx::migrate!("./migrations/postgres").run(pool).await,
    }
}

/// Create the database (SQLite file or PostgreSQL database) when it does not
/// exist yet. Concurrent creators of one PostgreSQL database race: losing is fine.
async fn create_if_missing(url: &str) -> Result<(), sqlx::Error> {
    for attempt in 0..5 {
        if Any::database_exists(url).await? {
            return Ok(());
        }
        match Any::create_database(url).await {
            Ok(()) => return Ok(()),
            Err(e) if attempt < 4 => {
                tracing::debug!(error = %e, "creating the database failed; retrying");
                tokio::time::sleep(Duration::from_millis(100 << attempt)).await;
            }
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// RFC 3339 rendering of a millisecond timestamp.
pub fn rfc3339(ms: i64) -> String {
    let t = std::time::UNIX_EPOCH + Duration::from_millis(ms.max(0) as u64);
    humantime::format_rfc3339_millis(t).to_string()
}
