//! Start a real `vsynth serve` as a child process on an ephemeral port with its
//! own data dir: used by the integration tests and by `vsynth bench service`.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub struct ServerProcess {
    pub child: Child,
    pub port: u16,
    pub base_url: String,
    pub key: String,
    pub data_dir: PathBuf,
}

/// The API key every spawned server is bootstrapped with.
pub const TEST_KEY: &str = "vsk_test_bootstrap_key_0123456789abcdef";

/// Backend flags for a spawned process, from the test environment:
/// `VSYNTH_TEST_DATABASE_URL` (a PostgreSQL server URL; each data dir gets its
/// own database on it) and `VSYNTH_TEST_STORAGE` (`s3://bucket`; each data dir
/// gets its own prefix). Derived from the data dir, so a restart on the same
/// dir finds the same state. Empty when unset: SQLite and local blobs.
pub fn backend_args(data_dir: &Path, extra_args: &[&str]) -> Vec<String> {
    use sha2::Digest;
    let tag = hex::encode(&sha2::Sha256::digest(data_dir.to_string_lossy().as_bytes())[..8]);
    let mut out = Vec::new();
    let given = |flag: &str| extra_args.iter().any(|a| a.starts_with(flag));
    if let Ok(url) = std::env::var("VSYNTH_TEST_DATABASE_URL") {
        if !url.is_empty() && !given("--database-url") {
            out.push("--database-url".into());
            out.push(with_database(&url, &format!("vsynth_t_{tag}")));
        }
    }
    if let Ok(storage) = std::env::var("VSYNTH_TEST_STORAGE") {
        if !storage.is_empty() && !given("--storage") {
            out.push("--storage".into());
            out.push(format!("{}/t_{tag}", storage.trim_end_matches('/')));
        }
    }
    out
}

/// `url` with its database name replaced by `name`.
pub fn with_database(url: &str, name: &str) -> String {
    let (base, query) = match url.split_once('?') {
        Some((b, q)) => (b, Some(q)),
        None => (url, None),
    };
    let scheme_end = base.find("://").map(|i| i + 3).unwrap_or(0);
    let host_end = base[scheme_end..]
        .find('/')
        .map(|i| i + scheme_end)
        .unwrap_or(base.len());
    let mut out = format!("{}/{name}", &base[..host_end]);
    if let Some(q) = query {
        out.push('?');
        out.push_str(q);
    }
    out
}

/// `exe <subcommand> --data-dir <dir>` with piped stdout (the caller reads the
/// start-up line), inherited stderr and a quiet log filter unless set.
fn vsynth_command(exe: &Path, subcommand: &str, data_dir: &Path) -> Command {
    let mut c = Command::new(exe);
    c.arg(subcommand)
        .arg("--data-dir")
        .arg(data_dir)
        .env(
            "VSYNTH_LOG",
            std::env::var("VSYNTH_LOG").unwrap_or_else(|_| "warn".into()),
        )
        .env(PARENT_ENV, std::process::id().to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .stdin(Stdio::null());
    c
}

/// Set by [`ServerProcess`]/[`WorkerProcess`] to the spawning process's id:
/// the child exits when that process is gone.
pub const PARENT_ENV: &str = "VSYNTH_EXIT_WITH_PARENT";

/// In a process started with [`PARENT_ENV`]: a watchdog thread that exits
/// the process once its parent is gone (it was re-parented), so a bench or
/// test killed by SIGKILL leaves no server running jobs behind it.
pub fn exit_with_parent() {
    let Some(parent) = std::env::var(PARENT_ENV)
        .ok()
        .and_then(|v| v.parse::<u32>().ok())
    else {
        return;
    };
    let _ = std::thread::Builder::new()
        .name("vsynth-parent-watch".into())
        .spawn(move || loop {
            if std::os::unix::process::parent_id() != parent {
                eprintln!("vsynth: the parent process {parent} is gone; exiting");
                std::process::exit(1);
            }
            std::thread::sleep(std::time::Duration::from_millis(500));
        });
}

impl ServerProcess {
    /// Start `exe serve` on 127.0.0.1:0 with `data_dir`; waits until it listens.
    pub fn start(exe: &Path, data_dir: &Path, extra_args: &[&str]) -> std::io::Result<Self> {
        let mut child = vsynth_command(exe, "serve", data_dir)
            .arg("--bind")
            .arg("127.0.0.1:0")
            .args(backend_args(data_dir, extra_args))
            .args(extra_args)
            .env("VSYNTH_BOOTSTRAP_KEY", TEST_KEY)
            .spawn()?;
        let stdout = child
            .stdout
            .take()
            .ok_or_else(|| std::io::Error::other("no stdout"))?;
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut sent = false;
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if !sent {
                    if let Some(rest) = line.strip_prefix("vsynth listening on http://") {
                        let port = rest
                            .rsplit(':')
                            .next()
                            .and_then(|p| p.trim().parse::<u16>().ok());
                        let _ = tx.send(port);
                        sent = true;
                    }
                }
            }
            if !sent {
                let _ = tx.send(None);
            }
        });
        let deadline = Instant::now() + Duration::from_secs(60);
        let port = loop {
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(Some(p)) => break p,
                Ok(None) => {
                    let _ = child.kill();
                    return Err(std::io::Error::other("server exited before listening"));
                }
                Err(_) if Instant::now() > deadline => {
                    let _ = child.kill();
                    return Err(std::io::Error::other("server did not start within 60 s"));
                }
                Err(_) => {
                    if let Ok(Some(status)) = child.try_wait() {
                        return Err(std::io::Error::other(format!("server exited: {status}")));
                    }
                }
            }
        };
        Ok(Self {
            child,
            port,
            base_url: format!("http://127.0.0.1:{port}"),
            key: TEST_KEY.to_string(),
            data_dir: data_dir.to_path_buf(),
        })
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base_url)
    }

    /// The server's process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// SIGKILL the server (no graceful shutdown) and reap it.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for ServerProcess {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A `vsynth worker` child process (no HTTP listener).
pub struct WorkerProcess {
    pub child: Child,
    pub data_dir: PathBuf,
    /// The lease owner id it claims jobs under.
    pub id: String,
}

impl WorkerProcess {
    /// Start `exe worker --data-dir data_dir <args>`; waits until it runs.
    pub fn start(exe: &Path, data_dir: &Path, args: &[&str]) -> std::io::Result<Self> {
        let mut child = vsynth_command(exe, "worker", data_dir).args(args).spawn()?;
        let stdout = child
            .stdout
            .take()
            .ok_or_else(|| std::io::Error::other("no stdout"))?;
        let mut reader = BufReader::new(stdout);
        let mut first = String::new();
        reader.read_line(&mut first)?;
        // Keep draining so the worker never writes into a closed pipe.
        std::thread::spawn(move || for _ in reader.lines() {});
        if !first.starts_with("vsynth worker") {
            let _ = child.kill();
            return Err(std::io::Error::other(format!(
                "worker did not start: {first:?}"
            )));
        }
        let id = first
            .trim()
            .trim_start_matches("vsynth worker ")
            .trim_end_matches(" running")
            .to_string();
        Ok(Self {
            child,
            data_dir: data_dir.to_path_buf(),
            id,
        })
    }

    /// SIGKILL the worker and reap it.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for WorkerProcess {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A scale-out deployment on one machine, for tests and benches: PostgreSQL
/// database `db_url` (created on first use), shared `storage`, one API-only
/// process and any number of `vsynth worker` processes, each with its own
/// data dir under `root`.
pub struct ClusterSpec {
    pub root: PathBuf,
    pub db_url: String,
    pub storage: String,
    /// Flags every process gets (database, storage, and the caller's extras).
    pub args: Vec<String>,
}

impl ClusterSpec {
    /// A fresh database on the server of `admin_url` and fresh storage: the
    /// `VSYNTH_TEST_STORAGE` bucket when set, else a folder under `root`.
    pub fn new(root: &Path, admin_url: &str, extra: &[&str]) -> Self {
        let tag = uuid::Uuid::new_v4().simple().to_string();
        let db_url = with_database(admin_url, &format!("vsynth_scale_{tag}"));
        let storage = match std::env::var("VSYNTH_TEST_STORAGE") {
            Ok(s) if !s.is_empty() => format!("{}/scale_{tag}", s.trim_end_matches('/')),
            _ => format!("file://{}", root.join("shared").display()),
        };
        let mut args = vec![
            "--database-url".to_string(),
            db_url.clone(),
            "--storage".to_string(),
            storage.clone(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        Self {
            root: root.to_path_buf(),
            db_url,
            storage,
            args,
        }
    }

    /// The API-only process (`serve --no-worker`).
    pub fn start_api(&self, exe: &Path) -> std::io::Result<ServerProcess> {
        self.start_api_n(exe, 0)
    }

    /// API-only process number `n` (each has its own data dir).
    pub fn start_api_n(&self, exe: &Path, n: usize) -> std::io::Result<ServerProcess> {
        let mut args: Vec<&str> = self.args.iter().map(String::as_str).collect();
        args.push("--no-worker");
        let dir = if n == 0 {
            self.root.join("api")
        } else {
            self.root.join(format!("api{n}"))
        };
        ServerProcess::start(exe, &dir, &args)
    }

    /// Worker number `n` with one job thread.
    pub fn start_worker(&self, exe: &Path, n: usize) -> std::io::Result<WorkerProcess> {
        let mut args: Vec<&str> = self.args.iter().map(String::as_str).collect();
        args.extend(["--workers", "1"]);
        WorkerProcess::start(exe, &self.root.join(format!("worker{n}")), &args)
    }
}
