//! Assets: uploaded files owned by a tenant, pointing at content-addressed blobs.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use vsynth_core::video::VideoInfo;

use super::{now_ms, rfc3339, Db};

#[derive(Debug, Clone, sqlx::FromRow)]
pub struct AssetRow {
    pub id: String,
    pub tenant_id: String,
    pub sha256: String,
    pub bytes: i64,
    pub media_type: String,
    pub filename: Option<String>,
    pub kind: String,
    pub video: Option<String>,
    pub created_at: i64,
}

/// Probed video metadata.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct VideoMeta {
    pub width: u32,
    pub height: u32,
    pub frame_count: u64,
    pub fps: f64,
    pub container: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub codec: Option<String>,
    /// What the decode pass found wrong but not fatal, e.g. a damaged part
    /// of the stream whose pictures did not decode (the pipelines skip them).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

impl From<VideoInfo> for VideoMeta {
    fn from(info: VideoInfo) -> Self {
        StoredVideo {
            info,
            warnings: Vec::new(),
        }
        .into()
    }
}

/// The `video` column: the probed metadata and the decode pass's warnings.
#[derive(Serialize, Deserialize)]
struct StoredVideo {
    #[serde(flatten)]
    info: VideoInfo,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    warnings: Vec<String>,
}

impl From<StoredVideo> for VideoMeta {
    fn from(StoredVideo { info: v, warnings }: StoredVideo) -> Self {
        Self {
            width: v.width,
            height: v.height,
            frame_count: v.frame_count,
            fps: v.fps,
            container: v.container,
            codec: v.codec,
            warnings,
        }
    }
}

/// An asset as the API shows it.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Asset {
    pub id: String,
    pub sha256: String,
    pub bytes: i64,
    pub media_type: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub filename: Option<String>,
    /// `video` (any frame source, including single images) or `document` (JSON, motion capture, ...).
    pub kind: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub video: Option<VideoMeta>,
    pub created_at: String,
}

impl AssetRow {
    pub fn video_info(&self) -> Option<VideoInfo> {
        self.stored_video().map(|v| v.info)
    }

    fn stored_video(&self) -> Option<StoredVideo> {
        self.video
            .as_deref()
            .and_then(|v| serde_json::from_str(v).ok())
    }

    pub fn view(&self) -> Asset {
        Asset {
            id: self.id.clone(),
            sha256: self.sha256.clone(),
            bytes: self.bytes,
            media_type: self.media_type.clone(),
            filename: self.filename.clone(),
            kind: self.kind.clone(),
            video: self.stored_video().map(VideoMeta::from),
            created_at: rfc3339(self.created_at),
        }
    }
}

pub struct NewAsset<'a> {
    pub tenant_id: &'a str,
    pub sha256: &'a str,
    pub bytes: u64,
    pub media_type: &'a str,
    pub filename: Option<&'a str>,
    pub kind: &'a str,
    pub video: Option<&'a VideoInfo>,
    /// The decode pass's warnings (stored with the metadata).
    pub warnings: &'a [String],
}

pub async fn insert(db: &Db, a: NewAsset<'_>) -> Result<AssetRow, sqlx::Error> {
    let row = AssetRow {
        id: uuid::Uuid::now_v7().to_string(),
        tenant_id: a.tenant_id.into(),
        sha256: a.sha256.into(),
        bytes: a.bytes as i64,
        media_type: a.media_type.into(),
        filename: a.filename.map(Into::into),
        kind: a.kind.into(),
        video: a.video.and_then(|v| {
            serde_json::to_string(&StoredVideo {
                info: v.clone(),
                warnings: a.warnings.to_vec(),
            })
            .ok()
        }),
        created_at: now_ms(),
    };
    sqlx::query(
        "INSERT INTO assets (id, tenant_id, sha256, bytes, media_type, filename, kind, video, created_at)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9)",
    )
    .bind(&row.id)
    .bind(&row.tenant_id)
    .bind(&row.sha256)
    .bind(row.bytes)
    .bind(&row.media_type)
    .bind(&row.filename)
    .bind(&row.kind)
    .bind(&row.video)
    .bind(row.created_at)
    .execute(db)
    .await?;
    Ok(row)
}

/// The tenant's asset, or None (also for another tenant's asset).
pub async fn get(db: &Db, tenant_id: &str, id: &str) -> Result<Option<AssetRow>, sqlx::Error> {
    sqlx::query_as("SELECT * FROM assets WHERE id = $1 AND tenant_id = $2")
        .bind(id)
        .bind(tenant_id)
        .fetch_optional(db)
        .await
}

/// The tenant's oldest asset with these bytes and this media type (upload de-duplication).
pub async fn find_by_content(
    db: &Db,
    tenant_id: &str,
    sha256: &str,
    media_type: &str,
) -> Result<Option<AssetRow>, sqlx::Error> {
    sqlx::query_as(
        "SELECT * FROM assets WHERE tenant_id = $1 AND sha256 = $2 AND media_type = $3 ORDER BY id LIMIT 1",
    )
    .bind(tenant_id)
    .bind(sha256)
    .bind(media_type)
    .fetch_optional(db)
    .await
}

pub async fn list(
    db: &Db,
    tenant_id: &str,
    cursor: Option<&str>,
    limit: i64,
) -> Result<Vec<AssetRow>, sqlx::Error> {
    sqlx::query_as(
        "SELECT * FROM assets WHERE tenant_id = $1 AND (CAST($2 AS TEXT) IS NULL OR id < $3) ORDER BY id DESC LIMIT $4",
    )
    .bind(tenant_id)
    .bind(cursor)
    .bind(cursor)
    .bind(limit)
    .fetch_all(db)
    .await
}

/// Delete the row; returns the blob hash when no asset or output references it any more.
pub async fn delete(db: &Db, row: &AssetRow) -> Result<Option<String>, sqlx::Error> {
    let mut tx = db.begin().await?;
    sqlx::query("DELETE FROM assets WHERE id = $1")
        .bind(&row.id)
        .execute(&mut *tx)
        .await?;
    let refs: i64 = sqlx::query_scalar(
        // Unfinished jobs keep their inputs' blobs alive: their inputs name the hash.
        "SELECT (SELECT COUNT(*) FROM assets WHERE sha256 = $1)
              + (SELECT COUNT(*) FROM job_outputs WHERE sha256 = $1)
              + (SELECT COUNT(*) FROM jobs WHERE status IN ('queued', 'running') AND inputs LIKE '%' || $1 || '%')",
    )
    .bind(&row.sha256)
    .fetch_one(&mut *tx)
    .await?;
    tx.commit().await?;
    Ok((refs == 0).then(|| row.sha256.clone()))
}
