//! Jobs: the durable queue. A worker claims a job with a lease that it renews by
//! heartbeats; a job whose lease expired is re-queued (or failed after
//! `max_attempts`). Every change bumps `version`, which is the job's ETag.

use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;

use super::{now_ms, rfc3339, Db};

pub const TERMINAL: [&str; 3] = ["succeeded", "failed", "canceled"];

#[derive(Debug, Clone, sqlx::FromRow)]
pub struct JobRow {
    pub id: String,
    pub tenant_id: String,
    pub kind: String,
    pub status: String,
    pub priority: i64,
    pub inputs: String,
    pub params: String,
    pub metadata: Option<String>,
    pub webhook: Option<String>,
    pub progress_stage: Option<String>,
    pub progress_fraction: f64,
    pub progress_message: Option<String>,
    pub warnings: String,
    pub error: Option<String>,
    pub attempts: i64,
    pub max_attempts: i64,
    pub lease_owner: Option<String>,
    pub lease_expires_at: Option<i64>,
    pub cancel_requested: i64,
    pub version: i64,
    pub created_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
    pub updated_at: i64,
    /// Encoded-output settings (JSON of `jobs::OutputSettings`), if given.
    pub output: Option<String>,
    /// JSON array of the webhook events subscribed to; NULL: `completed` only.
    pub webhook_events: Option<String>,
    /// JSON outcome of the `completed` webhook delivery.
    pub webhook_state: Option<String>,
    /// When the output TTL removed the job's outputs.
    pub outputs_expired_at: Option<i64>,
}

#[derive(Debug, Clone, sqlx::FromRow)]
pub struct OutputRow {
    pub job_id: String,
    pub name: String,
    pub media_type: String,
    pub sha256: String,
    pub bytes: i64,
    pub video: Option<String>,
}

#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct JobProgress {
    pub stage: String,
    /// 0..1
    pub fraction: f64,
    pub message: String,
}

#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct JobOutput {
    pub name: String,
    pub media_type: String,
    pub bytes: i64,
    pub sha256: String,
    pub url: String,
    /// For video outputs: probed metadata; frames are served at `{url}/frames/{n}`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub video: Option<super::assets::VideoMeta>,
}

/// A job's webhook: where it goes, which events, and how delivering the
/// `completed` event went.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct JobWebhook {
    pub url: String,
    /// Subscribed events: `started`, `progress`, `completed`.
    pub events: Vec<String>,
    /// Of the `completed` event: `waiting` (the job has not finished),
    /// `pending` (being delivered or retried), `delivered`, `failed` (gave up
    /// after the retry period; see `last_error`) or `none` (not subscribed).
    pub status: String,
    pub attempts: i64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_error: Option<String>,
    /// The `webhook-id` of the `completed` event.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub event_id: Option<String>,
}

#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct JobError {
    #[serde(rename = "type")]
    pub kind: String,
    pub detail: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
}

/// A job as the API shows it.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Job {
    pub id: String,
    pub kind: String,
    /// queued, running, succeeded, failed or canceled
    pub status: String,
    pub priority: i64,
    #[schema(value_type = Object)]
    pub inputs: Value,
    #[schema(value_type = Object)]
    pub params: Value,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub metadata: Option<Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub webhook: Option<JobWebhook>,
    /// Settings of the job's encoded video outputs, as submitted.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub output: Option<Value>,
    pub progress: JobProgress,
    pub attempts: i64,
    pub max_attempts: i64,
    pub cancel_requested: bool,
    pub warnings: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<JobError>,
    pub outputs: Vec<JobOutput>,
    pub created_at: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub started_at: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub finished_at: Option<String>,
    pub updated_at: String,
    /// When the output TTL (`--output-ttl`) removed the outputs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outputs_expired_at: Option<String>,
    /// Increments on every change; the ETag is `"<id>.<version>"`.
    pub version: i64,
}

impl JobRow {
    pub fn is_terminal(&self) -> bool {
        TERMINAL.contains(&self.status.as_str())
    }

    pub fn etag(&self) -> String {
        format!("\"{}.{}\"", self.id, self.version)
    }

    pub fn inputs_json(&self) -> Value {
        serde_json::from_str(&self.inputs).unwrap_or(Value::Null)
    }

    pub fn params_json(&self) -> Value {
        serde_json::from_str(&self.params).unwrap_or(Value::Null)
    }

    pub fn view(&self, outputs: &[OutputRow]) -> Job {
        // Inputs are stored resolved (hashes, metadata); clients see the asset ids they sent.
        let inputs = match self.inputs_json() {
            Value::Object(m) => Value::Object(
                m.into_iter()
                    .map(|(k, v)| {
                        let id = v.get("asset_id").cloned().unwrap_or(v);
                        (k, id)
                    })
                    .collect(),
            ),
            other => other,
        };
        Job {
            id: self.id.clone(),
            kind: self.kind.clone(),
            status: self.status.clone(),
            priority: self.priority,
            inputs,
            params: self.params_json(),
            metadata: self
                .metadata
                .as_deref()
                .and_then(|m| serde_json::from_str(m).ok()),
            webhook: self.webhook_view(),
            output: self
                .output
                .as_deref()
                .and_then(|m| serde_json::from_str(m).ok()),
            progress: JobProgress {
                stage: self
                    .progress_stage
                    .clone()
                    .unwrap_or_else(|| self.status.clone()),
                fraction: self.progress_fraction,
                message: self.progress_message.clone().unwrap_or_default(),
            },
            attempts: self.attempts,
            max_attempts: self.max_attempts,
            cancel_requested: self.cancel_requested != 0,
            warnings: serde_json::from_str(&self.warnings).unwrap_or_default(),
            error: self.error.as_deref().and_then(|e| {
                let v: Value = serde_json::from_str(e).ok()?;
                Some(JobError {
                    kind: v.get("type")?.as_str()?.to_string(),
                    detail: v.get("detail")?.as_str()?.to_string(),
                    field: v.get("field").and_then(|f| f.as_str()).map(String::from),
                })
            }),
            outputs: outputs
                .iter()
                .map(|o| JobOutput {
                    name: o.name.clone(),
                    media_type: o.media_type.clone(),
                    bytes: o.bytes,
                    sha256: o.sha256.clone(),
                    url: format!("/v1/jobs/{}/outputs/{}", self.id, o.name),
                    video: o
                        .video
                        .as_deref()
                        .and_then(|v| serde_json::from_str::<vsynth_core::video::VideoInfo>(v).ok())
                        .map(Into::into),
                })
                .collect(),
            created_at: rfc3339(self.created_at),
            started_at: self.started_at.map(rfc3339),
            finished_at: self.finished_at.map(rfc3339),
            updated_at: rfc3339(self.updated_at),
            outputs_expired_at: self.outputs_expired_at.map(rfc3339),
            version: self.version,
        }
    }

    fn webhook_view(&self) -> Option<JobWebhook> {
        let url = self.webhook.clone()?;
        let events = super::webhooks::subscribed(self);
        let state: Value = self
            .webhook_state
            .as_deref()
            .and_then(|s| serde_json::from_str(s).ok())
            .unwrap_or(Value::Null);
        let status = match state.get("status").and_then(|s| s.as_str()) {
            Some(s) => s.to_string(),
            None if !self.is_terminal() => "waiting".into(),
            // The transaction ending a job queues its `completed` event and
            // sets the state; none means it was not subscribed.
            None => "none".into(),
        };
        Some(JobWebhook {
            url,
            events,
            status,
            attempts: state.get("attempts").and_then(|a| a.as_i64()).unwrap_or(0),
            last_error: state
                .get("last_error")
                .and_then(|e| e.as_str())
                .map(String::from),
            event_id: state
                .get("event_id")
                .and_then(|e| e.as_str())
                .map(String::from),
        })
    }
}

pub struct NewJob<'a> {
    pub tenant_id: &'a str,
    pub kind: &'a str,
    pub priority: i64,
    pub inputs: &'a Value,
    pub params: &'a Value,
    pub metadata: Option<&'a Value>,
    pub webhook: Option<&'a str>,
    /// Subscribed webhook events (None: `completed` only).
    pub webhook_events: Option<&'a [String]>,
    pub max_attempts: i64,
    pub output: Option<&'a Value>,
}

pub async fn insert<'c, E>(exec: E, j: NewJob<'_>) -> Result<String, sqlx::Error>
where
    E: sqlx::Executor<'c, Database = sqlx::Any>,
{
    let id = uuid::Uuid::now_v7().to_string();
    let now = now_ms();
    sqlx::query(
        "INSERT INTO jobs (id, tenant_id, kind, status, priority, inputs, params, metadata, webhook,
                           max_attempts, created_at, updated_at, output, webhook_events)
         VALUES ($1, $2, $3, 'queued', $4, $5, $6, $7, $8, $9, $10, $11, $12, $13)",
    )
    .bind(&id)
    .bind(j.tenant_id)
    .bind(j.kind)
    .bind(j.priority)
    .bind(j.inputs.to_string())
    .bind(j.params.to_string())
    .bind(j.metadata.map(|m| m.to_string()))
    .bind(j.webhook)
    .bind(j.max_attempts)
    .bind(now)
    .bind(now)
    .bind(j.output.map(|o| o.to_string()))
    .bind(
        j.webhook_events
            .map(|e| serde_json::to_string(e).unwrap_or_else(|_| "[]".into())),
    )
    .execute(exec)
    .await?;
    Ok(id)
}

pub async fn get(db: &Db, tenant_id: &str, id: &str) -> Result<Option<JobRow>, sqlx::Error> {
    sqlx::query_as("SELECT * FROM jobs WHERE id = $1 AND tenant_id = $2")
        .bind(id)
        .bind(tenant_id)
        .fetch_optional(db)
        .await
}

pub async fn get_any(db: &Db, id: &str) -> Result<Option<JobRow>, sqlx::Error> {
    sqlx::query_as("SELECT * FROM jobs WHERE id = $1")
        .bind(id)
        .fetch_optional(db)
        .await
}

pub async fn outputs(db: &Db, job_id: &str) -> Result<Vec<OutputRow>, sqlx::Error> {
    sqlx::query_as("SELECT * FROM job_outputs WHERE job_id = $1 ORDER BY name")
        .bind(job_id)
        .fetch_all(db)
        .await
}

pub async fn output(db: &Db, job_id: &str, name: &str) -> Result<Option<OutputRow>, sqlx::Error> {
    sqlx::query_as("SELECT * FROM job_outputs WHERE job_id = $1 AND name = $2")
        .bind(job_id)
        .bind(name)
        .fetch_optional(db)
        .await
}

pub struct ListFilter<'a> {
    pub status: Option<&'a str>,
    pub kind: Option<&'a str>,
    pub cursor: Option<&'a str>,
    pub limit: i64,
}

pub async fn list(
    db: &Db,
    tenant_id: &str,
    f: &ListFilter<'_>,
) -> Result<Vec<JobRow>, sqlx::Error> {
    sqlx::query_as(
        "SELECT * FROM jobs WHERE tenant_id = $1
           AND (CAST($2 AS TEXT) IS NULL OR status = $2) AND (CAST($3 AS TEXT) IS NULL OR kind = $3)
           AND (CAST($4 AS TEXT) IS NULL OR id < $4)
         ORDER BY id DESC LIMIT $5",
    )
    .bind(tenant_id)
    .bind(f.status)
    .bind(f.kind)
    .bind(f.cursor)
    .bind(f.limit)
    .fetch_all(db)
    .await
}

/// Claim the next queued job for `owner`, fairly across tenants: the tenant
/// with the fewest running jobs goes first, ties going to the tenant served
/// longest ago (round robin, so one with 500 queued jobs cannot starve one
/// with 1); within a tenant, higher priority first, then the oldest. With
/// `tenant_limit > 0` a tenant never has more than that many jobs running.
///
/// On PostgreSQL claims are serialised by a transaction-scoped advisory lock
/// (so the running counts are exact across processes) and the row is taken
/// `FOR UPDATE SKIP LOCKED`.
pub async fn claim(
    db: &Db,
    owner: &str,
    lease_ms: i64,
    tenant_limit: i64,
) -> Result<Option<JobRow>, sqlx::Error> {
    let now = now_ms();
    let postgres = super::backend(db) == super::Backend::Postgres;
    let sql = format!(
        "UPDATE jobs SET status = 'running', lease_owner = $1, lease_expires_at = $2,
                attempts = attempts + 1, started_at = COALESCE(started_at, $3), updated_at = $3,
                progress_stage = 'starting', progress_fraction = 0, progress_message = NULL,
                version = version + 1
         WHERE status = 'queued' AND id = (
             SELECT j.id FROM jobs j
             JOIN tenants t ON t.id = j.tenant_id
             LEFT JOIN (SELECT tenant_id, COUNT(*) AS n FROM jobs WHERE status = 'running'
                        GROUP BY tenant_id) r ON r.tenant_id = j.tenant_id
             WHERE j.status = 'queued' AND ($4 <= 0 OR COALESCE(r.n, 0) < $4)
             ORDER BY COALESCE(r.n, 0), COALESCE(t.last_claimed_at, 0), j.priority DESC, j.id
             LIMIT 1{})
         RETURNING *",
        if postgres {
            " FOR UPDATE OF j SKIP LOCKED"
        } else {
            ""
        }
    );
    let mut tx = db.begin().await?;
    if postgres {
        sqlx::query("SELECT pg_advisory_xact_lock(7263001)")
            .execute(&mut *tx)
            .await?;
    }
    let row: Option<JobRow> = sqlx::query_as(&sql)
        .bind(owner)
        .bind(now + lease_ms)
        .bind(now)
        .bind(tenant_limit)
        .fetch_optional(&mut *tx)
        .await?;
    if let Some(job) = &row {
        sqlx::query("UPDATE tenants SET last_claimed_at = $1 WHERE id = $2")
            .bind(now)
            .bind(&job.tenant_id)
            .execute(&mut *tx)
            .await?;
        if job.webhook.is_some() {
            super::webhooks::enqueue(&mut tx, &job.id, "started").await?;
        }
    }
    tx.commit().await?;
    Ok(row)
}

/// Jobs queued or running for a tenant (per-tenant admission).
pub async fn active_count(db: &Db, tenant_id: &str) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar(
        "SELECT COUNT(*) FROM jobs WHERE tenant_id = $1 AND status IN ('queued', 'running')",
    )
    .bind(tenant_id)
    .fetch_one(db)
    .await
}

/// Renew the lease; returns whether cancellation was requested, or None when the lease was lost.
pub async fn heartbeat(
    db: &Db,
    id: &str,
    owner: &str,
    lease_ms: i64,
) -> Result<Option<bool>, sqlx::Error> {
    let row: Option<(i64,)> = sqlx::query_as(
        "UPDATE jobs SET lease_expires_at = $1 WHERE id = $2 AND lease_owner = $3 AND status = 'running'
         RETURNING cancel_requested",
    )
    .bind(now_ms() + lease_ms)
    .bind(id)
    .bind(owner)
    .fetch_optional(db)
    .await?;
    Ok(row.map(|(c,)| c != 0))
}

pub async fn set_progress(
    db: &Db,
    id: &str,
    owner: &str,
    stage: &str,
    fraction: f64,
    message: &str,
) -> Result<bool, sqlx::Error> {
    let r = sqlx::query(
        "UPDATE jobs SET progress_stage = $1, progress_fraction = $2, progress_message = $3,
                updated_at = $4, version = version + 1
         WHERE id = $5 AND lease_owner = $6 AND status = 'running'",
    )
    .bind(stage)
    .bind(fraction.clamp(0.0, 1.0))
    .bind(message)
    .bind(now_ms())
    .bind(id)
    .bind(owner)
    .execute(db)
    .await?;
    Ok(r.rows_affected() > 0)
}

/// A finished output ready to be published with the job's success.
pub struct PublishedOutput {
    pub name: String,
    pub media_type: String,
    pub sha256: String,
    pub bytes: u64,
    pub video: Option<String>,
}

/// Mark the job succeeded and publish its outputs in one transaction, fenced by
/// the lease so a worker that lost its lease cannot publish.
pub async fn succeed(
    db: &Db,
    id: &str,
    owner: &str,
    outputs: &[PublishedOutput],
    warnings: &[String],
) -> Result<bool, sqlx::Error> {
    let now = now_ms();
    let mut tx = db.begin().await?;
    let r = sqlx::query(
        "UPDATE jobs SET status = 'succeeded', progress_stage = 'done', progress_fraction = 1, progress_message = 'done',
                warnings = $1, finished_at = $2, updated_at = $3, lease_owner = NULL, lease_expires_at = NULL,
                version = version + 1
         WHERE id = $4 AND lease_owner = $5 AND status = 'running'",
    )
    .bind(serde_json::to_string(warnings).unwrap_or_else(|_| "[]".into()))
    .bind(now)
    .bind(now)
    .bind(id)
    .bind(owner)
    .execute(&mut *tx)
    .await?;
    if r.rows_affected() == 0 {
        tx.rollback().await?;
        return Ok(false);
    }
    sqlx::query("DELETE FROM job_outputs WHERE job_id = $1")
        .bind(id)
        .execute(&mut *tx)
        .await?;
    for o in outputs {
        sqlx::query(
            "INSERT INTO job_outputs (job_id, name, media_type, sha256, bytes, video) VALUES ($1, $2, $3, $4, $5, $6)",
        )
        .bind(id)
        .bind(&o.name)
        .bind(&o.media_type)
        .bind(&o.sha256)
        .bind(o.bytes as i64)
        .bind(&o.video)
        .execute(&mut *tx)
        .await?;
    }
    super::webhooks::enqueue(&mut tx, id, "completed").await?;
    tx.commit().await?;
    Ok(true)
}

/// Move a running job to `failed` or `canceled` with an error document.
pub async fn finish_unsuccessfully(
    db: &Db,
    id: &str,
    owner: &str,
    status: &str,
    error: &Value,
    warnings: &[String],
) -> Result<bool, sqlx::Error> {
    let now = now_ms();
    let mut tx = db.begin().await?;
    let r = sqlx::query(
        "UPDATE jobs SET status = $1, error = $2, warnings = $3, finished_at = $4, updated_at = $5,
                lease_owner = NULL, lease_expires_at = NULL, version = version + 1
         WHERE id = $6 AND lease_owner = $7 AND status = 'running'",
    )
    .bind(status)
    .bind(error.to_string())
    .bind(serde_json::to_string(warnings).unwrap_or_else(|_| "[]".into()))
    .bind(now)
    .bind(now)
    .bind(id)
    .bind(owner)
    .execute(&mut *tx)
    .await?;
    let written = r.rows_affected() > 0;
    if written {
        super::webhooks::enqueue(&mut tx, id, "completed").await?;
    }
    tx.commit().await?;
    Ok(written)
}

/// Ask a job to stop. Queued jobs are canceled at once; running ones are flagged
/// and stop at their next checkpoint. Returns the updated row.
pub async fn request_cancel(
    db: &Db,
    tenant_id: &str,
    id: &str,
) -> Result<Option<JobRow>, sqlx::Error> {
    let now = now_ms();
    let error = serde_json::json!({"type": crate::error::problem_type("canceled"), "detail": "canceled by the client"});
    let mut tx = db.begin().await?;
    let r = sqlx::query(
        "UPDATE jobs SET status = 'canceled', cancel_requested = 1, finished_at = $1, updated_at = $1,
                error = $2, version = version + 1
         WHERE id = $3 AND tenant_id = $4 AND status = 'queued'",
    )
    .bind(now)
    .bind(error.to_string())
    .bind(id)
    .bind(tenant_id)
    .execute(&mut *tx)
    .await?;
    if r.rows_affected() > 0 {
        super::webhooks::enqueue(&mut tx, id, "completed").await?;
    }
    tx.commit().await?;
    sqlx::query(
        "UPDATE jobs SET cancel_requested = 1, updated_at = $1, version = version + 1
         WHERE id = $2 AND tenant_id = $3 AND status = 'running' AND cancel_requested = 0",
    )
    .bind(now)
    .bind(id)
    .bind(tenant_id)
    .execute(db)
    .await?;
    get(db, tenant_id, id).await
}

/// Re-queue running jobs whose lease expired (or, with `all_running`, every
/// running job: used at start-up when this process holds the data dir lock).
/// Jobs out of attempts are failed with the reason. Returns the ids touched.
pub async fn recover(db: &Db, all_running: bool) -> Result<Vec<String>, sqlx::Error> {
    let now = now_ms();
    let cutoff = if all_running { i64::MAX } else { now };
    let error = serde_json::json!({
        "type": crate::error::problem_type("worker-lost"),
        "detail": "the worker running this job died or lost its lease too many times",
    });
    let mut tx = db.begin().await?;
    let failed: Vec<(String,)> = sqlx::query_as(
        "UPDATE jobs SET status = 'failed', error = $1, finished_at = $2, updated_at = $2,
                lease_owner = NULL, lease_expires_at = NULL, version = version + 1
         WHERE status = 'running' AND lease_expires_at < $3 AND attempts >= max_attempts RETURNING id",
    )
    .bind(error.to_string())
    .bind(now)
    .bind(cutoff)
    .fetch_all(&mut *tx)
    .await?;
    let requeued: Vec<(String,)> = sqlx::query_as(
        "UPDATE jobs SET status = 'queued', lease_owner = NULL, lease_expires_at = NULL,
                progress_stage = 'queued', progress_fraction = 0,
                progress_message = 'retrying after the previous worker was lost',
                updated_at = $1, version = version + 1
         WHERE status = 'running' AND lease_expires_at < $2 RETURNING id",
    )
    .bind(now)
    .bind(cutoff)
    .fetch_all(&mut *tx)
    .await?;
    // A canceled-while-queued-for-retry job should not run again.
    let canceled: Vec<(String,)> = sqlx::query_as(
        "UPDATE jobs SET status = 'canceled', finished_at = $1, updated_at = $1, version = version + 1
         WHERE status = 'queued' AND cancel_requested = 1 RETURNING id",
    )
    .bind(now)
    .fetch_all(&mut *tx)
    .await?;
    for (id,) in failed.iter().chain(&canceled) {
        super::webhooks::enqueue(&mut tx, id, "completed").await?;
    }
    tx.commit().await?;
    Ok(failed
        .into_iter()
        .chain(requeued)
        .chain(canceled)
        .map(|(id,)| id)
        .collect())
}

pub async fn counts_by_status(db: &Db) -> Result<Vec<(String, i64)>, sqlx::Error> {
    sqlx::query_as("SELECT status, COUNT(*) FROM jobs GROUP BY status")
        .fetch_all(db)
        .await
}

/// What [`delete`] did.
#[derive(Debug, PartialEq, Eq)]
pub enum Deleted {
    Deleted,
    NotFound,
    /// Queued or running: cancel it first.
    NotTerminal(String),
}

/// Delete a finished job of the tenant with its outputs (their blobs are left
/// to the garbage collector, which keeps those still referenced elsewhere).
/// Its queued webhook deliveries still go out: they carry their own payload.
pub async fn delete(db: &Db, tenant_id: &str, id: &str) -> Result<Deleted, sqlx::Error> {
    let mut tx = db.begin().await?;
    let status: Option<String> =
        sqlx::query_scalar("SELECT status FROM jobs WHERE id = $1 AND tenant_id = $2")
            .bind(id)
            .bind(tenant_id)
            .fetch_optional(&mut *tx)
            .await?;
    match status {
        None => return Ok(Deleted::NotFound),
        Some(s) if !TERMINAL.contains(&s.as_str()) => return Ok(Deleted::NotTerminal(s)),
        Some(_) => {}
    }
    sqlx::query("DELETE FROM job_outputs WHERE job_id = $1")
        .bind(id)
        .execute(&mut *tx)
        .await?;
    sqlx::query("DELETE FROM idempotency_keys WHERE tenant_id = $1 AND job_id = $2")
        .bind(tenant_id)
        .bind(id)
        .execute(&mut *tx)
        .await?;
    let r = sqlx::query(
        "DELETE FROM jobs WHERE id = $1 AND tenant_id = $2
           AND status IN ('succeeded', 'failed', 'canceled')",
    )
    .bind(id)
    .bind(tenant_id)
    .execute(&mut *tx)
    .await?;
    tx.commit().await?;
    Ok(if r.rows_affected() > 0 {
        Deleted::Deleted
    } else {
        Deleted::NotFound
    })
}

/// Remove the outputs of jobs that finished before `cutoff_ms` (the output
/// TTL); the jobs stay, with `outputs_expired_at` set. Returns their ids.
pub async fn expire_outputs(db: &Db, cutoff_ms: i64) -> Result<Vec<String>, sqlx::Error> {
    let now = now_ms();
    let mut tx = db.begin().await?;
    let ids: Vec<(String,)> = sqlx::query_as(
        "UPDATE jobs SET outputs_expired_at = $1, updated_at = $1, version = version + 1
         WHERE status = 'succeeded' AND finished_at < $2 AND outputs_expired_at IS NULL
         RETURNING id",
    )
    .bind(now)
    .bind(cutoff_ms)
    .fetch_all(&mut *tx)
    .await?;
    for (id,) in &ids {
        sqlx::query("DELETE FROM job_outputs WHERE job_id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?;
    }
    tx.commit().await?;
    Ok(ids.into_iter().map(|(id,)| id).collect())
}
