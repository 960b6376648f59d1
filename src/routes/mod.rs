//! HTTP routes, one module per resource, assembled with their OpenAPI docs.

pub mod assets;
pub mod drafts;
pub mod events;
pub mod guard;
pub mod health;
pub mod jobs;
pub mod kinds;
pub mod outputs;
pub mod signed_urls;
pub mod studio;
pub mod traffic;
pub mod uploads;

use std::time::Instant;

use axum::extract::{MatchedPath, Request, State};
use axum::http::{header, StatusCode};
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
        description = "Video-based animation job service: upload videos and annotations, queue synthesis jobs, watch progress, fetch outputs. Every `/v1` route needs `Authorization: Bearer <key>` (media reads also take a signed URL from `POST /v1/signed-urls`); errors are RFC 9457 problem+json.",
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
        (name = "drafts", description = "Unfinished studio work saved per tenant (small JSON documents)"),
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

/// Responses every operation can give, documented once instead of on each
/// route: 401 on authenticated routes, 422 for malformed path/query values,
/// the limits of the hardening layer (414, 429, 431, 503) and 500. The tus
/// version header only has one valid value.
struct CommonResponses;

impl Modify for CommonResponses {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::path::{Operation, ParameterIn};
        use utoipa::openapi::{ContentBuilder, Ref, ResponseBuilder};
        let problem = |desc: &str| {
            ResponseBuilder::new()
                .description(desc)
                .content(
                    "application/problem+json",
                    ContentBuilder::new()
                        .schema(Some(Ref::from_schema_name("Problem")))
                        .build(),
                )
                .build()
        };
        let add = |op: &mut Operation, code: &str, desc: &str| {
            op.responses
                .responses
                .entry(code.to_string())
                .or_insert_with(|| problem(desc).into());
        };
        for (path, item) in openapi.paths.paths.iter_mut() {
            let ops = [
                &mut item.get,
                &mut item.post,
                &mut item.put,
                &mut item.patch,
                &mut item.delete,
                &mut item.head,
                &mut item.options,
            ];
            for op in ops.into_iter().flatten() {
                if op.security.is_some() {
                    add(op, "401", "Missing, invalid or revoked API key");
                }
                let params = op.parameters.get_or_insert_with(Vec::new);
                let has_args = params
                    .iter()
                    .any(|p| matches!(p.parameter_in, ParameterIn::Path | ParameterIn::Query))
                    || op.request_body.is_some();
                for p in params.iter_mut() {
                    if p.name.eq_ignore_ascii_case("Tus-Resumable") {
                        p.schema = Some(
                            utoipa::openapi::ObjectBuilder::new()
                                .schema_type(utoipa::openapi::schema::Type::String)
                                .enum_values(Some(["1.0.0"]))
                                .into(),
                        );
                    }
                }
                if params.is_empty() {
                    op.parameters = None;
                }
                if path.contains('{') {
                    add(op, "404", "No such resource for this tenant");
                }
                if has_args || path.starts_with("/v1/uploads") {
                    add(op, "422", "A malformed path, query or header value");
                }
                if path.starts_with("/v1/uploads") {
                    add(op, "412", "Missing or unsupported Tus-Resumable");
                }
                add(op, "414", "Request URI too long");
                add(
                    op,
                    "429",
                    "Rate limit or tenant quota reached; see Retry-After",
                );
                add(op, "431", "Request headers too large");
                add(op, "500", "Internal error (logged; the body is opaque)");
                add(op, "503", "Database or storage unavailable; retry");
            }
        }
    }
}

/// All documented routes.
pub fn api() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .merge(health::router())
        .merge(assets::router())
        .merge(uploads::router())
        .merge(jobs::router())
        .merge(kinds::router())
        .merge(outputs::router())
        .merge(signed_urls::router())
        .merge(traffic::router())
        .merge(drafts::router())
        .merge(events::router())
}

/// The routes and their OpenAPI document (common responses added once all
/// routes are merged).
fn routes_and_spec() -> (Router<AppState>, utoipa::openapi::OpenApi) {
    let (router, mut spec) = api().split_for_parts();
    CommonResponses.modify(&mut spec);
    kinds::typed_create_job(&mut spec);
    (router, spec)
}

/// The OpenAPI document generated from the code.
pub fn openapi() -> utoipa::openapi::OpenApi {
    routes_and_spec().1
}

/// The complete application router.
pub fn app(state: AppState) -> Router {
    let (router, spec) = routes_and_spec();
    let spec_json = spec.to_pretty_json().unwrap_or_default();
    let cors = guard::cors(&state.settings);
    let router = router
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
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            guard::limits,
        ))
        .layer(tower_http::trace::TraceLayer::new_for_http())
        .layer(axum::middleware::from_fn(request_context))
        .with_state(state);
    match cors {
        Some(layer) => router.layer(layer),
        None => router,
    }
}

/// The request's id: the caller's `x-request-id` when it is a plausible id
/// (1..=64 of `[A-Za-z0-9._-]`, e.g. from a proxy), else a new UUID.
fn request_id(req: &Request) -> String {
    req.headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .filter(|v| {
            (1..=64).contains(&v.len())
                && v.bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b"._-".contains(&b))
        })
        .map(String::from)
        .unwrap_or_else(|| uuid::Uuid::now_v7().to_string())
}

/// Give every request an id: logged with everything the request logs (a
/// `request` span) and in one line when it ends, returned as `x-request-id`,
/// and put into every problem document as its `instance`.
async fn request_context(req: Request, next: Next) -> Response {
    use tracing::Instrument;
    let id = request_id(&req);
    let method = req.method().clone();
    let path = req.uri().path().to_string();
    let span = tracing::info_span!("request", request_id = %id);
    let start = Instant::now();
    let resp = next.run(req).instrument(span.clone()).await;
    let mut resp = with_instance(resp, &id).await;
    if let Ok(v) = header::HeaderValue::from_str(&id) {
        resp.headers_mut().insert("x-request-id", v);
    }
    let status = resp.status().as_u16();
    let ms = start.elapsed().as_secs_f64() * 1000.0;
    span.in_scope(|| {
        tracing::info!(target: "vsynth::http", request_id = %id, %method, %path, status, ms, "request")
    });
    resp
}

/// Add `instance` to a problem+json body.
async fn with_instance(resp: Response, id: &str) -> Response {
    let is_problem = resp
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/problem+json"));
    if !is_problem {
        return resp;
    }
    let (mut parts, body) = resp.into_parts();
    let Ok(bytes) = axum::body::to_bytes(body, 1 << 20).await else {
        return ApiError::internal("unreadable problem body").into_response();
    };
    let bytes = match serde_json::from_slice::<serde_json::Value>(&bytes) {
        Ok(serde_json::Value::Object(mut m)) => {
            m.insert("instance".into(), serde_json::Value::String(id.to_string()));
            serde_json::to_vec(&m).map(Into::into).unwrap_or(bytes)
        }
        _ => bytes,
    };
    parts.headers.remove(header::CONTENT_LENGTH);
    Response::from_parts(parts, axum::body::Body::from(bytes))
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
    state.metrics.observe_http(
        &route,
        resp.status().as_u16(),
        start.elapsed().as_secs_f64(),
    );
    resp
}
