//! Per-tenant quotas: stored bytes (507) and the rate of new uploads (429).
//!
//! The byte quota counts the tenant's assets, the derived data this process
//! caches for them and for its outputs (frame indexes), unfinished resumable
//! uploads (by declared length, so a tenant cannot reserve space with tus
//! creations it never fills) and its jobs' outputs; when it is reached,
//! uploads and new jobs are refused until assets or jobs are deleted (or
//! outputs expire). The upload rate is a token bucket per tenant and process
//! (with several API processes the effective rate is per process).

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::Instant;

use crate::error::{ApiError, ApiResult};
use crate::state::AppState;

/// What a tenant stores, by kind. A new kind of stored data is one more
/// field here and one more query in [`stored`].
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct StoredBytes {
    pub assets: u64,
    /// Declared length of unfinished resumable uploads.
    pub pending_uploads: u64,
    /// Outputs of the tenant's jobs (until deleted or expired).
    pub outputs: u64,
    /// Derived data this process caches for the tenant's assets and outputs.
    pub cache: u64,
}

impl StoredBytes {
    pub fn total(&self) -> u64 {
        self.assets
            .saturating_add(self.pending_uploads)
            .saturating_add(self.outputs)
            .saturating_add(self.cache)
    }
}

async fn sum(state: &AppState, sql: &str, tenant_id: &str) -> ApiResult<u64> {
    let n: Option<i64> = sqlx::query_scalar(sql)
        .bind(tenant_id)
        .fetch_one(&state.db)
        .await?;
    Ok(n.unwrap_or(0).max(0) as u64)
}

/// What the tenant stores.
pub async fn stored(state: &AppState, tenant_id: &str) -> ApiResult<StoredBytes> {
    Ok(StoredBytes {
        assets: sum(
            state,
            "SELECT CAST(SUM(bytes) AS BIGINT) FROM assets WHERE tenant_id = $1",
            tenant_id,
        )
        .await?,
        pending_uploads: sum(
            state,
            "SELECT CAST(SUM(length) AS BIGINT) FROM uploads WHERE tenant_id = $1 AND asset_id IS NULL",
            tenant_id,
        )
        .await?,
        outputs: sum(
            state,
            "SELECT CAST(SUM(o.bytes) AS BIGINT) FROM job_outputs o JOIN jobs j ON j.id = o.job_id
             WHERE j.tenant_id = $1",
            tenant_id,
        )
        .await?,
        cache: cached_bytes(state, tenant_id).await?,
    })
}

/// Derived bytes cached for the blobs the tenant's assets and outputs name.
async fn cached_bytes(state: &AppState, tenant_id: &str) -> ApiResult<u64> {
    let shas: Vec<String> = sqlx::query_scalar(
        "SELECT sha256 FROM assets WHERE tenant_id = $1
         UNION SELECT o.sha256 FROM job_outputs o JOIN jobs j ON j.id = o.job_id
         WHERE j.tenant_id = $1",
    )
    .bind(tenant_id)
    .fetch_all(&state.db)
    .await?;
    Ok(shas.iter().map(|s| state.blobs.derived_bytes(s)).sum())
}

/// Bytes a tenant stores: assets, unfinished uploads, job outputs and cache.
pub async fn stored_bytes(state: &AppState, tenant_id: &str) -> ApiResult<u64> {
    Ok(stored(state, tenant_id).await?.total())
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
        "the tenant's storage quota of {quota} bytes is reached ({used} bytes in use); delete assets or jobs to make room"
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
    fn stored_bytes_add_up_every_kind_without_overflowing() {
        let s = StoredBytes {
            assets: 10,
            pending_uploads: 5,
            outputs: 7,
            cache: 3,
        };
        assert_eq!(s.total(), 25);
        let big = StoredBytes {
            assets: u64::MAX,
            outputs: 1,
            ..StoredBytes::default()
        };
        assert_eq!(big.total(), u64::MAX);
    }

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
