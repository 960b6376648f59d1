//! The `vsynth` command line: serve, keys, migrate, run, demo, bench, openapi.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::config::{DataArgs, RunArgs, ServeArgs, Settings};

#[derive(Debug, Parser)]
#[command(name = "vsynth", version, about = "Video-based animation job service")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// Log lines as text or as one JSON object per line (for log shippers).
    #[arg(long, global = true, env = "VSYNTH_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    Text,
    Json,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the HTTP service (and its in-process worker).
    Serve(ServeArgs),
    /// Run jobs without an HTTP listener (scale-out worker; needs PostgreSQL
    /// and shared `--storage` when other processes serve the API).
    Worker(RunArgs),
    /// Delete blobs no asset, output or unfinished job refers to.
    Gc {
        #[command(flatten)]
        data: DataArgs,
        /// Keep unreferenced blobs younger than this (uploads still in flight).
        #[arg(long, default_value_t = 3600)]
        grace_secs: u64,
    },
    /// Manage API keys.
    Keys {
        #[command(subcommand)]
        command: KeysCommand,
    },
    /// Apply database migrations and exit.
    Migrate(DataArgs),
    /// Run one job in-process, without a server, writing outputs to a folder.
    Run {
        /// Job file: {"kind": ..., "inputs": {"video": "path"}, "params": {...}}; paths are relative to it.
        job: PathBuf,
        /// Where outputs go.
        #[arg(long, default_value = "./vsynth-out")]
        out: PathBuf,
        /// CPU threads.
        #[arg(long)]
        workers: Option<usize>,
    },
    /// Run the demo jobs end to end on built-in procedural inputs.
    Demo {
        #[arg(long, default_value = "./demo-out")]
        out: PathBuf,
    },
    /// Measure a benchmark suite: media, service, traffic, sprites, pose, panorama.
    Bench {
        suite: String,
        /// Print one JSON object {"suite": ..., "metrics": {...}}.
        #[arg(long)]
        json: bool,
        /// Smaller sizes (CI smoke run).
        #[arg(long)]
        quick: bool,
        /// traffic: also the 10-minute 1080p analysis (`long_*` metrics; minutes).
        #[arg(long)]
        long: bool,
        /// service: length of the load test in seconds (default 600; `--quick` 20).
        #[arg(long)]
        load_secs: Option<u64>,
    },
    /// Print the OpenAPI document generated from the code.
    Openapi,
}

#[derive(Debug, Subcommand)]
pub enum KeysCommand {
    /// Create a key and print it (shown only once).
    Create {
        #[arg(long)]
        name: String,
        /// Existing tenant to add the key to; default: a new tenant.
        #[arg(long)]
        tenant: Option<String>,
        #[command(flatten)]
        data: DataArgs,
    },
    /// List keys (never their secrets).
    List {
        #[command(flatten)]
        data: DataArgs,
    },
    /// Revoke a key by id or prefix; it stops working at once.
    Revoke {
        id: String,
        #[command(flatten)]
        data: DataArgs,
    },
    /// Print a tenant's webhook signing secret (`whsec_…`; created on first use).
    WebhookSecret {
        #[arg(long)]
        tenant: String,
        #[command(flatten)]
        data: DataArgs,
    },
    /// Replace a tenant's webhook signing secret and print the new one; for
    /// 24 h deliveries carry signatures with both, so receivers can switch.
    RotateWebhookSecret {
        #[arg(long)]
        tenant: String,
        #[command(flatten)]
        data: DataArgs,
    },
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_env("VSYNTH_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,sqlx=warn,tower_http=warn"));
    let logs = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    match cli.log_format {
        LogFormat::Text => logs.init(),
        LogFormat::Json => logs.json().flatten_event(true).init(),
    }
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match rt.block_on(run(cli)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

async fn open(
    data: &DataArgs,
) -> Result<(crate::db::Db, crate::storage::BlobStore), crate::startup::StartupError> {
    crate::startup::open_data(
        &data.data_dir,
        &data.database_url(),
        data.storage.as_deref(),
        data.cache_max_bytes,
    )
    .await
}

type CliResult = Result<(), Box<dyn std::error::Error + Send + Sync>>;

async fn run(cli: Cli) -> CliResult {
    match cli.command {
        Command::Serve(args) => {
            crate::spawn::exit_with_parent();
            let settings = Settings::from_serve_args(&args)?;
            let app = crate::startup::Application::build(settings).await?;
            // Tests and scripts read this line to learn the port.
            println!(
                "vsynth listening on http://{}:{}",
                args.bind.ip(),
                app.port()
            );
            app.run_until_stopped().await?;
        }
        Command::Worker(args) => {
            crate::spawn::exit_with_parent();
            let settings = Settings::from_run_args(&args)?;
            let app = crate::startup::Application::build(settings).await?;
            println!("vsynth worker {} running", app.state().worker_id);
            app.run_until_stopped().await?;
        }
        Command::Gc { data, grace_secs } => {
            let (db, blobs) = open(&data).await?;
            let report = crate::gc::sweep(&db, &blobs, grace_secs).await?;
            println!("{}", serde_json::to_string(&report)?);
        }
        Command::Keys { command } => match command {
            KeysCommand::Create { name, tenant, data } => {
                let (db, _) = open(&data).await?;
                let k = crate::db::keys::create(&db, &name, tenant.as_deref(), None).await?;
                println!("{}", k.secret);
                eprintln!(
                    "key {} for tenant {} (store it now: it is not shown again)",
                    k.id, k.tenant_id
                );
            }
            KeysCommand::List { data } => {
                let (db, _) = open(&data).await?;
                for (id, tenant, name, prefix, revoked) in crate::db::keys::list(&db).await? {
                    println!(
                        "{id}\t{tenant}\t{name}\t{prefix}…\t{}",
                        if revoked { "revoked" } else { "active" }
                    );
                }
            }
            KeysCommand::Revoke { id, data } => {
                let (db, _) = open(&data).await?;
                if !crate::db::keys::revoke(&db, &id).await? {
                    return Err(format!("no active key `{id}`").into());
                }
                println!("revoked {id}");
            }
            KeysCommand::WebhookSecret { tenant, data } => {
                let (db, _) = open(&data).await?;
                let secret = crate::db::webhooks::current_secret(&db, &tenant)
                    .await?
                    .ok_or_else(|| format!("no tenant `{tenant}`"))?;
                println!("{secret}");
            }
            KeysCommand::RotateWebhookSecret { tenant, data } => {
                let (db, _) = open(&data).await?;
                let secret = crate::db::webhooks::rotate_secret(&db, &tenant)
                    .await?
                    .ok_or_else(|| format!("no tenant `{tenant}`"))?;
                println!("{secret}");
                eprintln!("the previous secret keeps signing alongside for 24 h");
            }
        },
        Command::Migrate(data) => {
            open(&data).await?;
            println!("migrations applied");
        }
        Command::Run { job, out, workers } => {
            let workers = workers.unwrap_or_else(crate::config::default_workers);
            tokio::task::spawn_blocking(move || {
                crate::local::run_job_file(&job, &out, workers, true)
            })
            .await??;
        }
        Command::Demo { out } => {
            tokio::task::spawn_blocking(move || crate::demo::run(&out)).await??;
        }
        Command::Bench {
            suite,
            json,
            quick,
            long,
            load_secs,
        } => {
            let metrics = crate::bench::run(&suite, quick, long, load_secs).await?;
            let doc = serde_json::json!({"suite": suite, "metrics": metrics});
            if json {
                println!("{doc}");
            } else {
                println!("{}", serde_json::to_string_pretty(&doc)?);
            }
        }
        Command::Openapi => {
            println!("{}", crate::routes::openapi().to_pretty_json()?);
        }
    }
    Ok(())
}
