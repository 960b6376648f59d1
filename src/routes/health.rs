//! Liveness, readiness and Prometheus metrics.

use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::IntoResponse;
use axum::Json;
use utoipa_axum::{router::OpenApiRouter, routes};

use crate::error::ApiResult;
use crate::extract::Tenant;
use crate::state::AppState;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(healthz))
        .routes(routes!(readyz))
        .routes(routes!(metrics))
}

/// The process is alive.
#[utoipa::path(get, path = "/healthz", tag = "service", responses((status = 200, description = "alive")))]
async fn healthz() -> Json<serde_json::Value> {
    Json(serde_json::json!({"status": "ok"}))
}

/// The service can reach its database and write to its data directory.
#[utoipa::path(get, path = "/readyz", tag = "service", responses(
    (status = 200, description = "ready"),
    (status = 503, description = "not ready", body = crate::error::Problem, content_type = "application/problem+json")
))]
async fn readyz(State(state): State<AppState>) -> ApiResult<Json<serde_json::Value>> {
    sqlx::query("SELECT 1").execute(&state.db).await?;
    let probe = state.blobs.temp_path("ready");
    tokio::fs::write(&probe, b"ok").await?;
    let _ = tokio::fs::remove_file(&probe).await;
    Ok(Json(serde_json::json!({
        "status": "ready",
        "ffmpeg": vsynth_core::video::ffmpeg_available(&state.settings.media),
        "workers": state.settings.workers,
    })))
}

/// Prometheus text metrics: jobs by status, queue depth, job durations, HTTP
/// latencies. On the API port it needs an API key (give the scraper its own:
/// `vsynth keys create --name prometheus`); `--metrics-addr` serves it
/// without one on a separate listener.
#[utoipa::path(get, path = "/metrics", tag = "service",
    responses((status = 200, description = "Prometheus text format", content_type = "text/plain")),
    security(("bearer" = [])))]
async fn metrics(State(state): State<AppState>, _key: Tenant) -> ApiResult<impl IntoResponse> {
    render(&state).await
}

/// The keyless `/metrics` app of `--metrics-addr`.
pub fn metrics_app(state: AppState) -> axum::Router {
    axum::Router::new()
        .route(
            "/metrics",
            axum::routing::get(|State(state): State<AppState>| async move { render(&state).await }),
        )
        .with_state(state)
}

async fn render(state: &AppState) -> ApiResult<impl IntoResponse> {
    let counts = crate::db::jobs::counts_by_status(&state.db).await?;
    let running = state.running.lock().map(|m| m.len()).unwrap_or(0);
    let mut text = state.metrics.render(&counts, running);
    text.push_str(&crate::metrics::render_cache(state.blobs.cache_stats()));
    Ok((
        StatusCode::OK,
        [(header::CONTENT_TYPE, "text/plain; version=0.0.4")],
        text,
    ))
}
