//! Retention: the output TTL. Jobs that finished longer than `--output-ttl`
//! ago lose their outputs (the job record stays, with `outputs_expired_at`);
//! the blobs are then unreferenced and the garbage collector removes them.
//! Deleting a job (`DELETE /v1/jobs/{id}`) does the same at once.

use std::time::Duration;

use crate::db::{self, now_ms};
use crate::state::AppState;

/// How often the TTL is enforced: a quarter of it, between 1 s and 10 min.
pub fn sweep_interval(ttl: Duration) -> Duration {
    (ttl / 4).clamp(Duration::from_secs(1), Duration::from_secs(600))
}

/// Expire outputs older than `ttl` forever.
pub async fn expire_forever(state: AppState, ttl: Duration) {
    loop {
        let cutoff = now_ms() - ttl.as_millis() as i64;
        match db::jobs::expire_outputs(&state.db, cutoff).await {
            Ok(ids) if !ids.is_empty() => {
                tracing::info!(jobs = ids.len(), "removed outputs past the output TTL");
                for id in &ids {
                    state.job_changed(id);
                }
            }
            Ok(_) => {}
            Err(e) => tracing::warn!(error = %e, "expiring outputs failed"),
        }
        tokio::time::sleep(sweep_interval(ttl)).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sweep_runs_four_times_per_ttl_within_bounds() {
        assert_eq!(
            sweep_interval(Duration::from_secs(2)),
            Duration::from_secs(1)
        );
        assert_eq!(
            sweep_interval(Duration::from_secs(60)),
            Duration::from_secs(15)
        );
        assert_eq!(
            sweep_interval(Duration::from_secs(7 * 86400)),
            Duration::from_secs(600)
        );
    }
}
