//! HTTP routes, one module per resource, assembled with their OpenAPI docs.

pub mod assets;
pub mod health;
pub mod jobs;
pub mod outputs;
pub mod studio;
pub mod traffic;
pub mod uploads;

use std::time::Instant;

use axum::extract::{MatchedPath, Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::Router;
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::{Modify, OpenApi};
use utoipa_axum::router::OpenApiRouter;

use crate::error::ApiError;
use crate::state::AppState;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "vsynth",
        description = "Video-based animation job service: upload videos and annotations, queue synthesis jobs, watch progress, fetch outputs. Every `/v1` route needs `Authorization: Bearer <key>`; errors are RFC 9457 problem+json.",
        version = "0.1.0"
    ),
    modifiers(&BearerAuth),
    components(schemas(crate::error::Problem)),
    tags(
        (name = "assets", description = "Uploaded videos, images and documents"),
        (name = "uploads", description = "Resumable uploads (tus 1.0 core + creation + termination)"),
        (name = "jobs", description = "The job queue"),
        (name = "outputs", description = "Job outputs"),
        (name = "traffic", description = "Traffic scenes from traffic.analyze (thesis ch. 2)"),
        (name = "service", description = "Health and metrics")
    )
)]
pub struct ApiDoc;

struct BearerAuth;

impl Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
    }
}

/// All documented routes.
pub fn api() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .merge(health::router())
        .merge(assets::router())
        .merge(uploads::router())
        .merge(jobs::router())
        .merge(outputs::router())
        .merge(traffic::router())
}

/// The OpenAPI document generated from the code.
pub fn openapi() -> utoipa::openapi::OpenApi {
    api().split_for_parts().1
}

/// The complete application router.
pub fn app(state: AppState) -> Router {
    let (router, spec) = api().split_for_parts();
    let spec_json = spec.to_pretty_json().unwrap_or_default();
    router
        .route(
            "/openapi.json",
            axum::routing::get(move || async move {
                (
                    [(header::CONTENT_TYPE, "application/json")],
                    spec_json.clone(),
                )
            }),
        )
        // The web studio (embedded browser client; not in the OpenAPI document).
        .merge(studio::router())
        .fallback(|| async { ApiError::RouteNotFound })
        .layer(axum::middleware::from_fn_with_state(state.clone(), observe))
        .layer(axum::extract::DefaultBodyLimit::max(
            state.settings.max_json_bytes,
        ))
        .layer(tower_http::trace::TraceLayer::new_for_http())
        .with_state(state)
}

/// Record latency per route and give axum's bare 405s a problem body.
async fn observe(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map(|m| m.as_str().to_string())
        .unwrap_or_else(|| "unmatched".into());
    let method = req.method().clone();
    let start = Instant::now();
    let mut resp = next.run(req).await;
    if resp.status() == StatusCode::METHOD_NOT_ALLOWED
        && resp.headers().get(header::CONTENT_TYPE).is_none()
    {
        let allow = resp.headers().get(header::ALLOW).cloned();
        resp = ApiError::MethodNotAllowed(format!("{method} is not allowed here")).into_response();
        if let Some(a) = allow {
            resp.headers_mut().insert(header::ALLOW, a);
        }
    }
    resp.headers_mut().insert(
        "x-content-type-options",
        HeaderValue::from_static("nosniff"),
    );
    state.metrics.observe_http(
        &route,
        resp.status().as_u16(),
        start.elapsed().as_secs_f64(),
    );
    resp
}
