//! Request extractors whose rejections use the problem+json format.

use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::{header, request::Parts, Method};
use serde::de::DeserializeOwned;

use crate::error::ApiError;
use crate::state::AppState;

/// Like `axum::Json`, but a bad body is a problem naming the offending field.
pub struct ApiJson<T>(pub T);

impl<T: DeserializeOwned> FromRequest<AppState> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, Self::Rejection> {
        let ct = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("");
        let essence = ct
            .split(';')
            .next()
            .unwrap_or("")
            .trim()
            .to_ascii_lowercase();
        if essence != "application/json" && !essence.ends_with("+json") {
            return Err(ApiError::UnsupportedMediaType(format!(
                "expected Content-Type application/json, got `{ct}`"
            )));
        }
        let bytes = axum::body::Bytes::from_request(req, state)
            .await
            .map_err(|e| {
                if e.status() == axum::http::StatusCode::PAYLOAD_TOO_LARGE {
                    ApiError::PayloadTooLarge {
                        limit: state.settings.max_json_bytes as u64,
                    }
                } else {
                    ApiError::BadRequest(format!("could not read the body: {e}"))
                }
            })?;
        if bytes.len() > state.settings.max_json_bytes {
            return Err(ApiError::PayloadTooLarge {
                limit: state.settings.max_json_bytes as u64,
            });
        }
        Ok(ApiJson(crate::json_path::parse_json(&bytes, "")?))
    }
}

pub use crate::db::keys::Tenant;

impl FromRequestParts<AppState> for Tenant {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        let Some(value) = parts.headers.get(header::AUTHORIZATION) else {
            return signed(parts, state).await;
        };
        let value = value.to_str().map_err(|_| ApiError::Unauthorized)?;
        let key = value
            .strip_prefix("Bearer ")
            .or_else(|| value.strip_prefix("bearer "))
            .ok_or(ApiError::Unauthorized)?
            .trim();
        crate::db::keys::authenticate(&state.db, key)
            .await?
            .ok_or(ApiError::Unauthorized)
    }
}

/// The tenant of a signed URL (`?kid=&exp=&sig=`, see [`crate::signed_url`]):
/// only for `GET`/`HEAD` of a signable path, only before it expires, only
/// while its key is not revoked.
async fn signed(parts: &Parts, state: &AppState) -> Result<Tenant, ApiError> {
    use crate::signed_url as su;
    let sig = su::from_query(parts.uri.query())
        .map_err(|why| refused(why, parts))?
        .ok_or(ApiError::Unauthorized)?;
    if !matches!(parts.method, Method::GET | Method::HEAD) {
        return Err(refused(su::Refused::NotSignable, parts));
    }
    let (tenant, hash) = crate::db::keys::signing_key(&state.db, &sig.kid)
        .await?
        .ok_or_else(|| refused(su::Refused::BadSignature, parts))?;
    su::verify(&sig, &hash, parts.uri.path(), su::now_secs()).map_err(|why| refused(why, parts))?;
    Ok(tenant)
}

fn refused(why: crate::signed_url::Refused, parts: &Parts) -> ApiError {
    tracing::info!(path = %parts.uri.path(), ?why, "signed URL refused");
    ApiError::Unauthorized
}

/// `axum::extract::Query` with problem+json rejections.
pub struct ApiQuery<T>(pub T);

impl<T: DeserializeOwned + Send> FromRequestParts<AppState> for ApiQuery<T> {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        axum::extract::Query::<T>::from_request_parts(parts, state)
            .await
            .map(|q| ApiQuery(q.0))
            .map_err(|e| ApiError::Validation {
                detail: format!("invalid query string: {}", e.body_text()),
                field: None,
            })
    }
}

/// `axum::extract::Path` with problem+json rejections.
pub struct ApiPath<T>(pub T);

impl<T: DeserializeOwned + Send> FromRequestParts<AppState> for ApiPath<T> {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        axum::extract::Path::<T>::from_request_parts(parts, state)
            .await
            .map(|p| ApiPath(p.0))
            .map_err(|e| ApiError::Validation {
                detail: format!("invalid path: {}", e.body_text()),
                field: None,
            })
    }
}
