//! Per-tenant quotas: stored bytes (507) and the rate of new uploads (429).
//!
//! The byte quota counts the tenant's assets, the derived data this process
//! keeps for them (frame indexes), and unfinished resumable uploads (by
//! declared length), so a tenant cannot reserve space with tus creations it
//! never fills. The upload rate is a token bucket per tenant and process
//! (with several API processes the effective rate is per process).

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::Instant;

use crate::error::{ApiError, ApiResult};
use crate::state::AppState;

/// Bytes a tenant stores: its assets, their cached derived data, and the
/// declared length of its unfinished uploads.
pub async fn stored_bytes(state: &AppState, tenant_id: &str) -> ApiResult<u64> {
    let assets: Option<i64> =
        sqlx::query_scalar("SELECT CAST(SUM(bytes) AS BIGINT) FROM assets WHERE tenant_id = $1")
            .bind(tenant_id)
            .fetch_one(&state.db)
            .await?;
    let pending: Option<i64> = sqlx::query_scalar(
        "SELECT CAST(SUM(length) AS BIGINT) FROM uploads WHERE tenant_id = $1 AND asset_id IS NULL",
    )
    .bind(tenant_id)
    .fetch_one(&state.db)
    .await?;
    let shas: Vec<String> =
        sqlx::query_scalar("SELECT DISTINCT sha256 FROM assets WHERE tenant_id = $1")
            .bind(tenant_id)
            .fetch_all(&state.db)
            .await?;
    let cached: u64 = shas.iter().map(|s| state.blobs.derived_bytes(s)).sum();
    Ok((assets.unwrap_or(0).max(0) + pending.unwrap_or(0).max(0)) as u64 + cached)
}

/// The bytes the tenant may still upload (`u64::MAX` without a quota); a 507
/// problem when `incoming` (if known) does not fit.
pub async fn storage_headroom(
    state: &AppState,
    tenant_id: &str,
    incoming: Option<u64>,
) -> ApiResult<u64> {
    let quota = state.settings.tenant_max_storage_bytes;
    if quota == 0 {
        return Ok(u64::MAX);
    }
    let used = stored_bytes(state, tenant_id).await?;
    let headroom = quota.saturating_sub(used);
    if incoming.unwrap_or(0) > headroom || headroom == 0 {
        return Err(quota_exceeded(quota, used));
    }
    Ok(headroom)
}

pub fn quota_exceeded(quota: u64, used: u64) -> ApiError {
    ApiError::InsufficientStorage(format!(
        "the tenant's storage quota of {quota} bytes is reached ({used} bytes in use); delete assets to make room"
    ))
}

/// Token buckets of new uploads per tenant.
#[derive(Debug, Default)]
pub struct UploadRate {
    buckets: Mutex<HashMap<String, (f64, Instant)>>,
}

impl UploadRate {
    /// Take one token for `tenant_id`; 429 with a retry hint when empty.
    /// `per_minute` 0 means unlimited. The bucket holds a minute's worth.
    pub fn take(&self, tenant_id: &str, per_minute: u32) -> ApiResult<()> {
        if per_minute == 0 {
            return Ok(());
        }
        let cap = per_minute as f64;
        let rate = cap / 60.0;
        let now = Instant::now();
        let mut map = self
            .buckets
            .lock()
            .map_err(|_| ApiError::internal("upload rate lock poisoned"))?;
        let (tokens, last) = map.entry(tenant_id.to_string()).or_insert((cap, now));
        *tokens = (*tokens + now.duration_since(*last).as_secs_f64() * rate).min(cap);
        *last = now;
        if *tokens >= 1.0 {
            *tokens -= 1.0;
            Ok(())
        } else {
            let wait = ((1.0 - *tokens) / rate).ceil() as u64;
            Err(ApiError::RateLimited {
                detail: format!(
                    "upload rate limit of {per_minute} per minute reached; retry in {wait} s"
                ),
                retry_after_secs: wait.max(1),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bucket_allows_a_minutes_worth_then_refuses() {
        let r = UploadRate::default();
        for _ in 0..5 {
            r.take("t", 5).unwrap();
        }
        assert!(matches!(r.take("t", 5), Err(ApiError::RateLimited { .. })));
        // Other tenants have their own bucket; 0 is unlimited.
        r.take("u", 5).unwrap();
        for _ in 0..100 {
            r.take("t", 0).unwrap();
        }
    }
}
