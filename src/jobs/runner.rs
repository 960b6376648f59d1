//! The in-process worker: claims jobs from the database queue with a lease,
//! runs them on a dedicated rayon pool (never on tokio's threads), heartbeats,
//! persists progress, honours cancellation and publishes outputs atomically.

use std::collections::BTreeMap;
use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::sync::{oneshot, Semaphore};
use vsynth_core::video::VideoInfo;

use super::context::{InputFile, StagedOutput};
use super::progress::RunProgress;
use super::{JobContext, JobFailure};
use crate::db::jobs::{self as jobdb, JobRow, PublishedOutput};
use crate::state::AppState;

/// Build the CPU pool for jobs. Its threads run at a lower scheduling priority
/// so the API stays responsive while every core is busy with jobs.
pub fn build_pool(threads: usize) -> std::io::Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("vsynth-job-{i}"))
        .start_handler(|_| lower_thread_priority())
        .build()
        .map_err(std::io::Error::other)
}

fn lower_thread_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: plain syscalls on the calling thread; on Linux the nice value is per thread.
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 10);
    }
}

/// Claim and run jobs until the process exits.
pub async fn run(state: AppState, pool: Arc<rayon::ThreadPool>) {
    let slots = Arc::new(Semaphore::new(state.settings.workers));
    let lease_ms = state.settings.lease.as_millis() as i64;
    loop {
        let Ok(permit) = slots.clone().acquire_owned().await else {
            return;
        };
        let limit = state.settings.tenant_max_running;
        match jobdb::claim(&state.db, &state.worker_id, lease_ms, limit).await {
            Ok(Some(job)) => {
                state.job_changed(&job.id);
                let (state, pool) = (state.clone(), pool.clone());
                tokio::spawn(async move {
                    execute(state, pool, job).await;
                    drop(permit);
                });
            }
            Ok(None) => {
                drop(permit);
                tokio::select! {
                    _ = state.queue_wake.notified() => {}
                    _ = tokio::time::sleep(Duration::from_secs(1)) => {}
                }
            }
            Err(e) => {
                drop(permit);
                tracing::warn!(error = %e, "claiming a job failed; retrying");
                tokio::time::sleep(Duration::from_millis(500)).await;
            }
        }
    }
}

/// Periodically re-queue jobs whose worker stopped heartbeating.
pub async fn reaper(state: AppState) {
    let every = (state.settings.lease / 3).max(Duration::from_millis(500));
    loop {
        tokio::time::sleep(every).await;
        match jobdb::recover(&state.db, false).await {
            Ok(ids) if !ids.is_empty() => {
                tracing::warn!(?ids, "recovered jobs with expired leases");
                for id in &ids {
                    state.job_changed(id);
                }
                state.queue_wake.notify_one();
                super::webhooks::wake(&state);
            }
            Ok(_) => {}
            Err(e) => tracing::warn!(error = %e, "lease recovery failed"),
        }
    }
}

type RunResult = (Result<(), JobFailure>, Vec<StagedOutput>);

async fn execute(state: AppState, pool: Arc<rayon::ThreadPool>, job: JobRow) {
    let started = Instant::now();
    let progress = Arc::new(RunProgress::default());
    if let Ok(mut m) = state.running.lock() {
        m.insert(job.id.clone(), progress.clone());
    }
    let staging = state
        .blobs
        .temp_path(&format!("job-{}-{}", job.id, job.attempts));
    let outcome = run_attempt(&state, &pool, &job, progress.clone(), &staging).await;
    if let Ok(mut m) = state.running.lock() {
        m.remove(&job.id);
    }
    let status = finish(&state, &job, &progress, outcome).await;
    let _ = tokio::fs::remove_dir_all(&staging).await;
    state
        .metrics
        .observe_job(&job.kind, status, started.elapsed().as_secs_f64());
    state.job_changed(&job.id);
}

/// Run one attempt, heartbeating and persisting progress until it ends.
async fn run_attempt(
    state: &AppState,
    pool: &rayon::ThreadPool,
    job: &JobRow,
    progress: Arc<RunProgress>,
    staging: &std::path::Path,
) -> Result<RunResult, JobFailure> {
    let kind = state
        .kinds
        .get(&job.kind)
        .ok_or_else(|| JobFailure::Invalid {
            detail: format!("unknown job kind `{}`", job.kind),
            field: Some("kind".into()),
        })?;
    let mut inputs: BTreeMap<String, InputFile> = serde_json::from_str(&job.inputs)
        .map_err(|e| JobFailure::Internal(format!("stored inputs unreadable: {e}")))?;
    for input in inputs.values_mut() {
        input.path = match state.blobs.fetch(&input.sha256).await {
            Ok(f) => {
                let (path, pin) = f.into_parts();
                input.pin = Some(Arc::new(pin));
                path
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(JobFailure::Invalid {
                    detail: format!("input asset {:?} is no longer stored", input.asset_id),
                    field: Some("inputs".into()),
                })
            }
            Err(e) => return Err(JobFailure::Internal(format!("fetching an input: {e}"))),
        };
        input.cache_dir = state.blobs.cache_dir(&input.sha256);
    }
    let params = job.params_json();
    let output: super::OutputSettings = job
        .output
        .as_deref()
        .and_then(|o| serde_json::from_str(o).ok())
        .unwrap_or_default();
    let media = state.settings.media.clone();
    let staging = staging.to_path_buf();
    let (tx, mut rx) = oneshot::channel::<RunResult>();
    let p = progress.clone();
    pool.spawn(move || {
        let result = std::panic::catch_unwind(AssertUnwindSafe(|| {
            let mut ctx = JobContext::new(inputs, params, media, p.as_ref(), staging)?;
            ctx.output = output;
            let r = kind.run(&mut ctx);
            Ok::<_, JobFailure>((r, ctx.into_outputs()))
        }));
        let out = match result {
            Ok(Ok(v)) => v,
            Ok(Err(e)) => (Err(e), vec![]),
            Err(panic) => {
                let msg = panic
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "panic".into());
                tracing::error!(panic = %msg, "job panicked");
                (
                    Err(JobFailure::Internal(
                        "the job crashed; this is a bug and has been logged".into(),
                    )),
                    vec![],
                )
            }
        };
        let _ = tx.send(out);
    });

    let lease_ms = state.settings.lease.as_millis() as i64;
    let max_runtime = state
        .settings
        .max_runtime
        .get(&job.kind)
        .copied()
        .unwrap_or_else(|| kind_limit(state, &job.kind));
    let deadline = tokio::time::sleep(max_runtime);
    tokio::pin!(deadline);
    let mut timed_out = false;
    // Progress webhooks go out at most once per tenth of the work.
    let wants_progress = job.webhook.is_some()
        && crate::db::webhooks::subscribed(job)
            .iter()
            .any(|e| e == "progress");
    let mut progress_step_sent = 0i64;
    let mut progress_tick = tokio::time::interval(Duration::from_millis(200));
    let mut heartbeat =
        tokio::time::interval((state.settings.lease / 3).max(Duration::from_millis(200)));
    loop {
        tokio::select! {
            r = &mut rx => {
                let r = r.map_err(|_| JobFailure::Internal("the job's worker thread vanished".into()))?;
                return Ok(match r {
                    (Err(JobFailure::Canceled), _) if timed_out => {
                        (Err(JobFailure::TimedOut(max_runtime.as_secs())), vec![])
                    }
                    other => other,
                });
            }
            _ = &mut deadline, if !timed_out => {
                tracing::warn!(job = %job.id, kind = %job.kind, "job exceeded its maximum runtime; stopping it");
                timed_out = true;
                progress.cancel();
            }
            _ = progress_tick.tick() => {
                if let Some((stage, fraction, message)) = progress.take_update() {
                    if let Ok(true) = jobdb::set_progress(&state.db, &job.id, &state.worker_id, &stage, fraction, &message).await {
                        state.job_changed(&job.id);
                        let step = (fraction.clamp(0.0, 1.0) * 10.0).floor() as i64;
                        if wants_progress && step > progress_step_sent {
                            progress_step_sent = step;
                            queue_progress_event(state, &job.id).await;
                        }
                    }
                }
            }
            _ = heartbeat.tick() => {
                match jobdb::heartbeat(&state.db, &job.id, &state.worker_id, lease_ms).await {
                    Ok(Some(true)) => progress.cancel(),
                    Ok(Some(false)) => {}
                    Ok(None) => {
                        // Someone else owns the job now (our lease expired): stop and publish nothing.
                        tracing::warn!(job = %job.id, "lease lost; abandoning attempt");
                        progress.cancel();
                    }
                    Err(e) => tracing::warn!(error = %e, "heartbeat failed"),
                }
            }
        }
    }
}

async fn queue_progress_event(state: &AppState, job_id: &str) {
    let queued = match state.db.acquire().await {
        Ok(mut conn) => crate::db::webhooks::enqueue(&mut conn, job_id, "progress").await,
        Err(e) => Err(e),
    };
    match queued {
        Ok(true) => super::webhooks::wake(state),
        Ok(false) => {}
        Err(e) => tracing::warn!(error = %e, "queueing a progress webhook failed"),
    }
}

fn kind_limit(state: &AppState, kind: &str) -> Duration {
    state
        .kinds
        .get(kind)
        .map(|k| k.max_runtime())
        .unwrap_or(Duration::from_secs(3600))
}

/// Hourly: delete blobs nothing refers to that are older than an hour (left by
/// processes killed between upload and commit, deleted jobs, expired outputs),
/// and webhook deliveries that ended more than a week ago.
pub async fn collect_garbage(state: AppState) {
    let every = Duration::from_secs(3600);
    loop {
        tokio::time::sleep(every).await;
        let week_ago = crate::db::now_ms() - 7 * 24 * 3600 * 1000;
        if let Err(e) = crate::db::webhooks::prune(&state.db, week_ago).await {
            tracing::warn!(error = %e, "pruning old webhook deliveries failed");
        }
        match crate::gc::sweep(&state.db, &state.blobs, every.as_secs()).await {
            Ok(r) if r.deleted > 0 => {
                tracing::info!(deleted = r.deleted, "collected orphaned blobs")
            }
            Ok(_) => {}
            Err(e) => tracing::warn!(error = %e, "blob garbage collection failed"),
        }
    }
}

/// Record the attempt's outcome; returns the final status.
async fn finish(
    state: &AppState,
    job: &JobRow,
    progress: &RunProgress,
    outcome: Result<RunResult, JobFailure>,
) -> &'static str {
    let warnings = progress.warnings();
    let result = match outcome {
        Ok((Ok(()), outputs)) => publish(state, job, outputs, &warnings).await,
        Ok((Err(e), _)) | Err(e) => Err(e),
    };
    let (status, written) = match result {
        Ok(true) => ("succeeded", true),
        Ok(false) => ("lost", false),
        Err(e) => {
            let status = if matches!(e, JobFailure::Canceled) {
                "canceled"
            } else {
                "failed"
            };
            if let JobFailure::Internal(msg) = &e {
                tracing::error!(job = %job.id, kind = %job.kind, error = %msg, "job failed");
            }
            let written = jobdb::finish_unsuccessfully(
                &state.db,
                &job.id,
                &state.worker_id,
                status,
                &e.to_json(),
                &warnings,
            )
            .await
            .unwrap_or(false);
            (status, written)
        }
    };
    // The transaction that recorded the outcome queued its webhook event.
    if written && job.webhook.is_some() {
        super::webhooks::wake(state);
    }
    status
}

/// Move staged outputs into the blob store, then publish them with the job's success.
async fn publish(
    state: &AppState,
    job: &JobRow,
    outputs: Vec<StagedOutput>,
    warnings: &[String],
) -> Result<bool, JobFailure> {
    let blobs = state.blobs.clone();
    let published =
        tokio::task::spawn_blocking(move || -> std::io::Result<Vec<PublishedOutput>> {
            outputs
                .into_iter()
                .map(|o| {
                    let (sha, bytes) = blobs.ingest_file(&o.path)?;
                    if let Some(index) = &o.index {
                        // Derived data: a failure only costs a later re-index.
                        if let Err(e) = index.save(&blobs.cache_dir(&sha)) {
                            tracing::warn!(error = %e, "could not store an output's frame index");
                        }
                        blobs.derived_changed(&sha);
                    }
                    Ok(PublishedOutput {
                        name: o.name,
                        media_type: o.media_type,
                        sha256: sha,
                        bytes,
                        video: o
                            .video
                            .as_ref()
                            .and_then(|v: &VideoInfo| serde_json::to_string(v).ok()),
                    })
                })
                .collect()
        })
        .await
        .map_err(|e| JobFailure::Internal(e.to_string()))??;
    if !state.settings.fault_publish_delay.is_zero() {
        // Tell the fault test where we are, then give it time to kill us.
        let marker = state
            .settings
            .data_dir
            .join(format!("fault-publishing-{}", job.id));
        let _ = tokio::fs::write(&marker, b"").await;
        tokio::time::sleep(state.settings.fault_publish_delay).await;
    }
    // Blobs reach the shared store before the rows naming them are committed.
    for o in &published {
        state
            .blobs
            .share(&o.sha256)
            .await
            .map_err(|e| JobFailure::Internal(format!("storing output {}: {e}", o.name)))?;
    }
    jobdb::succeed(&state.db, &job.id, &state.worker_id, &published, warnings)
        .await
        .map_err(|e| JobFailure::Internal(format!("publishing outputs: {e}")))
}
