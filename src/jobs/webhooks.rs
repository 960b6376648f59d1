//! Webhook delivery (Standard Webhooks, <https://www.standardwebhooks.com>).
//!
//! Events are queued in the `webhook_deliveries` outbox by the transaction
//! that changed the job (see [`crate::db::webhooks`]); this task drains it.
//! Each POST carries `webhook-id` (the event id, stable across retries: the
//! receiver deduplicates on it), `webhook-timestamp` (unix seconds) and
//! `webhook-signature`: `v1,<base64 HMAC-SHA256 of "id.timestamp.body">`
//! keyed with the tenant's `whsec_` secret (two space-separated signatures
//! for a day after a rotation). Failures are retried with exponential
//! backoff and jitter until the event is `--webhook-give-up-secs` old
//! (default 25 h); then the delivery, and the job's `webhook.status`, is
//! `failed`.

use std::time::Duration;

use base64::Engine;
use hmac::{Hmac, Mac};
use rand::Rng;
use serde_json::json;
use sha2::Sha256;

use crate::db::{self, now_ms};
use crate::state::AppState;

/// The HMAC key of a `whsec_<base64>` secret (other strings are used as they are).
fn key_bytes(secret: &str) -> Vec<u8> {
    secret
        .strip_prefix("whsec_")
        .and_then(|b| base64::engine::general_purpose::STANDARD.decode(b).ok())
        .unwrap_or_else(|| secret.as_bytes().to_vec())
}

/// One `v1,<base64>` signature of `id.timestamp.body`.
pub fn sign(secret: &str, id: &str, timestamp: i64, body: &[u8]) -> String {
    let mut mac =
        Hmac::<Sha256>::new_from_slice(&key_bytes(secret)).expect("HMAC takes keys of any length");
    mac.update(id.as_bytes());
    mac.update(b".");
    mac.update(timestamp.to_string().as_bytes());
    mac.update(b".");
    mac.update(body);
    format!(
        "v1,{}",
        base64::engine::general_purpose::STANDARD.encode(mac.finalize().into_bytes())
    )
}

/// The delay before retry number `attempts` (1 = the first retry): the base
/// doubled per attempt, capped, then drawn uniformly from its upper half so
/// that receivers coming back are not hit by every sender at once.
pub fn backoff(attempts: i64, base: Duration, max: Duration, rng: &mut impl Rng) -> Duration {
    let exp = (attempts - 1).clamp(0, 30) as u32;
    let full = base.saturating_mul(1u32 << exp.min(31)).min(max);
    let half = full / 2;
    half + Duration::from_nanos(rng.gen_range(0..=(full - half).as_nanos() as u64))
}

/// Wake the sender (a delivery was queued in this process).
pub fn wake(state: &AppState) {
    state.webhook_wake.notify_one();
}

/// Deliver due webhooks forever. Each delivery runs in its own task with a
/// timeout, so a hanging receiver blocks neither workers nor other deliveries.
pub async fn deliver_forever(state: AppState) {
    loop {
        // A 'sending' row whose deadline passed belongs to a process that died mid-send.
        // SKIP LOCKED keeps two processes from taking the same deliveries.
        let sql = format!(
            "UPDATE webhook_deliveries SET status = 'sending', next_attempt_at = $1 + 60000
             WHERE id IN (SELECT id FROM webhook_deliveries
                          WHERE status IN ('pending', 'sending') AND next_attempt_at <= $1 LIMIT 32{})
             RETURNING id, job_id, url, payload, attempts, created_at, event_id, event_type, tenant_id",
            crate::db::skip_locked(&state.db)
        );
        let due: Vec<Due> = sqlx::query_as(&sql)
            .bind(now_ms())
            .fetch_all(&state.db)
            .await
            .unwrap_or_default();
        for d in due {
            let state = state.clone();
            tokio::spawn(async move { deliver_one(&state, d).await });
        }
        tokio::select! {
            _ = state.webhook_wake.notified() => {}
            _ = tokio::time::sleep(Duration::from_millis(250)) => {}
        }
    }
}

#[derive(Debug, sqlx::FromRow)]
struct Due {
    id: i64,
    job_id: String,
    url: String,
    payload: String,
    attempts: i64,
    created_at: i64,
    event_id: Option<String>,
    event_type: Option<String>,
    tenant_id: Option<String>,
}

/// POST `body` to `url`, connecting only to checked addresses.
async fn post(
    state: &AppState,
    url: &str,
    headers: [(&'static str, String); 3],
    body: String,
) -> Result<(), String> {
    let parsed = reqwest::Url::parse(url).map_err(|e| format!("invalid URL: {e}"))?;
    let addrs =
        crate::ssrf::resolve_checked(&parsed, state.settings.allow_private_webhooks).await?;
    let mut client = reqwest::Client::builder()
        .timeout(Duration::from_secs(10))
        .redirect(reqwest::redirect::Policy::none());
    if let Some(host) = parsed.host_str() {
        client = client.resolve_to_addrs(host, &addrs);
    }
    let client = client.build().map_err(|e| e.to_string())?;
    let mut req = client
        .post(parsed)
        .header("content-type", "application/json")
        .header("user-agent", "vsynth-webhooks/1");
    for (k, v) in headers {
        req = req.header(k, v);
    }
    match req.body(body).send().await {
        Ok(r) if r.status().is_success() => Ok(()),
        Ok(r) => Err(format!("the receiver answered {}", r.status())),
        Err(e) => Err(e.to_string()),
    }
}

async fn deliver_one(state: &AppState, d: Due) {
    let event_id = d
        .event_id
        .clone()
        .unwrap_or_else(|| format!("evt_legacy_{}", d.id));
    let tenant = match &d.tenant_id {
        Some(t) => Some(t.clone()),
        None => db::jobs::get_any(&state.db, &d.job_id)
            .await
            .ok()
            .flatten()
            .map(|j| j.tenant_id),
    };
    let secrets = match &tenant {
        Some(t) => db::webhooks::signing_secrets(&state.db, t).await,
        None => Ok(Vec::new()),
    };
    let result = match secrets {
        Err(e) => Err(format!("reading the signing secret: {e}")),
        Ok(s) if s.is_empty() => Err("the job's tenant no longer exists".to_string()),
        Ok(secrets) => {
            let ts = now_ms() / 1000;
            let signature = secrets
                .iter()
                .map(|s| sign(s, &event_id, ts, d.payload.as_bytes()))
                .collect::<Vec<_>>()
                .join(" ");
            let headers = [
                ("webhook-id", event_id.clone()),
                ("webhook-timestamp", ts.to_string()),
                ("webhook-signature", signature),
            ];
            // DNS, connect and answer together: well inside the 60 s claim.
            tokio::time::timeout(
                Duration::from_secs(30),
                post(state, &d.url, headers, d.payload.clone()),
            )
            .await
            .unwrap_or_else(|_| Err("no answer within 30 s".to_string()))
        }
    };
    let attempts = d.attempts + 1;
    let s = &state.settings;
    let give_up_at = d.created_at + s.webhook_give_up.as_millis() as i64;
    let (status, next) = match &result {
        Ok(()) => ("delivered", now_ms()),
        Err(_) => {
            let delay = backoff(
                attempts,
                s.webhook_retry_base,
                s.webhook_retry_max,
                &mut rand::thread_rng(),
            );
            let next = now_ms() + delay.as_millis() as i64;
            if next > give_up_at {
                ("failed", now_ms())
            } else {
                ("pending", next)
            }
        }
    };
    let error = result.err();
    if let Some(e) = &error {
        tracing::info!(event = %event_id, job = %d.job_id, attempts, status, error = %e, "webhook attempt failed");
    }
    let r = sqlx::query(
        "UPDATE webhook_deliveries SET status = $1, attempts = $2, next_attempt_at = $3, last_error = $4 WHERE id = $5",
    )
    .bind(status)
    .bind(attempts)
    .bind(next)
    .bind(&error)
    .bind(d.id)
    .execute(&state.db)
    .await;
    if let Err(e) = r {
        tracing::warn!(error = %e, "recording a webhook attempt failed");
    }
    if d.event_type.as_deref() == Some("completed") {
        let job_state = json!({
            "status": if status == "delivered" || status == "failed" { status } else { "pending" },
            "attempts": attempts,
            "last_error": error,
            "event_id": event_id,
        });
        if db::webhooks::record_on_job(&state.db, &d.job_id, &job_state)
            .await
            .is_ok()
        {
            state.job_changed(&d.job_id);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_signature_matches_the_standard_webhooks_example() {
        // The example of the Standard Webhooks specification.
        let sig = sign(
            "whsec_MfKQ9r8GKYqrTwjUPD8ILPZIo2LaLaSw",
            "msg_p5jXN8AQM9LWM0D4loKWxJek",
            1614265330,
            br#"{"test": 2432232314}"#,
        );
        assert_eq!(sig, "v1,g0hM9SsE+OTPJTGt/tmIKtSyZlE3uFJELVlNIOLJ1OE=");
    }

    #[test]
    fn a_signature_changes_with_id_timestamp_body_and_secret() {
        let a = sign("whsec_c2VjcmV0", "evt_1", 1, b"{}");
        assert_ne!(a, sign("whsec_c2VjcmV0", "evt_2", 1, b"{}"));
        assert_ne!(a, sign("whsec_c2VjcmV0", "evt_1", 2, b"{}"));
        assert_ne!(a, sign("whsec_c2VjcmV0", "evt_1", 1, b"{ }"));
        assert_ne!(a, sign("whsec_b3RoZXI=", "evt_1", 1, b"{}"));
    }

    #[test]
    fn backoff_doubles_with_jitter_and_stays_under_the_cap() {
        let mut rng = rand::thread_rng();
        let (base, max) = (Duration::from_secs(5), Duration::from_secs(1800));
        for attempt in 1..40 {
            let full = (base * 2u32.pow((attempt as u32 - 1).min(20))).min(max);
            let d = backoff(attempt, base, max, &mut rng);
            assert!(d >= full / 2 && d <= full, "attempt {attempt}: {d:?}");
        }
    }

    #[test]
    fn the_default_schedule_retries_for_a_day_without_hammering() {
        // Defaults: first retry after 5 s, at most 30 min apart, give up at 25 h.
        let mut rng = rand::thread_rng();
        let (base, max) = (Duration::from_secs(5), Duration::from_secs(1800));
        let (mut t, mut attempts) = (Duration::ZERO, 0);
        while t < Duration::from_secs(24 * 3600) {
            attempts += 1;
            t += backoff(attempts, base, max, &mut rng);
        }
        // Half-capped intervals at worst: ~100 attempts; full ones: ~55.
        assert!(
            (40..=110).contains(&attempts),
            "{attempts} attempts in 24 h"
        );
    }
}
