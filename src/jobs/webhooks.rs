//! Webhook delivery: when a job with a `webhook` URL finishes, POST the job
//! resource there, signed with HMAC-SHA256, retried with exponential backoff.
//! Deliveries are stored, so they survive restarts.
//!
//! Header: `Vsynth-Signature: t=<unix seconds>,v1=<hex HMAC-SHA256(secret, "<t>.<body>")>`.

use std::time::Duration;

use hmac::{Hmac, Mac};
use sha2::Sha256;

use crate::db::{self, now_ms};
use crate::state::AppState;

const MAX_ATTEMPTS: i64 = 8;

pub fn sign(secret: &str, timestamp: i64, body: &[u8]) -> String {
    let mut mac =
        Hmac::<Sha256>::new_from_slice(secret.as_bytes()).expect("HMAC takes keys of any length");
    mac.update(timestamp.to_string().as_bytes());
    mac.update(b".");
    mac.update(body);
    format!(
        "t={timestamp},v1={}",
        hex::encode(mac.finalize().into_bytes())
    )
}

/// Queue a delivery of the job's current resource.
pub async fn enqueue(state: &AppState, job_id: &str) {
    let Ok(Some(job)) = db::jobs::get_any(&state.db, job_id).await else {
        return;
    };
    let Some(url) = job.webhook.clone() else {
        return;
    };
    let outputs = db::jobs::outputs(&state.db, job_id)
        .await
        .unwrap_or_default();
    let payload = serde_json::to_string(&job.view(&outputs)).unwrap_or_default();
    let r = sqlx::query(
        "INSERT INTO webhook_deliveries (job_id, url, payload, next_attempt_at, created_at) VALUES ($1, $2, $3, $4, $5)",
    )
    .bind(job_id)
    .bind(url)
    .bind(payload)
    .bind(now_ms())
    .bind(now_ms())
    .execute(&state.db)
    .await;
    if let Err(e) = r {
        tracing::warn!(error = %e, "queueing a webhook failed");
    }
    state.webhook_wake.notify_one();
}

/// Deliver due webhooks forever. Each delivery runs in its own task with a
/// timeout, so a hanging receiver blocks neither workers nor other deliveries.
pub async fn deliver_forever(state: AppState) {
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(10))
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap_or_default();
    loop {
        // A 'sending' row whose deadline passed belongs to a process that died mid-send.
        // SKIP LOCKED keeps two processes from taking the same deliveries.
        let sql = format!(
            "UPDATE webhook_deliveries SET status = 'sending', next_attempt_at = $1 + 60000
             WHERE id IN (SELECT id FROM webhook_deliveries
                          WHERE status IN ('pending', 'sending') AND next_attempt_at <= $1 LIMIT 32{})
             RETURNING id, url, payload, attempts",
            crate::db::skip_locked(&state.db)
        );
        let due: Vec<(i64, String, String, i64)> = sqlx::query_as(&sql)
            .bind(now_ms())
            .fetch_all(&state.db)
            .await
            .unwrap_or_default();
        for (id, url, payload, attempts) in due {
            let (state, client) = (state.clone(), client.clone());
            tokio::spawn(
                async move { deliver_one(&state, &client, id, &url, payload, attempts).await },
            );
        }
        tokio::select! {
            _ = state.webhook_wake.notified() => {}
            _ = tokio::time::sleep(Duration::from_millis(500)) => {}
        }
    }
}

async fn deliver_one(
    state: &AppState,
    client: &reqwest::Client,
    id: i64,
    url: &str,
    payload: String,
    attempts: i64,
) {
    let t = now_ms() / 1000;
    let sig = sign(&state.webhook_secret, t, payload.as_bytes());
    let result = client
        .post(url)
        .header("content-type", "application/json")
        .header("vsynth-signature", sig)
        .body(payload)
        .send()
        .await;
    let error = match result {
        Ok(r) if r.status().is_success() => None,
        Ok(r) => Some(format!("receiver answered {}", r.status())),
        Err(e) => Some(format!("{e}")),
    };
    let attempts = attempts + 1;
    let (status, next) = match &error {
        None => ("delivered", now_ms()),
        Some(_) if attempts >= MAX_ATTEMPTS => ("failed", now_ms()),
        // 1 s, 2 s, 4 s, ... capped at 10 minutes.
        Some(_) => (
            "pending",
            now_ms() + (1000i64 << (attempts - 1).min(20)).min(600_000),
        ),
    };
    let _ = sqlx::query(
        "UPDATE webhook_deliveries SET status = $1, attempts = $2, next_attempt_at = $3, last_error = $4 WHERE id = $5",
    )
    .bind(status)
    .bind(attempts)
    .bind(next)
    .bind(error)
    .bind(id)
    .execute(&state.db)
    .await;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signature_changes_with_body_timestamp_and_secret() {
        let a = sign("s", 1, b"{}");
        assert!(a.starts_with("t=1,v1="));
        assert_eq!(a.len(), "t=1,v1=".len() + 64);
        assert_ne!(a, sign("s", 2, b"{}"));
        assert_ne!(a, sign("s", 1, b"{ }"));
        assert_ne!(a, sign("t", 1, b"{}"));
    }
}
