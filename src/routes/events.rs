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
    let mut pending = Vec::new();
    for status in ["running", "queued"] {
        let rows = jobdb::list(
            &state.db,
            &tenant.tenant_id,
            &ListFilter {
                status: Some(status),
                kind: None,
                cursor: None,
                limit: SNAPSHOT,
            },
        )
        .await?;
        pending.extend(rows);
    }
    let seen: HashMap<String, i64> = HashMap::new();
    let stream = futures_util::stream::unfold(
        (state, rx, tenant.tenant_id, pending, seen),
        |(state, mut rx, tenant_id, mut pending, mut seen)| async move {
            loop {
                if let Some(r) = pending.pop() {
                    if seen.get(&r.id) == Some(&r.version) {
                        continue;
                    }
                    seen.insert(r.id.clone(), r.version);
                    if r.is_terminal() {
                        // Its last event is sent; forget it (bounded memory).
                        seen.remove(&r.id);
                    }
                    let event = job_event(&state, &r).await;
                    return Some((Ok(event), (state, rx, tenant_id, pending, seen)));
                }
                match rx.recv().await {
                    Ok(id) if id == crate::notify::ANY_JOB => {
                        // Notifications may have been missed: re-read the unfinished jobs we know.
                        let ids: Vec<String> = seen.keys().cloned().collect();
                        for id in ids {
                            if let Ok(Some(r)) = jobdb::get(&state.db, &tenant_id, &id).await {
                                pending.push(r);
                            }
                        }
                    }
                    Ok(id) => {
                        if let Ok(Some(r)) = jobdb::get(&state.db, &tenant_id, &id).await {
                            pending.push(r);
                        }
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {
                        let ids: Vec<String> = seen.keys().cloned().collect();
                        for id in ids {
                            if let Ok(Some(r)) = jobdb::get(&state.db, &tenant_id, &id).await {
                                pending.push(r);
                            }
                        }
                    }
                    Err(_) => return None,
                }
            }
        },
    );
    Ok(Sse::new(stream).keep_alive(KeepAlive::new().interval(Duration::from_secs(15))))
}

async fn job_event(state: &AppState, r: &JobRow) -> Event {
    let outputs = jobdb::outputs(&state.db, &r.id).await.unwrap_or_default();
    let data = serde_json::to_string(&r.view(&outputs)).unwrap_or_default();
    Event::default()
        .event("job")
        .id(format!("{}:{}", r.id, r.version))
        .data(data)
}
