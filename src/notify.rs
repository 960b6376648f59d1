//! Cross-process wake-ups over PostgreSQL `LISTEN/NOTIFY`.
//!
//! With SQLite one process owns everything and the in-process channels of
//! [`AppState`] suffice. With PostgreSQL, API and worker processes on other
//! machines must learn that a job changed (SSE, long polls), that a job was
//! queued (idle workers wake instead of polling hard) and that a job was
//! canceled (the worker running it stops within a second). Every local signal
//! is therefore also sent as a `NOTIFY`, and a listener task turns the
//! notifications of all processes back into local signals.

use std::time::Duration;

use sqlx::postgres::PgListener;
use tokio::sync::mpsc;

use crate::state::AppState;

pub const JOBS: &str = "vsynth_jobs";
pub const QUEUE: &str = "vsynth_queue";
pub const CANCEL: &str = "vsynth_cancel";

/// A notification to send: channel and payload (a job id).
pub type Outgoing = (&'static str, String);

/// Id broadcast on `job_changes` after the listener reconnected: notifications
/// may have been missed, so every waiter re-reads its job.
pub const ANY_JOB: &str = "*";

/// Start the sender and the listener (PostgreSQL only).
pub fn start(state: &AppState, rx: mpsc::UnboundedReceiver<Outgoing>) {
    tokio::spawn(send_forever(state.clone(), rx));
    tokio::spawn(listen_forever(state.clone()));
}

async fn send_forever(state: AppState, mut rx: mpsc::UnboundedReceiver<Outgoing>) {
    while let Some((channel, payload)) = rx.recv().await {
        // Coalesce a burst (progress ticks of many jobs) into one round trip each.
        let mut batch = vec![(channel, payload)];
        while let Ok(more) = rx.try_recv() {
            if !batch.contains(&more) {
                batch.push(more);
            }
            if batch.len() >= 256 {
                break;
            }
        }
        for (channel, payload) in batch {
            let r = sqlx::query("SELECT pg_notify($1, $2)")
                .bind(channel)
                .bind(&payload)
                .execute(&state.db)
                .await;
            if let Err(e) = r {
                tracing::debug!(error = %e, channel, "NOTIFY failed (the others poll as a fallback)");
            }
        }
    }
}

async fn listen_forever(state: AppState) {
    let url = state.settings.database_url.clone();
    loop {
        match PgListener::connect(&url).await {
            Ok(mut listener) => {
                if let Err(e) = listener.listen_all([JOBS, QUEUE, CANCEL]).await {
                    tracing::warn!(error = %e, "LISTEN failed; retrying");
                } else {
                    // Anything may have happened while we were not listening.
                    let _ = state.job_changes.send(ANY_JOB.to_string());
                    state.queue_wake.notify_one();
                    loop {
                        match listener.try_recv().await {
                            Ok(Some(n)) => dispatch(&state, n.channel(), n.payload()),
                            Ok(None) => {
                                // The connection dropped and was re-established.
                                let _ = state.job_changes.send(ANY_JOB.to_string());
                                state.queue_wake.notify_one();
                            }
                            Err(e) => {
                                tracing::warn!(error = %e, "LISTEN connection failed; reconnecting");
                                break;
                            }
                        }
                    }
                }
            }
            Err(e) => tracing::warn!(error = %e, "cannot connect for LISTEN; retrying"),
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
}

fn dispatch(state: &AppState, channel: &str, payload: &str) {
    match channel {
        JOBS => {
            let _ = state.job_changes.send(payload.to_string());
        }
        QUEUE => state.queue_wake.notify_one(),
        CANCEL => state.cancel_local(payload),
        _ => {}
    }
}
