//! Garbage collection of blobs nothing refers to.
//!
//! Blobs are uploaded before the row naming them is committed, so a process
//! killed between the two (or a job attempt that lost its lease) leaves a blob
//! no asset, output or queued job refers to. A sweep deletes such blobs once
//! they are older than a grace period, which covers uploads still in flight.

use std::collections::HashSet;

use crate::db::Db;
use crate::storage::BlobStore;

/// What a sweep saw and did.
#[derive(Debug, Default, Clone, serde::Serialize)]
pub struct GcReport {
    pub blobs: usize,
    pub referenced: usize,
    pub deleted: usize,
    /// Unreferenced but younger than the grace period.
    pub kept_young: usize,
}

/// Blob hashes referenced by assets, job outputs and unfinished jobs' inputs.
pub async fn referenced(db: &Db) -> Result<HashSet<String>, sqlx::Error> {
    let mut refs: HashSet<String> =
        sqlx::query_scalar("SELECT sha256 FROM assets UNION SELECT sha256 FROM job_outputs")
            .fetch_all(db)
            .await?
            .into_iter()
            .collect();
    let inputs: Vec<String> =
        sqlx::query_scalar("SELECT inputs FROM jobs WHERE status IN ('queued', 'running')")
            .fetch_all(db)
            .await?;
    for doc in inputs {
        if let Ok(serde_json::Value::Object(m)) = serde_json::from_str(&doc) {
            for v in m.values() {
                if let Some(sha) = v.get("sha256").and_then(|s| s.as_str()) {
                    refs.insert(sha.to_string());
                }
            }
        }
    }
    Ok(refs)
}

/// Delete unreferenced blobs older than `grace_secs`.
pub async fn sweep(db: &Db, blobs: &BlobStore, grace_secs: u64) -> std::io::Result<GcReport> {
    let stored = blobs.list().await?;
    let refs = referenced(db).await.map_err(std::io::Error::other)?;
    let mut report = GcReport {
        blobs: stored.len(),
        ..GcReport::default()
    };
    for (sha, age) in stored {
        if refs.contains(&sha) {
            report.referenced += 1;
        } else if age < grace_secs {
            report.kept_young += 1;
        } else {
            blobs.remove_everywhere(&sha).await?;
            report.deleted += 1;
        }
    }
    Ok(report)
}
