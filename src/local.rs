//! Running a job in-process without a server (`vsynth run`, `vsynth demo`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use serde::Deserialize;
use serde_json::Value;
use vsynth_core::video;

use crate::jobs::progress::RunProgress;
use crate::jobs::{InputFile, InputKind, JobContext, Registry};

type LocalResult<T> = Result<T, Box<dyn std::error::Error + Send + Sync>>;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobFile {
    pub kind: String,
    #[serde(default)]
    pub inputs: BTreeMap<String, PathBuf>,
    #[serde(default)]
    pub params: Value,
}

/// Run the job described by `job_file`; outputs are copied into `out`.
pub fn run_job_file(
    job_file: &Path,
    out: &Path,
    workers: usize,
    show_progress: bool,
) -> LocalResult<Vec<PathBuf>> {
    let text =
        std::fs::read_to_string(job_file).map_err(|e| format!("{}: {e}", job_file.display()))?;
    let job: JobFile =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", job_file.display()))?;
    let base = job_file.parent().unwrap_or(Path::new("."));
    let inputs = job
        .inputs
        .iter()
        .map(|(k, p)| {
            (
                k.clone(),
                if p.is_absolute() {
                    p.clone()
                } else {
                    base.join(p)
                },
            )
        })
        .collect();
    run_job(&job.kind, inputs, &job.params, out, workers, show_progress)
}

/// Run one job of `kind` on local files.
pub fn run_job(
    kind_name: &str,
    input_paths: BTreeMap<String, PathBuf>,
    params: &Value,
    out: &Path,
    workers: usize,
    show_progress: bool,
) -> LocalResult<Vec<PathBuf>> {
    let registry = Registry::builtin();
    let kind = registry.get(kind_name).ok_or_else(|| {
        format!(
            "unknown job kind `{kind_name}`; known: {}",
            registry.names().join(", ")
        )
    })?;
    let media = vsynth_core::video::MediaLimits::default();
    std::fs::create_dir_all(out)?;
    let cache_root = out.join(".cache");
    let mut inputs = BTreeMap::new();
    for (name, path) in input_paths {
        let spec = kind
            .inputs()
            .iter()
            .find(|s| s.name == name)
            .ok_or_else(|| format!("`{kind_name}` takes no input `{name}`"))?;
        let info = match spec.kind {
            InputKind::Video => {
                Some(video::probe(&path, &media).map_err(|e| format!("{}: {e}", path.display()))?)
            }
            InputKind::Document | InputKind::JobOutput { .. } => None,
        };
        let (sha, _) = crate::storage::sha256_file(&path)?;
        inputs.insert(
            name,
            InputFile {
                asset_id: None,
                cache_dir: cache_root.join(&sha),
                sha256: sha,
                media_type: "application/octet-stream".into(),
                video: info,
                path,
                pin: None,
            },
        );
    }
    let params = kind
        .validate(params, &inputs)
        .map_err(|e| e.problem().detail)?;
    let progress = Arc::new(RunProgress::default());
    let staging = out.join(".staging");
    let pool = crate::jobs::runner::build_pool(workers)?;
    let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let bar = show_progress.then(|| spawn_bar(progress.clone(), done.clone()));
    let result = pool.install(|| -> LocalResult<Vec<PathBuf>> {
        let mut ctx = JobContext::new(inputs, params, media, progress.as_ref(), staging.clone())?;
        kind.run(&mut ctx).map_err(|e| e.to_string())?;
        let mut written = Vec::new();
        for o in ctx.into_outputs() {
            let ext = o.path.extension().and_then(|e| e.to_str()).unwrap_or("bin");
            let dst = out.join(format!("{}.{ext}", o.name));
            std::fs::rename(&o.path, &dst).or_else(|_| std::fs::copy(&o.path, &dst).map(|_| ()))?;
            written.push(dst);
        }
        Ok(written)
    });
    done.store(true, std::sync::atomic::Ordering::SeqCst);
    if let Some(b) = bar {
        let _ = b.join();
    }
    let _ = std::fs::remove_dir_all(&staging);
    for w in progress.warnings() {
        eprintln!("warning: {w}");
    }
    let written = result?;
    for p in &written {
        println!("{}", p.display());
    }
    Ok(written)
}

fn spawn_bar(
    progress: Arc<RunProgress>,
    done: Arc<std::sync::atomic::AtomicBool>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let bar = indicatif::ProgressBar::new(1000);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:40} {percent:>3}% {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        while !done.load(std::sync::atomic::Ordering::SeqCst) {
            if let Some((stage, f, msg)) = progress.take_update() {
                bar.set_position((f * 1000.0) as u64);
                bar.set_message(format!("{stage}: {msg}"));
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        bar.finish_and_clear();
    })
}
