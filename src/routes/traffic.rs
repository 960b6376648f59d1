//! `/v1/traffic/scenes`: the scenes produced by `traffic.analyze` jobs (a
//! scene's id is its analysis job's id), their vehicles and previews.

use axum::extract::State;
use axum::response::Response;
use axum::Json;
use serde::Deserialize;
use serde_json::Value;
use utoipa::IntoParams;
use utoipa_axum::{router::OpenApiRouter, routes};
use vsynth_traffic::Scene;

use crate::db::jobs as jobdb;
use crate::error::{ApiError, ApiResult, Problem};
use crate::extract::{ApiPath, ApiQuery, Tenant};
use crate::jobs::kinds::traffic::scene_summary;
use crate::state::AppState;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(get_scene))
        .routes(routes!(get_vehicle))
        .routes(routes!(get_vehicle_preview))
}

async fn load_scene(state: &AppState, tenant: &Tenant, id: &str) -> ApiResult<(String, Scene)> {
    let not_found = || ApiError::NotFound(format!("traffic scene {id}"));
    let job = jobdb::get(&state.db, &tenant.tenant_id, id)
        .await?
        .ok_or_else(not_found)?;
    if job.kind != "traffic.analyze" || job.status != "succeeded" {
        return Err(not_found());
    }
    let out = jobdb::output(&state.db, id, "scene")
        .await?
        .ok_or_else(not_found)?;
    let path = state.blobs.fetch(&out.sha256).await?;
    let scene = tokio::task::spawn_blocking(move || -> ApiResult<Scene> {
        let bytes = std::fs::read(path)?;
        Scene::from_bytes(&bytes).map_err(ApiError::internal)
    })
    .await
    .map_err(ApiError::internal)??;
    Ok((out.sha256, scene))
}

/// A traffic scene: size, frame rate, vehicles with their reconstruction
/// quality, model statistics (compression ratio, analysis time).
#[utoipa::path(get, path = "/v1/traffic/scenes/{id}", tag = "traffic", params(("id" = String, Path, description = "The traffic.analyze job id")),
    responses((status = 200, description = "The scene summary"), (status = 404, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn get_scene(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath(id): ApiPath<String>,
) -> ApiResult<Json<Value>> {
    let (_, scene) = load_scene(&state, &tenant, &id).await?;
    let mut v = scene_summary(&scene);
    v["id"] = Value::String(id.clone());
    v["background_url"] = Value::String(format!("/v1/jobs/{id}/outputs/background"));
    v["occlusion_map_url"] = Value::String(format!("/v1/jobs/{id}/outputs/occlusion_map"));
    Ok(Json(v))
}

fn vehicle_index(scene: &Scene, vid: &str) -> ApiResult<usize> {
    scene
        .vehicle_index(vid)
        .or_else(|| {
            vid.parse::<usize>()
                .ok()
                .filter(|i| *i < scene.vehicles.len())
        })
        .ok_or_else(|| ApiError::NotFound(format!("vehicle `{vid}`")))
}

/// One vehicle of a scene.
#[utoipa::path(get, path = "/v1/traffic/scenes/{id}/vehicles/{vid}", tag = "traffic",
    params(("id" = String, Path), ("vid" = String, Path, description = "Vehicle id or index")),
    responses((status = 200, description = "The vehicle"), (status = 404, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn get_vehicle(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath((id, vid)): ApiPath<(String, String)>,
) -> ApiResult<Json<Value>> {
    let (_, scene) = load_scene(&state, &tenant, &id).await?;
    let i = vehicle_index(&scene, &vid)?;
    let mut v = scene_summary(&scene)["vehicles"][i].clone();
    v["mean_preview_url"] =
        Value::String(format!("/v1/traffic/scenes/{id}/vehicles/{vid}/preview"));
    v["trajectory"] = serde_json::to_value(&scene.vehicles[i].trajectory).unwrap_or(Value::Null);
    Ok(Json(v))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PreviewQuery {
    /// Model time (source frame index, fractional allowed); omitted = the mean appearance.
    pub t: Option<f64>,
}

/// PNG preview of a vehicle: its mean appearance, or the sprite reconstructed
/// from the PCA model at model time `t`.
#[utoipa::path(get, path = "/v1/traffic/scenes/{id}/vehicles/{vid}/preview", tag = "traffic",
    params(("id" = String, Path), ("vid" = String, Path), PreviewQuery),
    responses((status = 200, body = crate::routes::assets::FileBytes, content_type = "image/png", description = "RGBA preview"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 422, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn get_vehicle_preview(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath((id, vid)): ApiPath<(String, String)>,
    ApiQuery(q): ApiQuery<PreviewQuery>,
) -> ApiResult<Response> {
    let (sha, scene) = load_scene(&state, &tenant, &id).await?;
    let i = vehicle_index(&scene, &vid)?;
    let png = match q.t {
        None => scene.mean_appearance_png(i),
        Some(t) if t.is_finite() => scene.sprite_png_at(i, t),
        Some(t) => {
            return Err(ApiError::validation(
                "t",
                format!("t must be a finite number, got {t}"),
            ))
        }
    }
    .map_err(|e| ApiError::validation("t", e.to_string()))?;
    let tag = q.t.map(|t| format!("{t}")).unwrap_or_else(|| "mean".into());
    super::assets::png_response(png, &format!("\"{sha}.{i}.{tag}\""))
}
