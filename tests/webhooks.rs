//! Webhooks users can rely on: every terminal path notifies, signed the
//! Standard Webhooks way with the tenant's secret; a receiver that is down
//! for a while gets every event afterwards, exactly once per event id; a
//! receiver that never comes back leaves a `failed` status on the job; private
//! destinations and unknown events are refused naming the field.

mod common;

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use base64::Engine;
use common::*;
use hmac::{Hmac, Mac};
use serde_json::{json, Value};
use vsynth_core::video::OutputFormat;

/// One accepted delivery: (webhook-id, webhook-timestamp, webhook-signature, body).
type Delivery = (String, String, String, String);

/// A receiver on 127.0.0.1 that answers 503 while `down`, else records and accepts.
struct Receiver {
    url: String,
    down: Arc<AtomicBool>,
    attempts: Arc<AtomicUsize>,
    accepted: Arc<Mutex<Vec<Delivery>>>,
}

impl Receiver {
    async fn start(down: bool) -> Self {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let port = listener.local_addr().unwrap().port();
        let down = Arc::new(AtomicBool::new(down));
        let attempts = Arc::new(AtomicUsize::new(0));
        let accepted = Arc::new(Mutex::new(Vec::new()));
        let app = axum::Router::new().route(
            "/hook",
            axum::routing::post({
                let (down, attempts, accepted) = (down.clone(), attempts.clone(), accepted.clone());
                move |headers: axum::http::HeaderMap, body: String| {
                    attempts.fetch_add(1, Ordering::SeqCst);
                    let h = |k: &str| {
                        headers
                            .get(k)
                            .map(|v| v.to_str().unwrap().to_string())
                            .unwrap_or_default()
                    };
                    let (down, accepted) = (down.clone(), accepted.clone());
                    let d = (
                        h("webhook-id"),
                        h("webhook-timestamp"),
                        h("webhook-signature"),
                        body,
                    );
                    async move {
                        if down.load(Ordering::SeqCst) {
                            return axum::http::StatusCode::SERVICE_UNAVAILABLE;
                        }
                        accepted.lock().unwrap().push(d);
                        axum::http::StatusCode::NO_CONTENT
                    }
                }
            }),
        );
        tokio::spawn(async move { axum::serve(listener, app).await.unwrap() });
        Self {
            url: format!("http://127.0.0.1:{port}/hook"),
            down,
            attempts,
            accepted,
        }
    }

    fn accepted(&self) -> Vec<Delivery> {
        self.accepted.lock().unwrap().clone()
    }

    /// Wait until deliveries for every (job id, event type) in `want` were accepted.
    async fn wait_for(&self, want: &[(String, &str)], timeout: Duration) -> Vec<Delivery> {
        let deadline = Instant::now() + timeout;
        loop {
            let got = self.accepted();
            let seen: Vec<(String, String)> = got
                .iter()
                .map(|(_, _, _, body)| {
                    let v: Value = serde_json::from_str(body).unwrap();
                    (
                        v["data"]["id"].as_str().unwrap().to_string(),
                        v["type"].as_str().unwrap().to_string(),
                    )
                })
                .collect();
            let missing: Vec<_> = want
                .iter()
                .filter(|(id, ty)| !seen.iter().any(|(i, t)| i == id && t == ty))
                .collect();
            if missing.is_empty() {
                return got;
            }
            assert!(
                Instant::now() < deadline,
                "missing webhooks {missing:?}; got {seen:?}"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
}

/// Check a Standard Webhooks signature header against `secret`.
fn verifies(secret: &str, (id, ts, sig, body): &Delivery) -> bool {
    let key = base64::engine::general_purpose::STANDARD
        .decode(secret.strip_prefix("whsec_").expect("a whsec_ secret"))
        .unwrap();
    let mut mac = Hmac::<sha2::Sha256>::new_from_slice(&key).unwrap();
    mac.update(format!("{id}.{ts}.{body}").as_bytes());
    let expected = format!(
        "v1,{}",
        base64::engine::general_purpose::STANDARD.encode(mac.finalize().into_bytes())
    );
    sig.split(' ').any(|s| s == expected)
}

fn slow_job(asset: &str, hook: &str) -> Value {
    json!({"kind": "media.transcode", "inputs": {"video": asset},
           "params": {"format": "zip", "width": 1280},
           "webhook_url": hook, "webhook_events": ["started", "completed"]})
}

const FAST_RETRIES: [&str; 7] = [
    "--allow-private-webhooks",
    "--webhook-retry-base-ms",
    "100",
    "--webhook-retry-max-ms",
    "400",
    "--workers",
    "1",
];

#[tokio::test]
async fn every_terminal_path_is_delivered_once_per_event_after_a_receiver_outage() {
    let rx = Receiver::start(true).await;
    let mut args: Vec<&str> = FAST_RETRIES.to_vec();
    args.extend(["--max-attempts", "1", "--lease-secs", "2"]);
    let mut t = TestServer::start_with(&args);
    let secret = t
        .cli(&["keys", "webhook-secret", "--tenant", "default"])
        .trim()
        .to_string();
    assert!(secret.starts_with("whsec_"), "{secret}");
    let (_, asset) = t.upload_scene(160, 120, 60, OutputFormat::Y4m).await;
    let aid = asset["id"].as_str().unwrap().to_string();

    // Canceled while running, and canceled while queued behind it.
    let (_, running) = t.submit(slow_job(&aid, &rx.url)).await;
    let (_, queued) = t.submit(slow_job(&aid, &rx.url)).await;
    let (run_id, queued_id) = (
        running["id"].as_str().unwrap().to_string(),
        queued["id"].as_str().unwrap().to_string(),
    );
    t.wait_running(&run_id, Duration::from_secs(30)).await;
    for id in [&queued_id, &run_id] {
        let r = t
            .post(&format!("/v1/jobs/{id}/cancel"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 202);
    }
    for id in [&queued_id, &run_id] {
        let j = t.wait_done(id, Duration::from_secs(30)).await;
        assert_eq!(j["status"], "canceled", "{j}");
        assert_eq!(j["webhook"]["status"], "pending", "{j}");
    }

    // Its worker dies: failed as worker-lost when the server comes back,
    // which also shows that queued deliveries survive the restart.
    let (_, lost) = t.submit(slow_job(&aid, &rx.url)).await;
    let lost_id = lost["id"].as_str().unwrap().to_string();
    t.wait_running(&lost_id, Duration::from_secs(30)).await;
    let mut restart_args = args.clone();
    restart_args.extend(["--max-runtime", "media.transcode=0.3"]);
    t.restart(&restart_args);
    let j = t.wait_done(&lost_id, Duration::from_secs(30)).await;
    assert_eq!(problem_type(&j["error"]), "worker-lost", "{j}");

    // Timed out, and succeeded.
    let (_, slow) = t.submit(slow_job(&aid, &rx.url)).await;
    let slow_id = slow["id"].as_str().unwrap().to_string();
    let j = t.wait_done(&slow_id, Duration::from_secs(30)).await;
    assert_eq!(problem_type(&j["error"]), "timed-out", "{j}");
    let mut ok = median_job(&aid);
    ok["webhook_url"] = json!(rx.url);
    let (_, ok) = t.submit(ok).await;
    let ok_id = ok["id"].as_str().unwrap().to_string();
    let j = t.wait_done(&ok_id, Duration::from_secs(60)).await;
    assert_eq!(j["status"], "succeeded", "{j}");

    // The receiver was down throughout; now it is up.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let failed_attempts = rx.attempts.load(Ordering::SeqCst);
    assert!(
        failed_attempts >= 6,
        "attempts were made while down: {failed_attempts}"
    );
    assert!(rx.accepted().is_empty());
    rx.down.store(false, Ordering::SeqCst);

    let completed = |id: &String| (id.clone(), "job.completed");
    let started = |id: &String| (id.clone(), "job.started");
    let want = vec![
        started(&run_id),
        completed(&run_id),
        completed(&queued_id),
        started(&lost_id),
        completed(&lost_id),
        started(&slow_id),
        completed(&slow_id),
        completed(&ok_id),
    ];
    rx.wait_for(&want, Duration::from_secs(30)).await;
    // Nothing arrives twice, even after a while.
    tokio::time::sleep(Duration::from_secs(2)).await;
    let got = rx.accepted();
    let mut per_id: BTreeMap<String, usize> = BTreeMap::new();
    for d in &got {
        *per_id.entry(d.0.clone()).or_default() += 1;
        assert!(verifies(&secret, d), "bad signature on {d:?}");
        assert!(d.0.starts_with("evt_"), "{d:?}");
    }
    assert!(per_id.values().all(|n| *n == 1), "duplicates: {per_id:?}");
    assert_eq!(
        got.len(),
        want.len(),
        "exactly the expected events: {got:?}"
    );
    // The success event carries the finished job; the queued-cancel one its status.
    for (_, _, _, body) in &got {
        let v: Value = serde_json::from_str(body).unwrap();
        if v["type"] == "job.completed" && v["data"]["id"] == ok_id.as_str() {
            assert_eq!(v["data"]["status"], "succeeded");
            assert!(!v["data"]["outputs"].as_array().unwrap().is_empty());
        }
        if v["data"]["id"] == queued_id.as_str() {
            assert_eq!(v["data"]["status"], "canceled");
        }
    }
    // Every job shows its completed event as delivered.
    for id in [&run_id, &queued_id, &lost_id, &slow_id, &ok_id] {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let j = t.get_json(&format!("/v1/jobs/{id}")).await;
            if j["webhook"]["status"] == "delivered" {
                assert!(j["webhook"]["attempts"].as_i64().unwrap() >= 2, "{j}");
                break;
            }
            assert!(Instant::now() < deadline, "not delivered: {j}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
}

#[tokio::test]
async fn a_receiver_that_never_recovers_leaves_a_failed_webhook_status_on_the_job() {
    let rx = Receiver::start(true).await;
    let mut args: Vec<&str> = FAST_RETRIES.to_vec();
    args.extend(["--webhook-give-up-secs", "2"]);
    let t = TestServer::start_with(&args);
    let (_, asset) = t.upload_scene(32, 32, 5, OutputFormat::Zip).await;
    let mut body = median_job(asset["id"].as_str().unwrap());
    body["webhook_url"] = json!(rx.url);
    let (_, job) = t.submit(body).await;
    let id = job["id"].as_str().unwrap();
    t.wait_done(id, Duration::from_secs(30)).await;
    let deadline = Instant::now() + Duration::from_secs(20);
    let j = loop {
        let j = t.get_json(&format!("/v1/jobs/{id}")).await;
        if j["webhook"]["status"] == "failed" {
            break j;
        }
        assert!(Instant::now() < deadline, "never gave up: {j}");
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    assert!(j["webhook"]["attempts"].as_i64().unwrap() >= 3, "{j}");
    assert!(
        j["webhook"]["last_error"].as_str().unwrap().contains("503"),
        "{j}"
    );
    // Given up means given up: no more attempts.
    let n = rx.attempts.load(Ordering::SeqCst);
    tokio::time::sleep(Duration::from_secs(1)).await;
    assert_eq!(rx.attempts.load(Ordering::SeqCst), n);
}

#[tokio::test]
async fn after_a_rotation_deliveries_are_signed_with_the_new_and_the_old_secret() {
    let rx = Receiver::start(false).await;
    let t = TestServer::start_with(&FAST_RETRIES);
    let old = t
        .cli(&["keys", "webhook-secret", "--tenant", "default"])
        .trim()
        .to_string();
    let new = t
        .cli(&["keys", "rotate-webhook-secret", "--tenant", "default"])
        .trim()
        .to_string();
    assert_ne!(old, new);
    let (_, asset) = t.upload_scene(32, 32, 5, OutputFormat::Zip).await;
    let mut body = median_job(asset["id"].as_str().unwrap());
    body["webhook_url"] = json!(rx.url);
    let (_, job) = t.submit(body).await;
    let id = job["id"].as_str().unwrap().to_string();
    let got = rx
        .wait_for(&[(id, "job.completed")], Duration::from_secs(30))
        .await;
    let d = &got[0];
    assert_eq!(d.2.split(' ').count(), 2, "two signatures: {}", d.2);
    assert!(verifies(&new, d) && verifies(&old, d));
    let ts: i64 = d.1.parse().unwrap();
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs() as i64;
    assert!((now - ts).abs() < 60, "timestamp {ts} vs now {now}");
}

#[tokio::test]
async fn private_webhook_urls_and_unknown_events_are_refused_naming_the_field() {
    let t = TestServer::start();
    let (_, asset) = t.upload_scene(32, 32, 5, OutputFormat::Zip).await;
    let aid = asset["id"].as_str().unwrap();
    for url in [
        "http://127.0.0.1:9/hook",
        "http://169.254.169.254/latest/meta-data",
        "http://[::1]/hook",
        "http://10.0.0.8/hook",
        "http://localhost/hook",
        "ftp://example.com/hook",
    ] {
        let mut body = median_job(aid);
        body["webhook_url"] = json!(url);
        let (s, p) = t.submit(body).await;
        assert_eq!(s, 422, "{url}: {p}");
        assert_eq!(p["field"], "webhook_url", "{url}: {p}");
    }
    // The older name `webhook` is checked the same way.
    let mut body = median_job(aid);
    body["webhook"] = json!("http://192.168.0.1/hook");
    let (s, p) = t.submit(body).await;
    assert_eq!((s, p["field"].as_str()), (422, Some("webhook_url")), "{p}");

    let mut body = median_job(aid);
    body["webhook_url"] = json!("https://93.184.215.14/hook");
    body["webhook_events"] = json!(["started", "finished"]);
    let (s, p) = t.submit(body).await;
    assert_eq!(s, 422, "{p}");
    assert_eq!(p["field"], "webhook_events[1]", "{p}");
    assert!(p["detail"].as_str().unwrap().contains("finished"), "{p}");
}

#[tokio::test]
async fn a_job_subscribed_to_progress_only_gets_a_few_progress_events() {
    let rx = Receiver::start(false).await;
    let t = TestServer::start_with(&FAST_RETRIES);
    let (_, asset) = t.upload_scene(160, 120, 60, OutputFormat::Y4m).await;
    let mut body = slow_job(asset["id"].as_str().unwrap(), &rx.url);
    body["webhook_events"] = json!(["progress"]);
    let (_, job) = t.submit(body).await;
    let id = job["id"].as_str().unwrap();
    let j = t.wait_done(id, Duration::from_secs(60)).await;
    assert_eq!(j["status"], "succeeded", "{j}");
    assert_eq!(j["webhook"]["status"], "none", "{j}");
    // Deliveries are queued before the job ends; give them a moment.
    tokio::time::sleep(Duration::from_secs(1)).await;
    let got = rx.accepted();
    assert!(!got.is_empty(), "no progress events");
    assert!(got.len() <= 10, "at most one per tenth: {}", got.len());
    let mut steps = Vec::new();
    for (_, _, _, body) in &got {
        let v: Value = serde_json::from_str(body).unwrap();
        assert_eq!(v["type"], "job.progress", "{v}");
        assert_eq!(v["data"]["status"], "running", "{v}");
        let f = v["data"]["progress"]["fraction"].as_f64().unwrap();
        steps.push((f * 10.0).floor() as i64);
    }
    steps.sort();
    steps.dedup();
    assert_eq!(steps.len(), got.len(), "one event per tenth: {steps:?}");
}
