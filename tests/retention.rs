//! Retention: deleting finished jobs, the output TTL, and storage quotas
//! that count job outputs.

mod common;

use std::time::{Duration, Instant};

use common::*;
use serde_json::{json, Value};
use vsynth_core::video::OutputFormat;

async fn delete(t: &TestServer, id: &str) -> (u16, Value) {
    let r = t
        .client
        .delete(t.url(&format!("/v1/jobs/{id}")))
        .header("authorization", t.auth())
        .send()
        .await
        .unwrap();
    let s = r.status().as_u16();
    let text = r.text().await.unwrap();
    (s, serde_json::from_str(&text).unwrap_or(Value::Null))
}

#[tokio::test]
async fn a_deleted_job_is_gone_and_its_output_blobs_are_collected() {
    let t = TestServer::start_with(&["--workers", "1"]);
    let (_, asset) = t.upload_scene(32, 32, 5, OutputFormat::Zip).await;
    let aid = asset["id"].as_str().unwrap();
    let job = t.run_ok(median_job(aid), Duration::from_secs(60)).await;
    let id = job["id"].as_str().unwrap();
    let out = output_url(&job, "background");
    assert_eq!(t.get(&out).send().await.unwrap().status(), 200);

    // A job that has not finished cannot be deleted.
    let (_, busy) = t
        .submit(json!({"kind": "media.transcode", "inputs": {"video": aid},
                       "params": {"format": "zip", "width": 1280}}))
        .await;
    let busy_id = busy["id"].as_str().unwrap();
    let (s, p) = delete(&t, busy_id).await;
    assert_eq!(s, 409, "{p}");
    t.post(&format!("/v1/jobs/{busy_id}/cancel"))
        .send()
        .await
        .unwrap();

    let (s, _) = delete(&t, id).await;
    assert_eq!(s, 204);
    assert_eq!(
        t.get(&format!("/v1/jobs/{id}"))
            .send()
            .await
            .unwrap()
            .status(),
        404
    );
    assert_eq!(t.get(&out).send().await.unwrap().status(), 404);
    let (s, p) = delete(&t, id).await;
    assert_eq!((s, problem_type(&p)), (404, "not-found"), "{p}");

    // The output blob is now unreferenced: the collector removes it, and
    // keeps the asset's.
    t.wait_done(busy_id, Duration::from_secs(30)).await;
    let report: Value =
        serde_json::from_str(&t.cli(&["gc", "--grace-secs", "0"])).expect("a JSON report");
    assert!(report["deleted"].as_u64().unwrap() >= 1, "{report}");
    let again = t.run_ok(median_job(aid), Duration::from_secs(60)).await;
    assert_eq!(again["status"], "succeeded");
}

#[tokio::test]
async fn outputs_past_the_ttl_are_removed_and_the_job_says_when() {
    let t = TestServer::start_with(&["--output-ttl", "3s"]);
    let (_, asset) = t.upload_scene(32, 32, 5, OutputFormat::Zip).await;
    let job = t
        .run_ok(
            median_job(asset["id"].as_str().unwrap()),
            Duration::from_secs(60),
        )
        .await;
    let id = job["id"].as_str().unwrap();
    let out = output_url(&job, "background");
    assert!(job.get("outputs_expired_at").is_none(), "{job}");
    let deadline = Instant::now() + Duration::from_secs(20);
    let j = loop {
        let j = t.get_json(&format!("/v1/jobs/{id}")).await;
        if j.get("outputs_expired_at").is_some() {
            break j;
        }
        assert!(Instant::now() < deadline, "outputs never expired: {j}");
        tokio::time::sleep(Duration::from_millis(250)).await;
    };
    assert_eq!(j["status"], "succeeded");
    assert!(j["outputs"].as_array().unwrap().is_empty(), "{j}");
    assert_eq!(t.get(&out).send().await.unwrap().status(), 404);
}

#[tokio::test]
async fn job_outputs_count_against_the_storage_quota_until_the_job_is_deleted() {
    let mut t = TestServer::start();
    let (_, asset) = t.upload_scene(32, 32, 5, OutputFormat::Zip).await;
    let asset_bytes = asset["bytes"].as_u64().unwrap();
    let job = t
        .run_ok(
            median_job(asset["id"].as_str().unwrap()),
            Duration::from_secs(60),
        )
        .await;
    let output_bytes: u64 = job["outputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["bytes"].as_u64().unwrap())
        .sum();
    assert!(output_bytes > 0);
    // Room for one more copy of the asset only without the outputs.
    let quota = (2 * asset_bytes + output_bytes - 1).to_string();
    t.restart(&["--tenant-max-storage-bytes", &quota]);
    let clip = t.dir.path().join("clip.zip");
    let r = t.upload(&clip, "application/zip").await;
    assert_eq!(r.status(), 507, "{}", r.text().await.unwrap());
    let (s, _) = delete(&t, job["id"].as_str().unwrap()).await;
    assert_eq!(s, 204);
    let r = t.upload(&clip, "application/zip").await;
    assert_eq!(r.status(), 201, "{}", r.text().await.unwrap());
}
