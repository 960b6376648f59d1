//! Resumable uploads (tus 1.0): the offset is stored after every PATCH so an
//! interrupted upload resumes where the server last persisted bytes.

use super::{now_ms, Db};

#[derive(Debug, Clone, sqlx::FromRow)]
pub struct UploadRow {
    pub id: String,
    pub tenant_id: String,
    pub length: i64,
    pub upload_offset: i64,
    pub media_type: Option<String>,
    pub filename: Option<String>,
    pub metadata: Option<String>,
    pub asset_id: Option<String>,
    pub created_at: i64,
    pub updated_at: i64,
}

pub async fn create(
    db: &Db,
    tenant_id: &str,
    length: i64,
    media_type: Option<&str>,
    filename: Option<&str>,
    metadata: Option<&str>,
) -> Result<UploadRow, sqlx::Error> {
    let id = uuid::Uuid::now_v7().simple().to_string();
    let now = now_ms();
    sqlx::query_as(
        "INSERT INTO uploads (id, tenant_id, length, media_type, filename, metadata, created_at, updated_at)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8) RETURNING *",
    )
    .bind(&id)
    .bind(tenant_id)
    .bind(length)
    .bind(media_type)
    .bind(filename)
    .bind(metadata)
    .bind(now)
    .bind(now)
    .fetch_one(db)
    .await
}

pub async fn get(db: &Db, tenant_id: &str, id: &str) -> Result<Option<UploadRow>, sqlx::Error> {
    sqlx::query_as("SELECT * FROM uploads WHERE id = $1 AND tenant_id = $2")
        .bind(id)
        .bind(tenant_id)
        .fetch_optional(db)
        .await
}

/// Advance the offset only from the value the client based its PATCH on.
pub async fn advance(db: &Db, id: &str, from: i64, to: i64) -> Result<bool, sqlx::Error> {
    let r = sqlx::query(
        "UPDATE uploads SET upload_offset = $1, updated_at = $2 WHERE id = $3 AND upload_offset = $4",
    )
    .bind(to)
    .bind(now_ms())
    .bind(id)
    .bind(from)
    .execute(db)
    .await?;
    Ok(r.rows_affected() > 0)
}

pub async fn set_asset(db: &Db, id: &str, asset_id: &str) -> Result<(), sqlx::Error> {
    sqlx::query("UPDATE uploads SET asset_id = $1, updated_at = $2 WHERE id = $3")
        .bind(asset_id)
        .bind(now_ms())
        .bind(id)
        .execute(db)
        .await?;
    Ok(())
}

pub async fn delete(db: &Db, id: &str) -> Result<(), sqlx::Error> {
    sqlx::query("DELETE FROM uploads WHERE id = $1")
        .bind(id)
        .execute(db)
        .await?;
    Ok(())
}
