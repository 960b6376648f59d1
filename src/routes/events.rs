//! `/v1/events`: one tenant-wide server-sent event stream carrying every
//! change (status and progress) of the caller's jobs, so a client watching
//! many jobs holds one connection instead of one per job.

use std::collections::HashMap;
use std::convert::Infallible;
use std::time::Duration;

use axum::extract::State;
use axum::response::sse::{Event, KeepAlive, Sse};
use futures_util::stream::Stream;
use utoipa_axum::{router::OpenApiRouter, routes};

use crate::db::jobs::{self as jobdb, JobRow, ListFilter};
use crate::error::ApiResult;
use crate::extract::Tenant;
use crate::state::AppState;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(tenant_events))
}

/// How many unfinished jobs the stream announces when it opens.
const SNAPSHOT: i64 = 200;
/// Jobs whose last sent version one stream remembers.
const MAX_TRACKED: usize = 4096;

fn unfinished(seen: &HashMap<String, (i64, bool)>) -> Vec<String> {
    seen.iter()
        .filter(|(_, (_, done))| !*done)
        .map(|(id, _)| id.clone())
        .collect()
}

/// Server-sent events for all of the caller's jobs: on connect a `job` event
/// per queued or running job, then a `job` event with the full job resource
/// on every change of any of the tenant's jobs (new, progress, finished).
/// The stream never ends by itself; a `: keep-alive` comment every 15 s.
#[utoipa::path(get, path = "/v1/events", tag = "jobs",
    responses((status = 200, content_type = "text/event-stream", description = "event: job, data: Job JSON (id: `<job id>:<version>`)")),
    security(("bearer" = [])))]
async fn tenant_events(
    State(state): State<AppState>,
    tenant: Tenant,
) -> ApiResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    // Subscribe before reading the snapshot so no change falls in between.
    let rx = state.job_changes.subscribe();
    let pending = active(&state, &tenant.tenant_id).await?;
    // Last version sent per job, and whether it was terminal.
    let seen: HashMap<String, (i64, bool)> = HashMap::new();
    let stream = futures_util::stream::unfold(
        (state, rx, tenant.tenant_id, pending, seen),
        |(state, mut rx, tenant_id, mut pending, mut seen)| async move {
            loop {
                if let Some(r) = pending.pop() {
                    if seen.get(&r.id).is_some_and(|(v, _)| *v >= r.version) {
                        continue;
                    }
                    if seen.len() >= MAX_TRACKED {
                        // Bounded memory: forget finished jobs first.
                        seen.retain(|_, (_, done)| !*done);
                    }
                    seen.insert(r.id.clone(), (r.version, r.is_terminal()));
                    let event = job_event(&state, &r).await;
                    return Some((Ok(event), (state, rx, tenant_id, pending, seen)));
                }
                match rx.recv().await {
                    Ok(id) if id == crate::notify::ANY_JOB => {
                        // Notifications may have been missed: re-read what may have changed.
                        pending.extend(resync(&state, &tenant_id, &seen).await);
                    }
                    Ok(id) => {
                        if let Ok(Some(r)) = jobdb::get(&state.db, &tenant_id, &id).await {
                            pending.push(r);
                        }
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {
                        pending.extend(resync(&state, &tenant_id, &seen).await);
                    }
                    Err(_) => return None,
                }
            }
        },
    );
    Ok(Sse::new(stream).keep_alive(KeepAlive::new().interval(Duration::from_secs(15))))
}

/// The tenant's queued and running jobs (at most [`SNAPSHOT`] of each).
async fn active(state: &AppState, tenant_id: &str) -> Result<Vec<JobRow>, sqlx::Error> {
    let mut rows = Vec::new();
    for status in ["running", "queued"] {
        let filter = ListFilter {
            status: Some(status),
            kind: None,
            cursor: None,
            limit: SNAPSHOT,
        };
        rows.extend(jobdb::list(&state.db, tenant_id, &filter).await?);
    }
    Ok(rows)
}

/// After missed notifications: the jobs this stream knows unfinished, and the active ones.
async fn resync(
    state: &AppState,
    tenant_id: &str,
    seen: &HashMap<String, (i64, bool)>,
) -> Vec<JobRow> {
    let mut rows = active(state, tenant_id).await.unwrap_or_default();
    for id in unfinished(seen) {
        if let Ok(Some(r)) = jobdb::get(&state.db, tenant_id, &id).await {
            rows.push(r);
        }
    }
    rows
}

async fn job_event(state: &AppState, r: &JobRow) -> Event {
    let outputs = jobdb::outputs(&state.db, &r.id).await.unwrap_or_default();
    let data = serde_json::to_string(&r.view(&outputs)).unwrap_or_default();
    Event::default()
        .event("job")
        .id(format!("{}:{}", r.id, r.version))
        .data(data)
}
