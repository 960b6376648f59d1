//! Scheduling and admission, on whichever backend the test environment picks
//! (SQLite by default; PostgreSQL with `VSYNTH_TEST_DATABASE_URL`): fairness
//! across tenants, per-tenant quotas, maximum runtime per job kind, and the
//! memory budget checked at submission.

mod common;

use std::time::Duration;

use common::*;
use serde_json::{json, Value};
use vsynth_core::video::OutputFormat;

/// A transcode that takes a second or more on this machine.
fn slow_job(asset: &str) -> Value {
    json!({"kind": "media.transcode", "inputs": {"video": asset}, "params": {"format": "zip", "width": 1280}})
}

#[tokio::test]
async fn a_tenant_with_one_job_is_served_before_another_tenants_backlog() {
    let t = TestServer::start_with(&["--workers", "1"]);
    let busy = t.server.key.clone();
    let lone = t.create_key("lone");
    let (_, asset) = t.upload_scene(64, 48, 20, OutputFormat::Y4m).await;
    let aid = asset["id"].as_str().unwrap();
    // The lone tenant needs its own asset (assets are per tenant).
    let path = t.dir.path().join("clip.y4m");
    let r = t.upload_as(&lone, &path, "video/x-yuv4mpeg").await;
    assert_eq!(r.status(), 201);
    let lone_asset: Value = r.json().await.unwrap();

    let mut backlog = Vec::new();
    for _ in 0..6 {
        let (s, j) = t.submit_as(&busy, &slow_job(aid)).await;
        assert_eq!(s, 202, "{j}");
        backlog.push(j["id"].as_str().unwrap().to_string());
    }
    let (s, j) = t
        .submit_as(&lone, &slow_job(lone_asset["id"].as_str().unwrap()))
        .await;
    assert_eq!(s, 202, "{j}");
    let lone_id = j["id"].as_str().unwrap().to_string();

    // Wait as the lone tenant.
    let lone_job = t
        .wait_done_as(&lone, &lone_id, Duration::from_secs(120))
        .await;
    assert_eq!(lone_job["status"], "succeeded", "{lone_job}");
    eprintln!(
        "lone created {} started {}",
        lone_job["created_at"], lone_job["started_at"]
    );
    let mut started_before = 0;
    for id in &backlog {
        let j = t.wait_done(id, Duration::from_secs(120)).await;
        assert_eq!(j["status"], "succeeded", "{j}");
        eprintln!(
            "busy {} started {} finished {}",
            id, j["started_at"], j["finished_at"]
        );
        if j["started_at"].as_str() < lone_job["started_at"].as_str() {
            started_before += 1;
        }
    }
    // FIFO would run all six first; fair scheduling gives the lone tenant the
    // next free slot (at most the one or two jobs already claimed go first).
    assert!(
        started_before <= 2,
        "{started_before} of the busy tenant's jobs started before the lone tenant's"
    );
}

#[tokio::test]
async fn a_tenant_over_its_active_job_quota_gets_429_and_a_job_over_the_memory_budget_422() {
    let t = TestServer::start_with(&[
        "--workers",
        "1",
        "--tenant-max-active",
        "2",
        "--memory-budget-mb",
        "300",
    ]);
    let (_, small) = t.upload_scene(64, 48, 30, OutputFormat::Y4m).await;
    let sid = small["id"].as_str().unwrap();
    for _ in 0..2 {
        let (s, j) = t.submit(slow_job(sid)).await;
        assert_eq!(s, 202, "{j}");
    }
    let (s, p) = t.submit(slow_job(sid)).await;
    assert_eq!(s, 429, "{p}");
    assert_eq!(problem_type(&p), "too-many-requests");

    // 320×240×600 RGB frames ≈ 132 MiB + the 256 MiB working set > 300 MiB.
    let (_, big) = t.upload_scene(320, 240, 600, OutputFormat::Y4m).await;
    let (s, p) = t.submit(median_job(big["id"].as_str().unwrap())).await;
    assert_eq!(s, 422, "{p}");
    assert_eq!(problem_type(&p), "job-too-large");
    assert_eq!(p["field"], "inputs.video");
    assert!(p["detail"].as_str().unwrap().contains("MiB"), "{p}");
    let listed: Value = t.get_json("/v1/jobs").await;
    assert_eq!(listed["jobs"].as_array().unwrap().len(), 2, "{listed}");
}

#[tokio::test]
async fn a_job_running_past_its_kinds_maximum_runtime_fails_as_timed_out() {
    let t = TestServer::start_with(&["--workers", "1", "--max-runtime", "media.transcode=0.3"]);
    let (_, asset) = t.upload_scene(160, 120, 60, OutputFormat::Y4m).await;
    let (s, j) = t.submit(slow_job(asset["id"].as_str().unwrap())).await;
    assert_eq!(s, 202, "{j}");
    let job = t
        .wait_done(j["id"].as_str().unwrap(), Duration::from_secs(60))
        .await;
    assert_eq!(job["status"], "failed", "{job}");
    assert_eq!(problem_type(&job["error"]), "timed-out", "{job}");
    assert!(job["outputs"].as_array().unwrap().is_empty());
    // Other kinds keep their own limits: a median job still succeeds.
    let (_, small) = t.upload_scene(32, 32, 5, OutputFormat::Y4m).await;
    t.run_ok(
        median_job(small["id"].as_str().unwrap()),
        Duration::from_secs(60),
    )
    .await;
}
