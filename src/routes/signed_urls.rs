//! `/v1/signed-urls`: short-lived URLs for media reads that cannot send an
//! `Authorization` header (`<video src>`, `<img src>`, download links); the
//! scheme is in [`crate::signed_url`].

use axum::extract::State;
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::{router::OpenApiRouter, routes};

use crate::error::{ApiError, ApiResult, Problem};
use crate::extract::{ApiJson, Tenant};
use crate::signed_url::{self as su, DEFAULT_TTL_SECS, MAX_TTL_SECS};
use crate::state::AppState;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(create_signed_url))
}

/// What to sign.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SignRequest {
    /// A media read of this tenant: `/v1/jobs/{id}/outputs/{name}`, its
    /// `/frames/{n}`, `/v1/assets/{id}/frames/{n}` or
    /// `/v1/traffic/scenes/{id}/vehicles/{vid}/preview` (segments of
    /// `A–Z a–z 0–9 . _ ~ -`, no query).
    pub path: String,
    /// Lifetime in seconds, 1–43200 (default 3600).
    #[serde(default)]
    pub ttl_secs: Option<u64>,
}

/// A signed URL.
#[derive(Debug, Serialize, ToSchema)]
pub struct SignedUrl {
    /// The path with `kid`, `exp` and `sig` query parameters; other query
    /// parameters (e.g. `&format=mp4`) may be appended.
    pub url: String,
    /// Unix seconds after which the URL is refused (401).
    pub expires_at: u64,
}

/// Sign a media path: the URL reads it with `GET`/`HEAD` (ranges included)
/// without an `Authorization` header until it expires or the signing key is
/// revoked. It opens nothing else.
#[utoipa::path(post, path = "/v1/signed-urls", tag = "outputs",
    request_body = SignRequest,
    responses((status = 201, body = SignedUrl, description = "Signed"),
        (status = 415, body = Problem, content_type = "application/problem+json"),
        (status = 422, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn create_signed_url(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiJson(req): ApiJson<SignRequest>,
) -> ApiResult<(axum::http::StatusCode, Json<SignedUrl>)> {
    if !su::signable(&req.path) {
        return Err(ApiError::validation(
            "path",
            "only job outputs (and their frames), asset frames and vehicle previews can be signed, as a plain path without a query",
        ));
    }
    let ttl = req.ttl_secs.unwrap_or(DEFAULT_TTL_SECS);
    if !(1..=MAX_TTL_SECS).contains(&ttl) {
        return Err(ApiError::validation(
            "ttl_secs",
            format!("ttl_secs must be 1–{MAX_TTL_SECS}, got {ttl}"),
        ));
    }
    let (_, hash) = crate::db::keys::signing_key(&state.db, &tenant.key_id)
        .await?
        .ok_or(ApiError::Unauthorized)?;
    let exp = su::now_secs() + ttl;
    let sig = su::sign(&hash, &tenant.key_id, exp, &req.path);
    Ok((
        axum::http::StatusCode::CREATED,
        Json(SignedUrl {
            url: format!("{}?{}", req.path, su::query(&sig)),
            expires_at: exp,
        }),
    ))
}
