//! The one shared application state, passed to handlers with `with_state`.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use tokio::sync::{broadcast, mpsc, Notify};

use crate::config::Settings;
use crate::db::Db;
use crate::jobs::{progress::RunProgress, Registry};
use crate::metrics::Metrics;
use crate::storage::BlobStore;

#[derive(Clone)]
pub struct AppState {
    pub settings: Arc<Settings>,
    pub db: Db,
    pub blobs: BlobStore,
    pub kinds: Arc<Registry>,
    pub metrics: Arc<Metrics>,
    /// Broadcasts the id of every job that changed (SSE, long polls, `Prefer: wait`).
    pub job_changes: broadcast::Sender<String>,
    /// Wakes the worker loop when a job is queued.
    pub queue_wake: Arc<Notify>,
    /// Wakes the webhook sender when a delivery is queued.
    pub webhook_wake: Arc<Notify>,
    /// Progress/cancel handles of jobs running in this process.
    pub running: Arc<Mutex<HashMap<String, Arc<RunProgress>>>>,
    /// Identifies this process as a lease owner.
    pub worker_id: Arc<String>,
    /// With PostgreSQL: signals for the other processes (see [`crate::notify`]).
    pub notify: Option<mpsc::UnboundedSender<crate::notify::Outgoing>>,
    /// Per-tenant token buckets of new uploads.
    pub upload_rate: Arc<crate::quota::UploadRate>,
    /// Open decoders kept between frame requests.
    pub sources: Arc<crate::source_pool::SourcePool>,
}

impl AppState {
    /// Tell listeners that job `id` changed.
    pub fn job_changed(&self, id: &str) {
        let _ = self.job_changes.send(id.to_string());
        self.tell_others(crate::notify::JOBS, id);
    }

    /// Wake a worker (here or, with PostgreSQL, anywhere) for a newly queued job.
    pub fn job_queued(&self, id: &str) {
        self.queue_wake.notify_one();
        self.tell_others(crate::notify::QUEUE, id);
    }

    /// Stop job `id` wherever it runs (it also sees the flag at its next heartbeat).
    pub fn cancel_everywhere(&self, id: &str) {
        self.cancel_local(id);
        self.tell_others(crate::notify::CANCEL, id);
    }

    fn tell_others(&self, channel: &'static str, id: &str) {
        if let Some(tx) = &self.notify {
            let _ = tx.send((channel, id.to_string()));
        }
    }

    /// Flag a job running in this process as canceled (no-op if it runs elsewhere).
    pub fn cancel_local(&self, id: &str) {
        if let Ok(map) = self.running.lock() {
            if let Some(p) = map.get(id) {
                p.cancel();
            }
        }
    }
}
