//! Idempotency keys for job submission: same key + same body → the same job;
//! same key + different body → 422; a duplicate while the first is still
//! being created → 409.

use super::{now_ms, Db};

pub enum Claim {
    /// The key is new and now reserved for this request.
    Reserved,
    /// The key was used before with this body; here is its job.
    Existing(String),
    /// The key was used with a different body.
    Mismatch,
    /// The first request with this key is still in flight.
    InFlight,
}

pub async fn claim(
    db: &Db,
    tenant_id: &str,
    key: &str,
    request_hash: &str,
) -> Result<Claim, sqlx::Error> {
    let inserted = sqlx::query(
        "INSERT INTO idempotency_keys (tenant_id, key, request_hash, created_at) VALUES ($1, $2, $3, $4)
         ON CONFLICT (tenant_id, key) DO NOTHING",
    )
    .bind(tenant_id)
    .bind(key)
    .bind(request_hash)
    .bind(now_ms())
    .execute(db)
    .await?;
    if inserted.rows_affected() == 1 {
        return Ok(Claim::Reserved);
    }
    let (hash, job_id): (String, Option<String>) = sqlx::query_as(
        "SELECT request_hash, job_id FROM idempotency_keys WHERE tenant_id = $1 AND key = $2",
    )
    .bind(tenant_id)
    .bind(key)
    .fetch_one(db)
    .await?;
    Ok(match (hash == request_hash, job_id) {
        (false, _) => Claim::Mismatch,
        (true, Some(j)) => Claim::Existing(j),
        (true, None) => Claim::InFlight,
    })
}

pub async fn complete(
    db: &Db,
    tenant_id: &str,
    key: &str,
    job_id: &str,
) -> Result<(), sqlx::Error> {
    sqlx::query("UPDATE idempotency_keys SET job_id = $1 WHERE tenant_id = $2 AND key = $3")
        .bind(job_id)
        .bind(tenant_id)
        .bind(key)
        .execute(db)
        .await?;
    Ok(())
}

/// Forget a reservation whose request failed validation, so the key can be reused.
pub async fn release(db: &Db, tenant_id: &str, key: &str) -> Result<(), sqlx::Error> {
    sqlx::query(
        "DELETE FROM idempotency_keys WHERE tenant_id = $1 AND key = $2 AND job_id IS NULL",
    )
    .bind(tenant_id)
    .bind(key)
    .execute(db)
    .await?;
    Ok(())
}
