//! `/v1/uploads`: resumable uploads, tus 1.0 core protocol with the creation and
//! termination extensions. When the last byte arrives the upload becomes an
//! asset (probed like `POST /v1/assets`); its id is returned in `Vsynth-Asset-Id`.

use axum::body::Body;
use axum::extract::State;
use axum::http::{header, HeaderMap, HeaderName, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use base64::Engine;
use futures_util::StreamExt;
use serde::Serialize;
use tokio::io::AsyncWriteExt;
use utoipa::ToSchema;
use utoipa_axum::{router::OpenApiRouter, routes};

use crate::db::uploads::{self, UploadRow};
use crate::error::{ApiError, ApiResult, Problem};
use crate::extract::{ApiPath, Tenant};
use crate::media;
use crate::state::AppState;

const TUS_VERSION: &str = "1.0.0";

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(create_upload, upload_options))
        .routes(routes!(
            upload_head,
            upload_patch,
            upload_delete,
            upload_get
        ))
}

fn tus_headers(resp: &mut Response) {
    resp.headers_mut()
        .insert("tus-resumable", HeaderValue::from_static(TUS_VERSION));
    resp.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
}

fn header_str<'a>(h: &'a HeaderMap, name: &str) -> Option<&'a str> {
    h.get(name).and_then(|v| v.to_str().ok())
}

fn require_tus(h: &HeaderMap) -> ApiResult<()> {
    match header_str(h, "tus-resumable") {
        Some(TUS_VERSION) => Ok(()),
        Some(v) => Err(ApiError::PreconditionFailed(format!(
            "Tus-Resumable `{v}` is not supported; this server speaks {TUS_VERSION}"
        ))),
        None => Err(ApiError::PreconditionFailed(
            "the Tus-Resumable: 1.0.0 header is required".into(),
        )),
    }
}

/// Parse `Upload-Metadata: key base64value,key2 base64value2`.
pub fn parse_metadata(v: &str) -> ApiResult<Vec<(String, String)>> {
    let mut out = Vec::new();
    for pair in v.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let mut it = pair.splitn(2, ' ');
        let key = it.next().unwrap_or("").to_string();
        let value = match it.next() {
            Some(b64) => {
                let bytes = base64::engine::general_purpose::STANDARD
                    .decode(b64.trim())
                    .map_err(|_| {
                        ApiError::validation(
                            "Upload-Metadata",
                            format!("value of `{key}` is not base64"),
                        )
                    })?;
                String::from_utf8(bytes).map_err(|_| {
                    ApiError::validation(
                        "Upload-Metadata",
                        format!("value of `{key}` is not UTF-8"),
                    )
                })?
            }
            None => String::new(),
        };
        out.push((key, value));
    }
    Ok(out)
}

/// Capabilities of the tus endpoint.
#[utoipa::path(options, path = "/v1/uploads", tag = "uploads",
    responses((status = 204, description = "Tus-Version, Tus-Extension and Tus-Max-Size headers")))]
async fn upload_options(State(state): State<AppState>) -> Response {
    let mut resp = StatusCode::NO_CONTENT.into_response();
    tus_headers(&mut resp);
    let h = resp.headers_mut();
    h.insert("tus-version", HeaderValue::from_static(TUS_VERSION));
    h.insert(
        "tus-extension",
        HeaderValue::from_static("creation,termination"),
    );
    h.insert(
        "tus-max-size",
        HeaderValue::from(state.settings.max_upload_bytes),
    );
    resp
}

/// Create an upload (tus creation). Needs `Tus-Resumable: 1.0.0` and
/// `Upload-Length`; `Upload-Metadata` may carry `filename`, `filetype` (the
/// media type, default application/octet-stream) and `reuse` (`true`: when
/// the tenant already has these bytes as an asset of that type, the
/// completed upload names that asset in `Vsynth-Asset-Id` and
/// `Vsynth-Duplicate-Of` instead of storing a copy).
#[utoipa::path(post, path = "/v1/uploads", tag = "uploads",
    params(("Upload-Length" = u64, Header), ("Tus-Resumable" = String, Header), ("Upload-Metadata" = Option<String>, Header)),
    responses((status = 201, description = "Created; Location names the upload"),
        (status = 412, body = Problem, content_type = "application/problem+json"),
        (status = 413, body = Problem, content_type = "application/problem+json"),
        (status = 415, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn create_upload(
    State(state): State<AppState>,
    tenant: Tenant,
    headers: HeaderMap,
) -> ApiResult<Response> {
    require_tus(&headers)?;
    let length: i64 = header_str(&headers, "upload-length")
        .ok_or_else(|| {
            ApiError::validation(
                "Upload-Length",
                "the Upload-Length header is required (deferred length is not supported)",
            )
        })?
        .trim()
        .parse()
        .map_err(|_| {
            ApiError::validation(
                "Upload-Length",
                "Upload-Length must be a non-negative integer",
            )
        })?;
    if length < 0 {
        return Err(ApiError::validation(
            "Upload-Length",
            "Upload-Length must be a non-negative integer",
        ));
    }
    if length as u64 > state.settings.max_upload_bytes {
        return Err(ApiError::PayloadTooLarge {
            limit: state.settings.max_upload_bytes,
        });
    }
    crate::quota::storage_headroom(&state, &tenant.tenant_id, Some(length as u64)).await?;
    state
        .upload_rate
        .take(&tenant.tenant_id, state.settings.tenant_uploads_per_minute)?;
    let meta = parse_metadata(header_str(&headers, "upload-metadata").unwrap_or(""))?;
    let get = |k: &str| {
        meta.iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.clone())
    };
    let media_type = get("filetype")
        .or_else(|| get("content-type"))
        .unwrap_or_else(|| "application/octet-stream".into());
    media::classify(&media_type)?;
    let filename = get("filename");
    let row = uploads::create(
        &state.db,
        &tenant.tenant_id,
        length,
        Some(&media_type),
        filename.as_deref(),
        header_str(&headers, "upload-metadata"),
    )
    .await?;
    tokio::fs::File::create(state.blobs.upload_path(&row.id)).await?;
    let mut resp = StatusCode::CREATED.into_response();
    tus_headers(&mut resp);
    resp.headers_mut().insert(
        header::LOCATION,
        HeaderValue::from_str(&format!("/v1/uploads/{}", row.id)).map_err(ApiError::internal)?,
    );
    resp.headers_mut()
        .insert("upload-offset", HeaderValue::from(0));
    Ok(resp)
}

/// With `reuse true` in the upload's metadata (as `?reuse=true` on `POST
/// /v1/assets`): the tenant's existing asset with the same bytes and media
/// type, if any; the uploaded copy is then discarded.
async fn reused_asset(
    state: &AppState,
    tenant: &Tenant,
    row: &UploadRow,
    tmp: &std::path::Path,
    media_type: &str,
) -> ApiResult<Option<String>> {
    let meta = parse_metadata(row.metadata.as_deref().unwrap_or(""))?;
    if !meta.iter().any(|(k, v)| k == "reuse" && v == "true") {
        return Ok(None);
    }
    let path = tmp.to_path_buf();
    let (sha, _) = tokio::task::spawn_blocking(move || crate::storage::sha256_file(&path))
        .await
        .map_err(ApiError::internal)??;
    let existing =
        crate::db::assets::find_by_content(&state.db, &tenant.tenant_id, &sha, media_type).await?;
    if existing.is_some() {
        let _ = tokio::fs::remove_file(tmp).await;
    }
    Ok(existing.map(|a| a.id))
}

async fn load(state: &AppState, tenant: &Tenant, id: &str) -> ApiResult<UploadRow> {
    uploads::get(&state.db, &tenant.tenant_id, id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("upload {id}")))
}

fn offset_headers(resp: &mut Response, row: &UploadRow, offset: i64) {
    tus_headers(resp);
    let h = resp.headers_mut();
    h.insert("upload-offset", HeaderValue::from(offset));
    h.insert("upload-length", HeaderValue::from(row.length));
    if let Some(a) = row
        .asset_id
        .as_deref()
        .and_then(|a| HeaderValue::from_str(a).ok())
    {
        h.insert(HeaderName::from_static("vsynth-asset-id"), a);
    }
}

/// The stored offset of an upload (tus core): resume from `Upload-Offset`.
#[utoipa::path(head, path = "/v1/uploads/{id}", tag = "uploads", params(("id" = String, Path)),
    responses((status = 200, description = "Upload-Offset and Upload-Length headers"), (status = 404, description = "Unknown upload")),
    security(("bearer" = [])))]
async fn upload_head(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath(id): ApiPath<String>,
) -> ApiResult<Response> {
    let row = load(&state, &tenant, &id).await?;
    let mut resp = StatusCode::OK.into_response();
    offset_headers(&mut resp, &row, row.upload_offset);
    Ok(resp)
}

#[derive(Debug, Serialize, ToSchema)]
pub struct UploadStatus {
    pub id: String,
    pub length: i64,
    pub offset: i64,
    pub media_type: Option<String>,
    pub filename: Option<String>,
    /// Set once the upload completed and became an asset.
    pub asset_id: Option<String>,
}

/// An upload's state as JSON (beyond tus: handy for front-ends).
#[utoipa::path(get, path = "/v1/uploads/{id}", tag = "uploads", params(("id" = String, Path)),
    responses((status = 200, body = UploadStatus), (status = 404, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn upload_get(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath(id): ApiPath<String>,
) -> ApiResult<Json<UploadStatus>> {
    let r = load(&state, &tenant, &id).await?;
    Ok(Json(UploadStatus {
        id: r.id,
        length: r.length,
        offset: r.upload_offset,
        media_type: r.media_type,
        filename: r.filename,
        asset_id: r.asset_id,
    }))
}

/// Append bytes at `Upload-Offset` (tus core). Content-Type must be
/// `application/offset+octet-stream`. Bytes received before a disconnect are
/// kept, so the client resumes from the offset `HEAD` reports.
#[utoipa::path(patch, path = "/v1/uploads/{id}", tag = "uploads",
    params(("id" = String, Path), ("Upload-Offset" = u64, Header), ("Tus-Resumable" = String, Header)),
    request_body(content = crate::routes::assets::FileBytes, content_type = "application/offset+octet-stream"),
    responses((status = 204, description = "Appended; Upload-Offset is the new offset; Vsynth-Asset-Id once complete"),
        (status = 409, body = Problem, content_type = "application/problem+json", description = "Offset mismatch"),
        (status = 415, body = Problem, content_type = "application/problem+json"),
        (status = 422, body = Problem, content_type = "application/problem+json", description = "Completed upload is not readable media")),
    security(("bearer" = [])))]
async fn upload_patch(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath(id): ApiPath<String>,
    headers: HeaderMap,
    body: Body,
) -> ApiResult<Response> {
    require_tus(&headers)?;
    if header_str(&headers, "content-type").map(|c| c.split(';').next().unwrap_or("").trim())
        != Some("application/offset+octet-stream")
    {
        return Err(ApiError::UnsupportedMediaType(
            "PATCH bodies must have Content-Type application/offset+octet-stream".into(),
        ));
    }
    let row = load(&state, &tenant, &id).await?;
    let offset: i64 = header_str(&headers, "upload-offset")
        .and_then(|v| v.trim().parse().ok())
        .ok_or_else(|| {
            ApiError::validation("Upload-Offset", "the Upload-Offset header is required")
        })?;
    if offset != row.upload_offset {
        return Err(ApiError::Conflict(format!(
            "Upload-Offset {offset} does not match the stored offset {}",
            row.upload_offset
        )));
    }
    if row.asset_id.is_some() {
        return Err(ApiError::Conflict("the upload is already complete".into()));
    }
    // With shared storage each PATCH's bytes become one part object, so the
    // next PATCH may land on any API process; locally they append to one file.
    let shared = state.blobs.is_shared();
    let path = if shared {
        state.blobs.temp_path("tus-part")
    } else {
        state.blobs.upload_path(&id)
    };
    let mut file = if shared {
        tokio::fs::File::create(&path).await?
    } else {
        tokio::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .await?
    };
    // Never trust the file past the stored offset: a previous PATCH may have died mid-write.
    if !shared {
        file.set_len(offset as u64).await?;
    }
    let mut written = offset;
    let mut stream = body.into_data_stream();
    let mut interrupted = None;
    while let Some(chunk) = stream.next().await {
        match chunk {
            Ok(c) => {
                if written + c.len() as i64 > row.length {
                    interrupted = Some(ApiError::validation(
                        "body",
                        "the body goes past Upload-Length",
                    ));
                    break;
                }
                file.write_all(&c).await?;
                written += c.len() as i64;
            }
            Err(e) => {
                interrupted = Some(ApiError::BadRequest(format!(
                    "the upload was interrupted: {e}"
                )));
                break;
            }
        }
    }
    file.flush().await?;
    file.sync_data().await?;
    drop(file);
    if shared {
        let stored = if written > offset {
            state.blobs.put_upload_part(&id, offset, &path).await
        } else {
            Ok(())
        };
        let _ = tokio::fs::remove_file(&path).await;
        stored?;
    }
    if !uploads::advance(&state.db, &id, offset, written).await? {
        return Err(ApiError::Conflict(
            "a concurrent PATCH moved the offset".into(),
        ));
    }
    if let Some(e) = interrupted {
        return Err(e);
    }
    let mut row = row;
    if written == row.length {
        let class = media::classify(
            row.media_type
                .as_deref()
                .unwrap_or("application/octet-stream"),
        )?
        .0;
        let tmp = state.blobs.temp_path("tus");
        if shared {
            if let Err(e) = state.blobs.assemble_upload(&id, row.length, &tmp).await {
                let _ = tokio::fs::remove_file(&tmp).await;
                return Err(e.into());
            }
        } else {
            tokio::fs::rename(&path, &tmp).await?;
        }
        let media_type = row
            .media_type
            .clone()
            .unwrap_or_else(|| "application/octet-stream".into());
        if let Some(existing) = reused_asset(&state, &tenant, &row, &tmp, &media_type).await? {
            uploads::set_asset(&state.db, &id, &existing).await?;
            row.asset_id = Some(existing.clone());
            let mut resp = StatusCode::NO_CONTENT.into_response();
            offset_headers(&mut resp, &row, written);
            if let Ok(v) = HeaderValue::from_str(&existing) {
                resp.headers_mut().insert(super::assets::DUPLICATE_OF, v);
            }
            return Ok(resp);
        }
        match media::ingest_asset(
            &state,
            &tenant.tenant_id,
            tmp,
            None,
            class,
            &media_type,
            row.filename.as_deref(),
        )
        .await
        {
            Ok(asset) => {
                uploads::set_asset(&state.db, &id, &asset.id).await?;
                row.asset_id = Some(asset.id);
            }
            Err(e) => {
                // The bytes are not usable media; the upload is finished either way.
                uploads::delete(&state.db, &id).await?;
                return Err(e);
            }
        }
    }
    let mut resp = StatusCode::NO_CONTENT.into_response();
    offset_headers(&mut resp, &row, written);
    Ok(resp)
}

/// Abandon an upload (tus termination).
#[utoipa::path(delete, path = "/v1/uploads/{id}", tag = "uploads", params(("id" = String, Path)),
    responses((status = 204, description = "Terminated"), (status = 404, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn upload_delete(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath(id): ApiPath<String>,
) -> ApiResult<Response> {
    let _row = load(&state, &tenant, &id).await?;
    uploads::delete(&state.db, &id).await?;
    let _ = tokio::fs::remove_file(state.blobs.upload_path(&id)).await;
    if let Err(e) = state.blobs.remove_upload_parts(&id).await {
        tracing::warn!(error = %e, upload = %id, "removing upload parts failed");
    }
    let mut resp = StatusCode::NO_CONTENT.into_response();
    tus_headers(&mut resp);
    Ok(resp)
}
