//! `/v1/drafts/{key}`: unfinished studio work (vehicle annotations, joints,
//! scenario timelines, camera keyframes) saved per tenant as small JSON
//! documents, so a reload or another machine finds it again.

use axum::extract::State;
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;
use utoipa_axum::{router::OpenApiRouter, routes};

use crate::db::{drafts, rfc3339};
use crate::error::{ApiError, ApiResult, Problem};
use crate::extract::{ApiJson, ApiPath, Tenant};
use crate::state::AppState;

/// Largest draft document, in bytes of its JSON text.
pub const MAX_DRAFT_BYTES: usize = 1 << 20;
/// Most drafts one tenant may keep.
pub const MAX_DRAFTS: i64 = 1000;
/// Longest key.
const MAX_KEY_LEN: usize = 128;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_drafts))
        .routes(routes!(put_draft, get_draft, delete_draft))
}

/// A stored draft (without its document).
#[derive(Debug, Serialize, ToSchema)]
pub struct DraftInfo {
    pub key: String,
    /// Size of the stored JSON text.
    pub bytes: i64,
    pub updated_at: String,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct DraftList {
    pub drafts: Vec<DraftInfo>,
}

/// Keys are 1–128 characters of `A–Z a–z 0–9 . _ : -`, e.g. `traffic:<asset id>`.
fn check_key(key: &str) -> ApiResult<()> {
    let ok = !key.is_empty()
        && key.len() <= MAX_KEY_LEN
        && key
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | ':' | '-'));
    if ok {
        Ok(())
    } else {
        Err(ApiError::validation(
            "key",
            format!("a draft key is 1–{MAX_KEY_LEN} characters of A–Z a–z 0–9 . _ : -"),
        ))
    }
}

/// List the caller's drafts (keys and sizes), in key order.
#[utoipa::path(get, path = "/v1/drafts", tag = "drafts",
    responses((status = 200, body = DraftList)),
    security(("bearer" = [])))]
async fn list_drafts(State(state): State<AppState>, tenant: Tenant) -> ApiResult<Json<DraftList>> {
    let rows = drafts::list(&state.db, &tenant.tenant_id, MAX_DRAFTS).await?;
    Ok(Json(DraftList {
        drafts: rows
            .into_iter()
            .map(|r| DraftInfo {
                key: r.draft_key,
                bytes: r.bytes,
                updated_at: rfc3339(r.updated_at),
            })
            .collect(),
    }))
}

/// Save (create or replace) a draft: any JSON document up to 1 MiB.
#[utoipa::path(put, path = "/v1/drafts/{key}", tag = "drafts", params(("key" = String, Path, description = "1–128 of A–Z a–z 0–9 . _ : -")),
    request_body(content = serde_json::Value, description = "Any JSON document", content_type = "application/json"),
    responses((status = 201, body = DraftInfo, description = "Created"), (status = 200, body = DraftInfo, description = "Replaced"),
        (status = 413, body = Problem, content_type = "application/problem+json", description = "Larger than 1 MiB"),
        (status = 415, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn put_draft(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath(key): ApiPath<String>,
    ApiJson(doc): ApiJson<Value>,
) -> ApiResult<Response> {
    check_key(&key)?;
    let text = serde_json::to_string(&doc).map_err(ApiError::internal)?;
    if text.len() > MAX_DRAFT_BYTES {
        return Err(ApiError::PayloadTooLarge {
            limit: MAX_DRAFT_BYTES as u64,
        });
    }
    if drafts::get(&state.db, &tenant.tenant_id, &key)
        .await?
        .is_none()
        && drafts::count(&state.db, &tenant.tenant_id).await? >= MAX_DRAFTS
    {
        return Err(ApiError::TooManyRequests(format!(
            "this tenant already keeps {MAX_DRAFTS} drafts, its limit; delete some first"
        )));
    }
    let (row, created) = drafts::put(&state.db, &tenant.tenant_id, &key, &text).await?;
    let code = if created {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    Ok((
        code,
        Json(DraftInfo {
            key: row.draft_key,
            bytes: row.bytes,
            updated_at: rfc3339(row.updated_at),
        }),
    )
        .into_response())
}

/// The draft document as it was saved. The `Vsynth-Updated-At` header tells when.
#[utoipa::path(get, path = "/v1/drafts/{key}", tag = "drafts", params(("key" = String, Path)),
    responses((status = 200, body = serde_json::Value, description = "The saved JSON document; header Vsynth-Updated-At tells when"),
        (status = 404, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn get_draft(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath(key): ApiPath<String>,
) -> ApiResult<Response> {
    check_key(&key)?;
    let row = drafts::get(&state.db, &tenant.tenant_id, &key)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("draft `{key}`")))?;
    let mut resp = ([(header::CONTENT_TYPE, "application/json")], row.body).into_response();
    if let Ok(v) = HeaderValue::from_str(&rfc3339(row.updated_at)) {
        resp.headers_mut().insert("vsynth-updated-at", v);
    }
    resp.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    Ok(resp)
}

/// Delete a draft.
#[utoipa::path(delete, path = "/v1/drafts/{key}", tag = "drafts", params(("key" = String, Path)),
    responses((status = 204, description = "Deleted"), (status = 404, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn delete_draft(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath(key): ApiPath<String>,
) -> ApiResult<StatusCode> {
    check_key(&key)?;
    if drafts::delete(&state.db, &tenant.tenant_id, &key).await? {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::NotFound(format!("draft `{key}`")))
    }
}
