//! `/v1/assets`: upload (streamed to disk), inspect, fetch frames, delete.

use axum::body::Body;
use axum::extract::State;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use futures_util::StreamExt;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use tokio::io::AsyncWriteExt;
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::{router::OpenApiRouter, routes};

use crate::db::assets::{self, Asset};
use crate::error::{ApiError, ApiResult, Problem};
use crate::extract::{ApiPath, ApiQuery, Tenant};
use crate::media;
use crate::state::AppState;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(create_asset, list_assets))
        .routes(routes!(get_asset, delete_asset))
        .routes(routes!(get_asset_frame))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct CreateAssetQuery {
    /// Original file name, kept for display.
    pub filename: Option<String>,
    /// When the tenant already has an asset with the same bytes (sha256) and
    /// media type, return that one (200) instead of storing a duplicate.
    pub reuse: Option<bool>,
}

/// A file's raw bytes: the schema of binary request and response bodies
/// (`type: string, format: binary`, which client generators map to a file or
/// blob; a `Vec<u8>` would be documented as an array of integers).
#[derive(ToSchema)]
#[schema(value_type = String, format = Binary)]
#[allow(dead_code)] // only documents a body; the handlers stream `Body`
pub struct FileBytes(Vec<u8>);

/// Response header naming the tenant's existing asset with the same bytes.
pub const DUPLICATE_OF: &str = "vsynth-duplicate-of";

/// Upload a file as the request body. The body is streamed to disk (never held
/// in memory), hashed, and probed: videos (MP4/MOV/MKV/WebM/AVI via ffmpeg, Y4M),
/// ZIP/TAR of numbered PNG/JPEG frames, single PNG/JPEG images; JSON and text
/// documents (annotations, motion capture) are stored as documents.
///
/// De-duplication: when the tenant already has an asset with the same sha256
/// and media type, the `Vsynth-Duplicate-Of` header names it; with
/// `?reuse=true` that asset is returned (200) and nothing new is stored.
#[utoipa::path(post, path = "/v1/assets", tag = "assets", params(CreateAssetQuery),
    request_body(content = FileBytes, description = "The file", content_type = "application/octet-stream"),
    responses(
        (status = 201, body = Asset, description = "Stored",
            headers(("Vsynth-Duplicate-Of" = String, description = "An existing asset of the tenant with the same bytes"))),
        (status = 200, body = Asset, description = "With `reuse=true`: the existing asset with the same bytes",
            headers(("Vsynth-Duplicate-Of" = String, description = "Its id"))),
        (status = 413, body = Problem, content_type = "application/problem+json"),
        (status = 415, body = Problem, content_type = "application/problem+json"),
        (status = 422, body = Problem, content_type = "application/problem+json", description = "Corrupt, truncated or empty media")
    ), security(("bearer" = [])))]
async fn create_asset(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiQuery(q): ApiQuery<CreateAssetQuery>,
    headers: HeaderMap,
    body: Body,
) -> ApiResult<Response> {
    let ct = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    let (class, media_type) = media::classify(ct)?;
    state
        .upload_rate
        .take(&tenant.tenant_id, state.settings.tenant_uploads_per_minute)?;
    let limit = state.settings.max_upload_bytes;
    let declared = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if let Some(len) = declared {
        if len > limit {
            drain_small_excess(body, len.saturating_sub(limit)).await;
            return Err(ApiError::PayloadTooLarge { limit });
        }
    }
    let headroom = crate::quota::storage_headroom(&state, &tenant.tenant_id, declared).await?;
    let tmp = state.blobs.temp_path("upload");
    let sha = match stream_to_file(body, &tmp, limit.min(headroom)).await {
        Ok((sha, _)) => sha,
        Err(e) => {
            let _ = tokio::fs::remove_file(&tmp).await;
            // A chunked body that outgrew the quota rather than the size limit.
            if matches!(e, ApiError::PayloadTooLarge { .. }) && headroom < limit {
                let quota = state.settings.tenant_max_storage_bytes;
                return Err(crate::quota::quota_exceeded(quota, quota - headroom));
            }
            return Err(e);
        }
    };
    let existing = assets::find_by_content(&state.db, &tenant.tenant_id, &sha, &media_type).await?;
    if let (Some(row), Some(true)) = (&existing, q.reuse) {
        let _ = tokio::fs::remove_file(&tmp).await;
        let mut resp = (StatusCode::OK, Json(row.view())).into_response();
        if let Ok(v) = HeaderValue::from_str(&row.id) {
            resp.headers_mut().insert(DUPLICATE_OF, v);
        }
        return Ok(resp);
    }
    let filename = q.filename.as_deref().map(sanitize_filename);
    let row = media::ingest_asset(
        &state,
        &tenant.tenant_id,
        tmp,
        Some(sha),
        class,
        &media_type,
        filename.as_deref(),
    )
    .await?;
    let mut resp = (StatusCode::CREATED, Json(row.view())).into_response();
    if let Ok(v) = HeaderValue::from_str(&format!("/v1/assets/{}", row.id)) {
        resp.headers_mut().insert(header::LOCATION, v);
    }
    if let Some(Ok(v)) = existing.map(|e| HeaderValue::from_str(&e.id)) {
        resp.headers_mut().insert(DUPLICATE_OF, v);
    }
    Ok(resp)
}

fn sanitize_filename(name: &str) -> String {
    name.chars()
        .filter(|c| !c.is_control() && *c != '/' && *c != '\\' && *c != '"')
        .take(200)
        .collect()
}

/// Bodies at most this far over the limit are read and discarded before the
/// 413, so ordinary clients see the problem instead of a reset connection.
const DRAIN_LIMIT: u64 = 8 << 20;

async fn drain_small_excess(body: Body, excess: u64) {
    if excess > DRAIN_LIMIT {
        return;
    }
    let mut stream = body.into_data_stream();
    let mut seen = 0u64;
    while let Some(Ok(c)) = stream.next().await {
        seen += c.len() as u64;
        if seen > DRAIN_LIMIT {
            return;
        }
    }
}

/// Stream a request body into `path`, hashing as it goes; 413 past `limit`.
pub async fn stream_to_file(
    body: Body,
    path: &std::path::Path,
    limit: u64,
) -> ApiResult<(String, u64)> {
    let mut file = tokio::fs::File::create(path).await?;
    let mut hasher = Sha256::new();
    let mut total = 0u64;
    let mut stream = body.into_data_stream();
    while let Some(chunk) = stream.next().await {
        let chunk =
            chunk.map_err(|e| ApiError::BadRequest(format!("the upload was interrupted: {e}")))?;
        total += chunk.len() as u64;
        if total > limit {
            let rest = Body::from_stream(stream);
            drain_small_excess(rest, 0).await;
            return Err(ApiError::PayloadTooLarge { limit });
        }
        hasher.update(&chunk);
        file.write_all(&chunk).await?;
    }
    file.flush().await?;
    file.sync_all().await?;
    Ok((hex::encode(hasher.finalize()), total))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListQuery {
    /// Opaque cursor from a previous page's `next_cursor`.
    pub cursor: Option<String>,
    /// Page size, 1..=200 (default 50).
    pub limit: Option<i64>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct AssetPage {
    pub assets: Vec<Asset>,
    pub next_cursor: Option<String>,
}

/// List the caller's assets, newest first.
#[utoipa::path(get, path = "/v1/assets", tag = "assets", params(ListQuery),
    responses((status = 200, body = AssetPage)), security(("bearer" = [])))]
async fn list_assets(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiQuery(q): ApiQuery<ListQuery>,
) -> ApiResult<Json<AssetPage>> {
    let limit = page_limit(q.limit)?;
    let rows = assets::list(&state.db, &tenant.tenant_id, q.cursor.as_deref(), limit).await?;
    let next_cursor = (rows.len() as i64 == limit)
        .then(|| rows.last().map(|r| r.id.clone()))
        .flatten();
    Ok(Json(AssetPage {
        assets: rows.iter().map(|r| r.view()).collect(),
        next_cursor,
    }))
}

pub fn page_limit(limit: Option<i64>) -> ApiResult<i64> {
    match limit {
        None => Ok(50),
        Some(l) if (1..=200).contains(&l) => Ok(l),
        Some(l) => Err(ApiError::validation(
            "limit",
            format!("limit must be in 1..=200, got {l}"),
        )),
    }
}

async fn load(state: &AppState, tenant: &Tenant, id: &str) -> ApiResult<assets::AssetRow> {
    assets::get(&state.db, &tenant.tenant_id, id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("asset {id}")))
}

/// An asset's metadata.
#[utoipa::path(get, path = "/v1/assets/{id}", tag = "assets", params(("id" = String, Path)),
    responses((status = 200, body = Asset), (status = 404, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn get_asset(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath(id): ApiPath<String>,
) -> ApiResult<Json<Asset>> {
    Ok(Json(load(&state, &tenant, &id).await?.view()))
}

/// Delete an asset. Its bytes are removed once nothing else (another asset, a
/// job output, an unfinished job) refers to them.
#[utoipa::path(delete, path = "/v1/assets/{id}", tag = "assets", params(("id" = String, Path)),
    responses((status = 204, description = "Deleted"), (status = 404, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn delete_asset(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath(id): ApiPath<String>,
) -> ApiResult<StatusCode> {
    let row = load(&state, &tenant, &id).await?;
    if let Some(sha) = assets::delete(&state.db, &row).await? {
        state.sources.forget(&sha);
        if let Err(e) = state.blobs.remove_everywhere(&sha).await {
            // The row is gone; garbage collection retries the bytes later.
            tracing::warn!(error = %e, sha, "removing an unreferenced blob failed");
        }
    }
    Ok(StatusCode::NO_CONTENT)
}

/// Frame `n` (0-based) of a video asset as PNG.
#[utoipa::path(get, path = "/v1/assets/{id}/frames/{n}", tag = "assets",
    params(("id" = String, Path), ("n" = u64, Path, description = "0-based frame index")),
    responses((status = 200, body = FileBytes, content_type = "image/png", description = "The frame"),
        (status = 404, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn get_asset_frame(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath((id, n)): ApiPath<(String, u64)>,
) -> ApiResult<Response> {
    let row = load(&state, &tenant, &id).await?;
    if row.kind != "video" {
        return Err(ApiError::NotFound(format!(
            "frames of asset {id} (it is a document)"
        )));
    }
    let png = media::frame_png(&state, &row.sha256, n).await?;
    png_response(png, &format!("\"{}.{n}\"", row.sha256))
}

pub fn png_response(png: Vec<u8>, etag: &str) -> ApiResult<Response> {
    let mut resp = ([(header::CONTENT_TYPE, "image/png")], png).into_response();
    resp.headers_mut().insert(
        header::ETAG,
        HeaderValue::from_str(etag).map_err(ApiError::internal)?,
    );
    resp.headers_mut().insert(
        header::CACHE_CONTROL,
        HeaderValue::from_static("private, max-age=31536000, immutable"),
    );
    Ok(resp)
}
