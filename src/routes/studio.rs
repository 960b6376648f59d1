//! The web studio: a dependency-free browser client of the public REST API,
//! embedded in the binary and served at `/` and `/studio/<file>`. Not part of
//! the OpenAPI document (it is a client, not an API).

use axum::extract::Path;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use sha2::{Digest, Sha256};

use crate::error::ApiError;
use crate::state::AppState;

/// One embedded file: name under `/studio/`, content type, bytes.
struct Asset {
    name: &'static str,
    content_type: &'static str,
    body: &'static str,
}

const JS: &str = "text/javascript; charset=utf-8";

/// Every file of `web/`.
const ASSETS: &[Asset] = &[
    Asset {
        name: "index.html",
        content_type: "text/html; charset=utf-8",
        body: include_str!("../../web/index.html"),
    },
    Asset {
        name: "studio.css",
        content_type: "text/css; charset=utf-8",
        body: include_str!("../../web/studio.css"),
    },
    Asset {
        name: "app.js",
        content_type: JS,
        body: include_str!("../../web/app.js"),
    },
    Asset {
        name: "api.js",
        content_type: JS,
        body: include_str!("../../web/api.js"),
    },
    Asset {
        name: "ui.js",
        content_type: JS,
        body: include_str!("../../web/ui.js"),
    },
    Asset {
        name: "frameview.js",
        content_type: JS,
        body: include_str!("../../web/frameview.js"),
    },
    Asset {
        name: "skeleton.js",
        content_type: JS,
        body: include_str!("../../web/skeleton.js"),
    },
    Asset {
        name: "timeline.js",
        content_type: JS,
        body: include_str!("../../web/timeline.js"),
    },
    Asset {
        name: "traffic.js",
        content_type: JS,
        body: include_str!("../../web/traffic.js"),
    },
    Asset {
        name: "sprites.js",
        content_type: JS,
        body: include_str!("../../web/sprites.js"),
    },
    Asset {
        name: "pose.js",
        content_type: JS,
        body: include_str!("../../web/pose.js"),
    },
    Asset {
        name: "panorama.js",
        content_type: JS,
        body: include_str!("../../web/panorama.js"),
    },
    Asset {
        name: "kindform.js",
        content_type: JS,
        body: include_str!("../../web/kindform.js"),
    },
    Asset {
        name: "plots.js",
        content_type: JS,
        body: include_str!("../../web/plots.js"),
    },
    Asset {
        name: "favicon.svg",
        content_type: "image/svg+xml",
        body: include_str!("../../web/favicon.svg"),
    },
];

/// Images and media come from the API as blobs (fetched with the Bearer key);
/// nothing is inline and nothing comes from another origin.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; img-src 'self' blob: data:; \
     media-src 'self' blob:; connect-src 'self'; script-src 'self'; style-src 'self'; \
     object-src 'none'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/", get(|headers: HeaderMap| async move { serve("index.html", &headers) }))
        .route(
            "/studio",
            get(|| async { redirect_to_root() }),
        )
        .route(
            "/studio/",
            get(|| async { redirect_to_root() }),
        )
        .route(
            "/studio/{file}",
            get(|Path(file): Path<String>, headers: HeaderMap| async move {
                serve(&file, &headers)
            }),
        )
}

fn redirect_to_root() -> Response {
    let mut r = StatusCode::PERMANENT_REDIRECT.into_response();
    r.headers_mut()
        .insert(header::LOCATION, HeaderValue::from_static("/"));
    r
}

fn etag(body: &str) -> String {
    format!(
        "\"{}\"",
        hex::encode(&Sha256::digest(body.as_bytes())[..12])
    )
}

fn serve(name: &str, headers: &HeaderMap) -> Response {
    let Some(asset) = ASSETS.iter().find(|a| a.name == name) else {
        return ApiError::NotFound(format!("studio file `{name}`")).into_response();
    };
    let tag = etag(asset.body);
    let fresh = headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').any(|t| t.trim() == tag));
    let mut resp = if fresh {
        StatusCode::NOT_MODIFIED.into_response()
    } else {
        ([(header::CONTENT_TYPE, asset.content_type)], asset.body).into_response()
    };
    let h = resp.headers_mut();
    if let Ok(v) = HeaderValue::from_str(&tag) {
        h.insert(header::ETAG, v);
    }
    // Revalidate every time: the files change with the binary, and 304s are cheap.
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CONTENT_SECURITY_POLICY),
    );
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    h.insert(
        "cross-origin-opener-policy",
        HeaderValue::from_static("same-origin"),
    );
    h.insert(
        "permissions-policy",
        HeaderValue::from_static("camera=(), microphone=(), geolocation=()"),
    );
    resp
}

/// Names of the embedded files (for tests).
pub fn files() -> Vec<(&'static str, &'static str)> {
    ASSETS.iter().map(|a| (a.name, a.content_type)).collect()
}
