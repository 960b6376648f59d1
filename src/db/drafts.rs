//! Drafts: a tenant's unfinished studio work as small JSON documents by key.

use super::{now_ms, Db};

#[derive(Debug, Clone, sqlx::FromRow)]
pub struct DraftRow {
    pub draft_key: String,
    pub body: String,
    pub bytes: i64,
    pub updated_at: i64,
}

/// Keys and sizes (no bodies) of a tenant's drafts.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct DraftMeta {
    pub draft_key: String,
    pub bytes: i64,
    pub updated_at: i64,
}

/// Insert or replace; returns (the stored row, whether it is new).
pub async fn put(
    db: &Db,
    tenant_id: &str,
    key: &str,
    body: &str,
) -> Result<(DraftRow, bool), sqlx::Error> {
    let existed: i64 =
        sqlx::query_scalar("SELECT COUNT(*) FROM drafts WHERE tenant_id = $1 AND draft_key = $2")
            .bind(tenant_id)
            .bind(key)
            .fetch_one(db)
            .await?;
    let row = DraftRow {
        draft_key: key.into(),
        body: body.into(),
        bytes: body.len() as i64,
        updated_at: now_ms(),
    };
    sqlx::query(
        "INSERT INTO drafts (tenant_id, draft_key, body, bytes, updated_at) VALUES ($1, $2, $3, $4, $5)
         ON CONFLICT (tenant_id, draft_key) DO UPDATE SET body = excluded.body, bytes = excluded.bytes,
           updated_at = excluded.updated_at",
    )
    .bind(tenant_id)
    .bind(&row.draft_key)
    .bind(&row.body)
    .bind(row.bytes)
    .bind(row.updated_at)
    .execute(db)
    .await?;
    Ok((row, existed == 0))
}

pub async fn get(db: &Db, tenant_id: &str, key: &str) -> Result<Option<DraftRow>, sqlx::Error> {
    sqlx::query_as(
        "SELECT draft_key, body, bytes, updated_at FROM drafts WHERE tenant_id = $1 AND draft_key = $2",
    )
    .bind(tenant_id)
    .bind(key)
    .fetch_optional(db)
    .await
}

/// Whether a draft was deleted.
pub async fn delete(db: &Db, tenant_id: &str, key: &str) -> Result<bool, sqlx::Error> {
    let r = sqlx::query("DELETE FROM drafts WHERE tenant_id = $1 AND draft_key = $2")
        .bind(tenant_id)
        .bind(key)
        .execute(db)
        .await?;
    Ok(r.rows_affected() > 0)
}

/// The tenant's drafts (key order), and how many there are in all.
pub async fn list(db: &Db, tenant_id: &str, limit: i64) -> Result<Vec<DraftMeta>, sqlx::Error> {
    sqlx::query_as(
        "SELECT draft_key, bytes, updated_at FROM drafts WHERE tenant_id = $1 ORDER BY draft_key LIMIT $2",
    )
    .bind(tenant_id)
    .bind(limit)
    .fetch_all(db)
    .await
}

pub async fn count(db: &Db, tenant_id: &str) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar("SELECT COUNT(*) FROM drafts WHERE tenant_id = $1")
        .bind(tenant_id)
        .fetch_one(db)
        .await
}
