//! The webhook outbox and the tenants' signing secrets.
//!
//! Every event a job's subscriber should see (`started`, `progress`,
//! `completed`) becomes one `webhook_deliveries` row, written in the same
//! transaction as the status change it reports, so neither a crash nor a
//! restart can lose it; the row's `event_id` is the `webhook-id` header that
//! receivers deduplicate on. The payload is a snapshot of the job taken then.

use rand::RngCore;
use serde_json::{json, Value};

use super::jobs::JobRow;
use super::{now_ms, rfc3339, Db};

/// The events a job can subscribe to (`webhook_events`).
pub const EVENTS: [&str; 3] = ["started", "progress", "completed"];

/// The events of a job that gave no `webhook_events`.
pub const DEFAULT_EVENTS: [&str; 1] = ["completed"];

/// How long the previous secret still signs after a rotation.
pub const ROTATION_OVERLAP_MS: i64 = 24 * 3600 * 1000;

/// The events `job` subscribed to.
pub fn subscribed(job: &JobRow) -> Vec<String> {
    job.webhook_events
        .as_deref()
        .and_then(|e| serde_json::from_str::<Vec<String>>(e).ok())
        .unwrap_or_else(|| DEFAULT_EVENTS.iter().map(|e| e.to_string()).collect())
}

/// Queue event `event` of job `job_id` if the job has a webhook that wants it;
/// returns whether a delivery was queued. Run it on the transaction that made
/// the change, after the change.
pub async fn enqueue(
    conn: &mut sqlx::AnyConnection,
    job_id: &str,
    event: &str,
) -> Result<bool, sqlx::Error> {
    let Some(job): Option<JobRow> = sqlx::query_as("SELECT * FROM jobs WHERE id = $1")
        .bind(job_id)
        .fetch_optional(&mut *conn)
        .await?
    else {
        return Ok(false);
    };
    let Some(url) = job.webhook.clone() else {
        return Ok(false);
    };
    if !subscribed(&job).iter().any(|e| e == event) {
        return Ok(false);
    }
    let outputs = if job.status == "succeeded" {
        sqlx::query_as("SELECT * FROM job_outputs WHERE job_id = $1 ORDER BY name")
            .bind(job_id)
            .fetch_all(&mut *conn)
            .await?
    } else {
        Vec::new()
    };
    let now = now_ms();
    let event_id = format!("evt_{}", uuid::Uuid::now_v7().simple());
    let payload = json!({
        "type": format!("job.{event}"),
        "timestamp": rfc3339(now),
        "data": job.view(&outputs),
    });
    sqlx::query(
        "INSERT INTO webhook_deliveries (job_id, url, payload, next_attempt_at, created_at, event_id, event_type, tenant_id)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8)",
    )
    .bind(job_id)
    .bind(url)
    .bind(payload.to_string())
    .bind(now)
    .bind(now)
    .bind(&event_id)
    .bind(event)
    .bind(&job.tenant_id)
    .execute(&mut *conn)
    .await?;
    if event == "completed" {
        let state = json!({"status": "pending", "attempts": 0, "event_id": event_id});
        sqlx::query("UPDATE jobs SET webhook_state = $1 WHERE id = $2")
            .bind(state.to_string())
            .bind(job_id)
            .execute(&mut *conn)
            .await?;
    }
    Ok(true)
}

/// Record the outcome of the job's `completed` delivery on the job (its
/// `webhook.status`); a change of the job resource, so its version moves.
pub async fn record_on_job(db: &Db, job_id: &str, state: &Value) -> Result<(), sqlx::Error> {
    sqlx::query(
        "UPDATE jobs SET webhook_state = $1, updated_at = $2, version = version + 1 WHERE id = $3",
    )
    .bind(state.to_string())
    .bind(now_ms())
    .bind(job_id)
    .execute(db)
    .await?;
    Ok(())
}

/// A new Standard Webhooks secret: `whsec_` and 32 random bytes in base64.
pub fn generate_secret() -> String {
    use base64::Engine;
    let mut b = [0u8; 32];
    rand::thread_rng().fill_bytes(&mut b);
    format!(
        "whsec_{}",
        base64::engine::general_purpose::STANDARD.encode(b)
    )
}

/// The tenant's current secret (created on first use); None for no such tenant.
pub async fn current_secret(db: &Db, tenant_id: &str) -> Result<Option<String>, sqlx::Error> {
    sqlx::query("UPDATE tenants SET webhook_secret = $1 WHERE id = $2 AND webhook_secret IS NULL")
        .bind(generate_secret())
        .bind(tenant_id)
        .execute(db)
        .await?;
    sqlx::query_scalar("SELECT webhook_secret FROM tenants WHERE id = $1")
        .bind(tenant_id)
        .fetch_optional(db)
        .await
        .map(Option::flatten)
}

/// The secrets deliveries of the tenant are signed with: the current one and,
/// for a day after a rotation, the previous one (receivers accept either).
pub async fn signing_secrets(db: &Db, tenant_id: &str) -> Result<Vec<String>, sqlx::Error> {
    let Some(current) = current_secret(db, tenant_id).await? else {
        return Ok(Vec::new());
    };
    let row: Option<(Option<String>, Option<i64>)> = sqlx::query_as(
        "SELECT webhook_secret_previous, webhook_secret_rotated_at FROM tenants WHERE id = $1",
    )
    .bind(tenant_id)
    .fetch_optional(db)
    .await?;
    let mut out = vec![current];
    if let Some((Some(prev), Some(at))) = row {
        if now_ms() - at < ROTATION_OVERLAP_MS {
            out.push(prev);
        }
    }
    Ok(out)
}

/// Replace the tenant's secret with a new one (returned); the old one keeps
/// signing alongside for a day. None for no such tenant.
pub async fn rotate_secret(db: &Db, tenant_id: &str) -> Result<Option<String>, sqlx::Error> {
    let Some(old) = current_secret(db, tenant_id).await? else {
        return Ok(None);
    };
    let new = generate_secret();
    sqlx::query(
        "UPDATE tenants SET webhook_secret = $1, webhook_secret_previous = $2, webhook_secret_rotated_at = $3
         WHERE id = $4",
    )
    .bind(&new)
    .bind(old)
    .bind(now_ms())
    .bind(tenant_id)
    .execute(db)
    .await?;
    Ok(Some(new))
}

/// Forget deliveries that ended (delivered or given up) before `cutoff_ms`;
/// returns how many.
pub async fn prune(db: &Db, cutoff_ms: i64) -> Result<u64, sqlx::Error> {
    let r = sqlx::query(
        "DELETE FROM webhook_deliveries WHERE status IN ('delivered', 'failed') AND created_at < $1",
    )
    .bind(cutoff_ms)
    .execute(db)
    .await?;
    Ok(r.rows_affected())
}
