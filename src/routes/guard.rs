//! Request hygiene in front of every route: size limits on the URI and the
//! headers (hyper's own limits are far larger and answer without a problem
//! body), security headers on every response, and CORS (off unless origins
//! are configured).

use std::time::Duration;

use axum::extract::{Request, State};
use axum::http::{header, HeaderName, HeaderValue, Method};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use tower_http::cors::{AllowOrigin, CorsLayer};

use crate::config::Settings;
use crate::error::ApiError;
use crate::state::AppState;

/// 414 / 431 problems for oversized requests, before any handler runs.
pub async fn limits(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let s = &state.settings;
    let uri_len = req.uri().to_string().len();
    if uri_len > s.max_uri_bytes {
        return ApiError::UriTooLong {
            limit: s.max_uri_bytes,
        }
        .into_response();
    }
    let header_bytes: usize = req
        .headers()
        .iter()
        .map(|(k, v)| k.as_str().len() + v.len() + 4)
        .sum();
    if header_bytes > s.max_header_bytes {
        return ApiError::HeadersTooLarge {
            limit: s.max_header_bytes,
        }
        .into_response();
    }
    let mut resp = next.run(req).await;
    let h = resp.headers_mut();
    h.insert(
        "x-content-type-options",
        HeaderValue::from_static("nosniff"),
    );
    h.entry("referrer-policy")
        .or_insert(HeaderValue::from_static("no-referrer"));
    h.entry("x-frame-options")
        .or_insert(HeaderValue::from_static("DENY"));
    resp
}

/// The CORS layer for the configured origins, or `None` (CORS off).
pub fn cors(settings: &Settings) -> Option<CorsLayer> {
    if settings.cors_origins.is_empty() {
        return None;
    }
    let origin = if settings.cors_origins.iter().any(|o| o == "*") {
        AllowOrigin::any()
    } else {
        AllowOrigin::list(
            settings
                .cors_origins
                .iter()
                .filter_map(|o| HeaderValue::from_str(o).ok()),
        )
    };
    let names = |list: &[&'static str]| {
        list.iter()
            .map(|n| HeaderName::from_static(n))
            .collect::<Vec<_>>()
    };
    Some(
        CorsLayer::new()
            .allow_origin(origin)
            .allow_methods([
                Method::GET,
                Method::POST,
                Method::PATCH,
                Method::DELETE,
                Method::HEAD,
                Method::OPTIONS,
            ])
            .allow_headers(names(&[
                "authorization",
                "content-type",
                "idempotency-key",
                "prefer",
                "range",
                "if-none-match",
                "tus-resumable",
                "upload-length",
                "upload-offset",
                "upload-metadata",
                "x-request-id",
            ]))
            .expose_headers({
                let mut v = names(&[
                    "etag",
                    "location",
                    "retry-after",
                    "tus-resumable",
                    "upload-offset",
                    "upload-length",
                    "content-range",
                    "x-request-id",
                ]);
                v.push(header::CONTENT_LENGTH);
                v
            })
            .max_age(Duration::from_secs(600)),
    )
}
