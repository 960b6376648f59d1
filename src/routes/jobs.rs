//! `/v1/jobs`: submit (idempotent, optionally synchronous), list, inspect with
//! ETag and long-polling, stream progress as server-sent events, cancel,
//! delete (retention).

use std::collections::BTreeMap;
use std::convert::Infallible;
use std::time::Duration;

use axum::extract::State;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::Json;
use futures_util::stream::Stream;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::{router::OpenApiRouter, routes};

use crate::db::assets;
use crate::db::idempotency::{self, Claim};
use crate::db::jobs::{self as jobdb, Job, JobRow, ListFilter, NewJob};
use crate::error::{ApiError, ApiResult, Problem};
use crate::extract::{ApiJson, ApiPath, ApiQuery, Tenant};
use crate::jobs::{InputFile, InputKind};
use crate::state::AppState;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(create_job, list_jobs))
        .routes(routes!(get_job, delete_job))
        .routes(routes!(job_events))
        .routes(routes!(cancel_job))
}

/// A job submission.
#[derive(Debug, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateJob {
    /// Job kind, e.g. `background.median`, `media.transcode`, `media.probe`.
    pub kind: String,
    /// Named input assets: `{"video": "<asset id>"}`.
    #[serde(default)]
    pub inputs: BTreeMap<String, String>,
    /// Kind-specific parameters.
    #[serde(default)]
    #[schema(value_type = Object)]
    pub params: Value,
    /// Higher runs first (-100..=100, default 0).
    #[serde(default)]
    pub priority: Option<i64>,
    /// Stored and echoed back untouched (at most 64 KiB).
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub metadata: Option<Value>,
    /// URL that receives the job's events (Standard Webhooks, signed with the
    /// tenant's secret). It must resolve to a public address. `webhook` is
    /// accepted as an older name.
    #[serde(default, alias = "webhook")]
    pub webhook_url: Option<String>,
    /// Events to send: `started`, `progress` (at most every tenth of the
    /// work) and `completed` (succeeded, failed or canceled). Default: `["completed"]`.
    #[serde(default)]
    #[schema(value_type = Option<Vec<String>>, example = json!(["started", "completed"]))]
    pub webhook_events: Option<Vec<String>>,
    /// How the job's video outputs are encoded (default: H.264 MP4, CRF 18;
    /// masks and other exact outputs: lossless FFV1 Matroska).
    #[serde(default)]
    pub output: Option<crate::jobs::OutputSettings>,
}

/// Parse `Prefer: wait=N` (RFC 7240).
fn prefer_wait(headers: &HeaderMap) -> Option<u64> {
    headers
        .get_all("prefer")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .find_map(|p| {
            p.trim()
                .strip_prefix("wait=")
                .and_then(|n| n.trim().parse().ok())
        })
}

async fn resolve_inputs(
    state: &AppState,
    tenant: &Tenant,
    kind: &dyn crate::jobs::JobKind,
    given: &BTreeMap<String, String>,
) -> ApiResult<BTreeMap<String, InputFile>> {
    let specs = kind.inputs();
    if let Some(extra) = given
        .keys()
        .find(|k| !specs.iter().any(|s| s.name == k.as_str()))
    {
        let known: Vec<_> = specs.iter().map(|s| s.name).collect();
        return Err(ApiError::validation(
            format!("inputs.{extra}"),
            format!(
                "`{}` takes no input `{extra}`; its inputs are {known:?}",
                kind.name()
            ),
        ));
    }
    let mut out = BTreeMap::new();
    for spec in specs {
        let field = format!("inputs.{}", spec.name);
        let Some(id) = given.get(spec.name) else {
            if spec.required {
                return Err(ApiError::validation(
                    field,
                    format!("input `{}` is required", spec.name),
                ));
            }
            continue;
        };
        let input = match spec.kind {
            InputKind::JobOutput {
                kind: from_kind,
                output,
            } => {
                let job = jobdb::get(&state.db, &tenant.tenant_id, id)
                    .await?
                    .filter(|j| j.kind == from_kind)
                    .ok_or_else(|| {
                        ApiError::validation(
                            &field,
                            format!("there is no `{from_kind}` job `{id}`"),
                        )
                    })?;
                if job.status != "succeeded" {
                    return Err(ApiError::validation(
                        &field,
                        format!(
                            "job `{id}` is {}; `{}` needs it to have succeeded",
                            job.status, spec.name
                        ),
                    ));
                }
                let out = jobdb::output(&state.db, id, output).await?.ok_or_else(|| {
                    ApiError::validation(&field, format!("job `{id}` has no output `{output}`"))
                })?;
                InputFile {
                    asset_id: Some(id.clone()),
                    sha256: out.sha256,
                    media_type: out.media_type,
                    video: None,
                    path: Default::default(),
                    cache_dir: Default::default(),
                    pin: None,
                }
            }
            InputKind::Video | InputKind::Document => {
                let row = assets::get(&state.db, &tenant.tenant_id, id)
                    .await?
                    .ok_or_else(|| {
                        ApiError::validation(&field, format!("asset `{id}` does not exist"))
                    })?;
                let wanted = if spec.kind == InputKind::Video {
                    "video"
                } else {
                    "document"
                };
                if row.kind != wanted {
                    return Err(ApiError::validation(
                        &field,
                        format!(
                            "asset `{id}` is a {}, but `{}` needs a {wanted}",
                            row.kind, spec.name
                        ),
                    ));
                }
                InputFile {
                    asset_id: Some(row.id.clone()),
                    sha256: row.sha256.clone(),
                    media_type: row.media_type.clone(),
                    video: row.video_info(),
                    path: Default::default(),
                    cache_dir: Default::default(),
                    pin: None,
                }
            }
        };
        let mut input = input;
        // Validators may read the input (e.g. a scene); the runner sets these again.
        // Validators may read documents and earlier outputs (small): fetch
        // those from shared storage; videos are judged by their probed metadata.
        input.path = if input.video.is_some() {
            state.blobs.path(&input.sha256)
        } else {
            let (path, pin) = state.blobs.fetch(&input.sha256).await?.into_parts();
            input.pin = Some(std::sync::Arc::new(pin));
            path
        };
        input.cache_dir = state.blobs.cache_dir(&input.sha256);
        out.insert(spec.name.to_string(), input);
    }
    Ok(out)
}

fn validate_envelope(req: &CreateJob) -> ApiResult<()> {
    if let Some(p) = req.priority {
        if !(-100..=100).contains(&p) {
            return Err(ApiError::validation(
                "priority",
                format!("priority must be in -100..=100, got {p}"),
            ));
        }
    }
    if let Some(m) = &req.metadata {
        if m.to_string().len() > 64 * 1024 {
            return Err(ApiError::validation(
                "metadata",
                "metadata must be at most 64 KiB of JSON",
            ));
        }
    }
    if let Some(o) = &req.output {
        o.validate()
            .map_err(|(field, msg)| ApiError::validation(format!("output.{field}"), msg))?;
    }
    if let Some(events) = &req.webhook_events {
        if req.webhook_url.is_none() {
            return Err(ApiError::validation(
                "webhook_events",
                "webhook_events needs a webhook_url",
            ));
        }
        for (i, e) in events.iter().enumerate() {
            if !crate::db::webhooks::EVENTS.contains(&e.as_str()) {
                return Err(ApiError::validation(
                    format!("webhook_events[{i}]"),
                    format!(
                        "unknown webhook event `{e}`; the events are {:?}",
                        crate::db::webhooks::EVENTS
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The webhook URL must be http(s) and resolve to public addresses only
/// (unless `--allow-private-webhooks`).
async fn validate_webhook_url(state: &AppState, req: &CreateJob) -> ApiResult<()> {
    let Some(w) = &req.webhook_url else {
        return Ok(());
    };
    let url = reqwest::Url::parse(w)
        .ok()
        .filter(|u| (u.scheme() == "http" || u.scheme() == "https") && w.len() <= 2048)
        .ok_or_else(|| ApiError::validation("webhook_url", "webhook_url must be an http(s) URL"))?;
    crate::ssrf::resolve_checked(&url, state.settings.allow_private_webhooks)
        .await
        .map_err(|e| ApiError::validation("webhook_url", e))?;
    Ok(())
}

async fn job_response(state: &AppState, row: &JobRow, status: StatusCode) -> ApiResult<Response> {
    // Only succeeded jobs have outputs: skip the query on the hot polling path.
    let outputs = if row.status == "succeeded" {
        jobdb::outputs(&state.db, &row.id).await?
    } else {
        Vec::new()
    };
    let mut resp = (status, Json(row.view(&outputs))).into_response();
    let h = resp.headers_mut();
    h.insert(
        header::ETAG,
        HeaderValue::from_str(&row.etag()).map_err(ApiError::internal)?,
    );
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    h.insert(
        header::LOCATION,
        HeaderValue::from_str(&format!("/v1/jobs/{}", row.id)).map_err(ApiError::internal)?,
    );
    Ok(resp)
}

/// Submit a job. Answers 202 with the queued job and its `Location`. With
/// `Prefer: wait=N` the answer waits up to N seconds (≤ 300) and is 200 with
/// the finished job if it finished in time. `Idempotency-Key`: the same key
/// with the same body returns the same job, with another body is 422, and
/// while the first request is still in flight is 409.
#[utoipa::path(post, path = "/v1/jobs", tag = "jobs", request_body = CreateJob,
    params(("Idempotency-Key" = Option<String>, Header), ("Prefer" = Option<String>, Header, description = "wait=N")),
    responses(
        (status = 202, body = Job, description = "Queued"),
        (status = 200, body = Job, description = "Finished within Prefer: wait, or an idempotent replay"),
        (status = 409, body = Problem, content_type = "application/problem+json"),
        (status = 415, body = Problem, content_type = "application/problem+json"),
        (status = 422, body = Problem, content_type = "application/problem+json",
            description = "Invalid kind, inputs or params, or `job-too-large`: estimated memory above a worker's budget"),
        (status = 429, body = Problem, content_type = "application/problem+json",
            description = "The tenant has `--tenant-max-active` jobs queued or running"),
        (status = 507, body = Problem, content_type = "application/problem+json",
            description = "The tenant's storage quota (assets, uploads and outputs) is used up")
    ), security(("bearer" = [])))]
async fn create_job(
    State(state): State<AppState>,
    tenant: Tenant,
    headers: HeaderMap,
    ApiJson(req): ApiJson<CreateJob>,
) -> ApiResult<Response> {
    let idem_key = match headers.get("idempotency-key").map(|v| v.to_str()) {
        Some(Ok(k)) if !k.is_empty() && k.len() <= 255 => Some(k.to_string()),
        Some(_) => {
            return Err(ApiError::validation(
                "Idempotency-Key",
                "must be 1..=255 visible ASCII characters",
            ))
        }
        None => None,
    };
    if let Some(key) = &idem_key {
        let hash = hex::encode(Sha256::digest(
            serde_json::to_vec(&req).map_err(ApiError::internal)?,
        ));
        match idempotency::claim(&state.db, &tenant.tenant_id, key, &hash).await? {
            Claim::Reserved => {}
            Claim::Existing(job_id) => {
                let row = jobdb::get(&state.db, &tenant.tenant_id, &job_id)
                    .await?
                    .ok_or_else(|| ApiError::NotFound(format!("job {job_id}")))?;
                let mut resp = job_response(&state, &row, StatusCode::OK).await?;
                resp.headers_mut()
                    .insert("idempotent-replayed", HeaderValue::from_static("true"));
                return Ok(resp);
            }
            Claim::Mismatch => {
                return Err(ApiError::validation(
                    "Idempotency-Key",
                    "this Idempotency-Key was already used with a different request body",
                ))
            }
            Claim::InFlight => {
                return Err(ApiError::Conflict(
                    "a request with this Idempotency-Key is still being processed".into(),
                ))
            }
        }
    }
    let created = submit(&state, &tenant, &req).await;
    let row = match (created, &idem_key) {
        (Ok(row), Some(key)) => {
            idempotency::complete(&state.db, &tenant.tenant_id, key, &row.id).await?;
            row
        }
        (Ok(row), None) => row,
        (Err(e), Some(key)) => {
            idempotency::release(&state.db, &tenant.tenant_id, key).await?;
            return Err(e);
        }
        (Err(e), None) => return Err(e),
    };
    state.job_changed(&row.id);
    state.job_queued(&row.id);
    if let Some(wait) = prefer_wait(&headers) {
        let wait = wait.min(300);
        let row = wait_for(&state, &tenant, &row.id, None, Duration::from_secs(wait)).await?;
        let status = if row.is_terminal() {
            StatusCode::OK
        } else {
            StatusCode::ACCEPTED
        };
        let mut resp = job_response(&state, &row, status).await?;
        resp.headers_mut().insert(
            "preference-applied",
            HeaderValue::from_str(&format!("wait={wait}")).map_err(ApiError::internal)?,
        );
        return Ok(resp);
    }
    job_response(&state, &row, StatusCode::ACCEPTED).await
}

async fn submit(state: &AppState, tenant: &Tenant, req: &CreateJob) -> ApiResult<JobRow> {
    validate_envelope(req)?;
    validate_webhook_url(state, req).await?;
    let kind = state.kinds.get(&req.kind).ok_or_else(|| {
        ApiError::validation(
            "kind",
            format!(
                "unknown job kind `{}`; known kinds: {}",
                req.kind,
                state.kinds.names().join(", ")
            ),
        )
    })?;
    let inputs = resolve_inputs(state, tenant, kind.as_ref(), &req.inputs).await?;
    let params = kind.validate(&req.params, &inputs)?;
    admit(state, tenant, kind.as_ref(), &params, &inputs).await?;
    let inputs_json = serde_json::to_value(&inputs).map_err(ApiError::internal)?;
    let output_json = match &req.output {
        Some(o) => Some(serde_json::to_value(o).map_err(ApiError::internal)?),
        None => None,
    };
    let id = jobdb::insert(
        &state.db,
        NewJob {
            tenant_id: &tenant.tenant_id,
            kind: kind.name(),
            priority: req.priority.unwrap_or(0),
            inputs: &inputs_json,
            params: &params,
            metadata: req.metadata.as_ref(),
            webhook: req.webhook_url.as_deref(),
            webhook_events: req.webhook_events.as_deref(),
            max_attempts: state.settings.max_attempts,
            output: output_json.as_ref(),
        },
    )
    .await?;
    jobdb::get(&state.db, &tenant.tenant_id, &id)
        .await?
        .ok_or_else(|| ApiError::internal("job vanished after insert"))
}

/// Refuse, before anything is stored, a job no worker could run (estimated
/// memory above the budget), one over the tenant's active-job quota, or any
/// job of a tenant whose storage quota (outputs included) is used up.
async fn admit(
    state: &AppState,
    tenant: &Tenant,
    kind: &dyn crate::jobs::JobKind,
    params: &serde_json::Value,
    inputs: &BTreeMap<String, InputFile>,
) -> ApiResult<()> {
    let need = kind.memory_estimate(params, inputs);
    let budget = state.settings.memory_budget_bytes;
    if need > budget {
        let field = inputs
            .iter()
            .find(|(_, i)| i.video.is_some())
            .map(|(n, _)| format!("inputs.{n}"))
            .unwrap_or_else(|| "inputs".into());
        return Err(ApiError::JobTooLarge {
            detail: format!(
                "`{}` on these inputs needs about {} MiB, more than the {} MiB a worker may give one job; \
                 use a shorter or smaller video",
                kind.name(),
                need >> 20,
                budget >> 20
            ),
            field,
        });
    }
    let quota = state.settings.tenant_max_active;
    if quota > 0 && jobdb::active_count(&state.db, &tenant.tenant_id).await? >= quota {
        return Err(ApiError::TooManyRequests(format!(
            "this tenant already has {quota} jobs queued or running, its limit; retry when some finish"
        )));
    }
    let max_bytes = state.settings.tenant_max_storage_bytes;
    if max_bytes > 0 {
        let used = crate::quota::stored_bytes(state, &tenant.tenant_id).await?;
        if used >= max_bytes {
            return Err(crate::quota::quota_exceeded(max_bytes, used));
        }
    }
    Ok(())
}

/// Wait until the job differs from `etag` (or, with no etag, is terminal), or the timeout passes.
async fn wait_for(
    state: &AppState,
    tenant: &Tenant,
    id: &str,
    etag: Option<&str>,
    timeout: Duration,
) -> ApiResult<JobRow> {
    let mut rx = state.job_changes.subscribe();
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        let row = jobdb::get(&state.db, &tenant.tenant_id, id)
            .await?
            .ok_or_else(|| ApiError::NotFound(format!("job {id}")))?;
        let done = match etag {
            Some(t) => row.etag() != t,
            None => row.is_terminal(),
        };
        if done || tokio::time::Instant::now() >= deadline {
            return Ok(row);
        }
        // Wake on any change to this job; a lagged receiver simply re-reads.
        loop {
            match tokio::time::timeout_at(deadline, rx.recv()).await {
                Err(_) => break,
                Ok(Ok(changed)) if changed == id || changed == crate::notify::ANY_JOB => break,
                Ok(Ok(_)) => continue,
                Ok(Err(_)) => break,
            }
        }
    }
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct JobListQuery {
    /// Filter by status.
    pub status: Option<String>,
    /// Filter by kind.
    pub kind: Option<String>,
    /// Opaque cursor from a previous page's `next_cursor`.
    pub cursor: Option<String>,
    /// Page size, 1..=200 (default 50).
    pub limit: Option<i64>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct JobPage {
    pub jobs: Vec<Job>,
    pub next_cursor: Option<String>,
}

/// List the caller's jobs, newest first.
#[utoipa::path(get, path = "/v1/jobs", tag = "jobs", params(JobListQuery),
    responses((status = 200, body = JobPage), (status = 422, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn list_jobs(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiQuery(q): ApiQuery<JobListQuery>,
) -> ApiResult<Json<JobPage>> {
    let limit = super::assets::page_limit(q.limit)?;
    if let Some(s) = &q.status {
        if !["queued", "running", "succeeded", "failed", "canceled"].contains(&s.as_str()) {
            return Err(ApiError::validation(
                "status",
                format!("unknown status `{s}`"),
            ));
        }
    }
    let rows = jobdb::list(
        &state.db,
        &tenant.tenant_id,
        &ListFilter {
            status: q.status.as_deref(),
            kind: q.kind.as_deref(),
            cursor: q.cursor.as_deref(),
            limit,
        },
    )
    .await?;
    let mut jobs = Vec::with_capacity(rows.len());
    for r in &rows {
        let outputs = jobdb::outputs(&state.db, &r.id).await?;
        jobs.push(r.view(&outputs));
    }
    let next_cursor = (rows.len() as i64 == limit)
        .then(|| rows.last().map(|r| r.id.clone()))
        .flatten();
    Ok(Json(JobPage { jobs, next_cursor }))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct GetJobQuery {
    /// Long-poll: wait up to this many seconds (≤ 60) for the job to change
    /// from the `If-None-Match` ETag, or, without one, to finish.
    pub wait: Option<u64>,
}

/// A job's status, progress, outputs and error. Supports `If-None-Match`
/// (304 when unchanged) and `?wait=SECONDS` long-polling.
#[utoipa::path(get, path = "/v1/jobs/{id}", tag = "jobs", params(("id" = String, Path), GetJobQuery),
    responses((status = 200, body = Job), (status = 304, description = "Unchanged"),
        (status = 404, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn get_job(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath(id): ApiPath<String>,
    ApiQuery(q): ApiQuery<GetJobQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let inm = headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .map(|s| s.trim().to_string());
    let row = match q.wait {
        Some(w) if w > 0 => {
            wait_for(
                &state,
                &tenant,
                &id,
                inm.as_deref(),
                Duration::from_secs(w.min(60)),
            )
            .await?
        }
        _ => jobdb::get(&state.db, &tenant.tenant_id, &id)
            .await?
            .ok_or_else(|| ApiError::NotFound(format!("job {id}")))?,
    };
    if inm.as_deref() == Some(row.etag().as_str()) {
        let mut resp = StatusCode::NOT_MODIFIED.into_response();
        resp.headers_mut().insert(
            header::ETAG,
            HeaderValue::from_str(&row.etag()).map_err(ApiError::internal)?,
        );
        return Ok(resp);
    }
    job_response(&state, &row, StatusCode::OK).await
}

/// Server-sent events: a `job` event with the full job resource on every
/// change (status and progress), ending after the job finishes.
#[utoipa::path(get, path = "/v1/jobs/{id}/events", tag = "jobs", params(("id" = String, Path)),
    responses((status = 200, content_type = "text/event-stream", description = "event: job, data: Job JSON"),
        (status = 404, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn job_events(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath(id): ApiPath<String>,
) -> ApiResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    let rx = state.job_changes.subscribe();
    let first = jobdb::get(&state.db, &tenant.tenant_id, &id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("job {id}")))?;
    let stream = futures_util::stream::unfold(
        (state, rx, id, Some(first), false, -1i64),
        |(state, mut rx, id, pending, finished, last_version)| async move {
            if finished {
                return None;
            }
            let mut row = pending;
            loop {
                if let Some(r) = row.take() {
                    if r.version != last_version {
                        let outputs = jobdb::outputs(&state.db, &r.id).await.unwrap_or_default();
                        let data = serde_json::to_string(&r.view(&outputs)).unwrap_or_default();
                        let event = Event::default()
                            .event("job")
                            .id(r.version.to_string())
                            .data(data);
                        let done = r.is_terminal();
                        let v = r.version;
                        return Some((Ok(event), (state, rx, id, None, done, v)));
                    }
                }
                match rx.recv().await {
                    Ok(changed) if changed != id && changed != crate::notify::ANY_JOB => continue,
                    Ok(_) | Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {
                        row = jobdb::get_any(&state.db, &id).await.ok().flatten();
                        row.as_ref()?;
                    }
                    Err(_) => return None,
                }
            }
        },
    );
    Ok(Sse::new(stream).keep_alive(KeepAlive::new().interval(Duration::from_secs(15))))
}

/// Cancel a job: a queued job is canceled at once; a running job stops at its
/// next checkpoint (within about a second). Canceling a canceled job is a no-op.
#[utoipa::path(post, path = "/v1/jobs/{id}/cancel", tag = "jobs", params(("id" = String, Path)),
    responses((status = 202, body = Job, description = "Cancellation requested or done"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json", description = "Already finished")),
    security(("bearer" = [])))]
async fn cancel_job(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath(id): ApiPath<String>,
) -> ApiResult<Response> {
    let row = jobdb::get(&state.db, &tenant.tenant_id, &id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("job {id}")))?;
    if row.status == "succeeded" || row.status == "failed" {
        return Err(ApiError::Conflict(format!(
            "job {id} already {}",
            row.status
        )));
    }
    let row = jobdb::request_cancel(&state.db, &tenant.tenant_id, &id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("job {id}")))?;
    state.cancel_everywhere(&id);
    state.job_changed(&id);
    crate::jobs::webhooks::wake(&state);
    job_response(&state, &row, StatusCode::ACCEPTED).await
}

/// Delete a finished job and its outputs (their storage is reclaimed by the
/// garbage collector and no longer counts against the tenant's quota).
/// Queued or running jobs must be canceled first (409).
#[utoipa::path(delete, path = "/v1/jobs/{id}", tag = "jobs", params(("id" = String, Path)),
    responses((status = 204, description = "Deleted"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, body = Problem, content_type = "application/problem+json", description = "The job is queued or running")),
    security(("bearer" = [])))]
async fn delete_job(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath(id): ApiPath<String>,
) -> ApiResult<StatusCode> {
    match jobdb::delete(&state.db, &tenant.tenant_id, &id).await? {
        jobdb::Deleted::Deleted => {
            state.job_changed(&id);
            Ok(StatusCode::NO_CONTENT)
        }
        jobdb::Deleted::NotFound => Err(ApiError::NotFound(format!("job {id}"))),
        jobdb::Deleted::NotTerminal(status) => Err(ApiError::Conflict(format!(
            "job {id} is {status}; cancel it and delete it once it has stopped"
        ))),
    }
}
