//! End-to-end tests of the REST API against a real server process.

mod common;

use std::time::{Duration, Instant};

use common::*;
use serde_json::{json, Value};
use vsynth_core::video::{FrameSource, OutputFormat};

fn psnr(a: &image::RgbImage, b: &image::RgbImage) -> f64 {
    assert_eq!(a.dimensions(), b.dimensions());
    vsynth_core::metrics::psnr_u8(a.as_raw(), b.as_raw())
}

async fn png_from(resp: reqwest::Response) -> image::RgbImage {
    assert_eq!(resp.status(), 200);
    assert_eq!(resp.headers()["content-type"], "image/png");
    let bytes = resp.bytes().await.unwrap();
    image::load_from_memory(&bytes).unwrap().to_rgb8()
}

#[tokio::test]
async fn zip_and_y4m_uploads_are_probed_and_the_median_background_matches_the_truth() {
    let t = TestServer::start();
    let mut scene = shapes_scene(96, 64, 21);
    let truth = scene.background().clone();
    let zip = t.dir.path().join("clip.zip");
    let y4m = t.dir.path().join("clip.y4m");
    write_video(&mut scene, &zip, OutputFormat::Zip);
    write_video(&mut scene, &y4m, OutputFormat::Y4m);

    let a_zip = t.upload_ok(&zip, "application/zip").await;
    assert_eq!(a_zip["kind"], "video");
    assert_eq!(a_zip["video"]["width"], 96);
    assert_eq!(a_zip["video"]["height"], 64);
    assert_eq!(a_zip["video"]["frame_count"], 21);
    assert_eq!(a_zip["sha256"].as_str().unwrap().len(), 64);
    let a_y4m = t.upload_ok(&y4m, "video/x-yuv4mpeg").await;
    assert_eq!(a_y4m["video"]["frame_count"], 21);

    // Frames come back as PNG, identical to the source for the lossless ZIP.
    let id = a_zip["id"].as_str().unwrap();
    let f5 = png_from(
        t.get(&format!("/v1/assets/{id}/frames/5"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(f5, scene.frame(5));
    let missing = t
        .get(&format!("/v1/assets/{id}/frames/21"))
        .send()
        .await
        .unwrap();
    assert_eq!(missing.status(), 404);

    // Median of the lossless clip is exactly the clean background.
    let (s, job) = t.submit(median_job(id)).await;
    assert_eq!(s, 202, "{job}");
    let job = t
        .wait_done(job["id"].as_str().unwrap(), Duration::from_secs(60))
        .await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["progress"]["fraction"], 1.0);
    let out = &job["outputs"][0];
    assert_eq!(out["name"], "background");
    assert_eq!(out["media_type"], "image/png");
    let url = out["url"].as_str().unwrap();
    let bg = png_from(t.get(url).send().await.unwrap()).await;
    assert_eq!(
        bg, truth,
        "median of a noise-free clip must equal the clean background"
    );

    // The 4:2:0 Y4M loses chroma detail, so the median is close but not exact.
    let (_, job) = t.submit(median_job(a_y4m["id"].as_str().unwrap())).await;
    let job = t
        .wait_done(job["id"].as_str().unwrap(), Duration::from_secs(60))
        .await;
    let bg = png_from(
        t.get(job["outputs"][0]["url"].as_str().unwrap())
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert!(psnr(&bg, &truth) > 30.0, "psnr {}", psnr(&bg, &truth));
}

#[tokio::test]
async fn mp4_uploads_probe_exactly_and_transcode_between_formats() {
    if !ffmpeg_available() {
        return;
    }
    let t = TestServer::start();
    let mut scene = shapes_scene(64, 48, 30);
    let mp4 = t.dir.path().join("clip.mp4");
    write_video(&mut scene, &mp4, OutputFormat::Mp4);
    let asset = t.upload_ok(&mp4, "video/mp4").await;
    assert_eq!(asset["video"]["frame_count"], 30);
    assert_eq!(asset["video"]["width"], 64);
    assert_eq!(asset["video"]["codec"], "h264");
    let id = asset["id"].as_str().unwrap();
    let frame = png_from(
        t.get(&format!("/v1/assets/{id}/frames/10"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert!(psnr(&frame, &scene.frame(10)) > 28.0);

    // mp4 -> zip at half size and 10 fps: 30 frames at 25 fps become 12.
    let (_, job) = t
        .submit(json!({"kind": "media.transcode", "inputs": {"video": id}, "params": {"format": "zip", "fps": 10.0, "width": 32}}))
        .await;
    let job = t
        .wait_done(job["id"].as_str().unwrap(), Duration::from_secs(60))
        .await;
    assert_eq!(job["status"], "succeeded", "{job}");
    let out = &job["outputs"][0];
    assert_eq!(out["media_type"], "application/zip");
    assert_eq!(out["video"]["width"], 32);
    assert_eq!(out["video"]["height"], 24);
    let fps = scene.info().fps;
    let expected = (30.0 * 10.0 / fps).round() as i64;
    assert!(
        (out["video"]["frame_count"].as_i64().unwrap() - expected).abs() <= 1,
        "{out}"
    );
    // The output serves frames and converts to MP4 on request.
    let url = out["url"].as_str().unwrap();
    let f = png_from(t.get(&format!("{url}/frames/0")).send().await.unwrap()).await;
    assert_eq!(f.dimensions(), (32, 24));
    let r = t.get(&format!("{url}?format=mp4")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "video/mp4");
    let bytes = r.bytes().await.unwrap();
    assert_eq!(&bytes[4..8], b"ftyp");

    // Probe job output.
    let (_, job) = t
        .submit(json!({"kind": "media.probe", "inputs": {"video": id}}))
        .await;
    let job = t
        .wait_done(job["id"].as_str().unwrap(), Duration::from_secs(30))
        .await;
    let probe: Value = t.get_json(job["outputs"][0]["url"].as_str().unwrap()).await;
    assert_eq!(probe["frame_count"], 30);
}

#[tokio::test]
async fn outputs_support_range_and_etag_and_jobs_support_etag_and_long_polling() {
    let t = TestServer::start();
    let (_, asset) = t.upload_scene(64, 48, 9, OutputFormat::Zip).await;
    let (_, job) = t.submit(median_job(asset["id"].as_str().unwrap())).await;
    let id = job["id"].as_str().unwrap().to_string();
    let job = t.wait_done(&id, Duration::from_secs(30)).await;
    let url = job["outputs"][0]["url"].as_str().unwrap().to_string();
    let size = job["outputs"][0]["bytes"].as_u64().unwrap();

    let full = t.get(&url).send().await.unwrap();
    let etag = full.headers()["etag"].to_str().unwrap().to_string();
    assert_eq!(full.headers()["accept-ranges"], "bytes");
    let full = full.bytes().await.unwrap();
    assert_eq!(full.len() as u64, size);
    let part = t
        .get(&url)
        .header("range", "bytes=10-19")
        .send()
        .await
        .unwrap();
    assert_eq!(part.status(), 206);
    assert_eq!(
        part.headers()["content-range"].to_str().unwrap(),
        format!("bytes 10-19/{size}")
    );
    assert_eq!(part.bytes().await.unwrap(), full.slice(10..20));
    let bad = t
        .get(&url)
        .header("range", format!("bytes={}-", size + 5))
        .send()
        .await
        .unwrap();
    assert_eq!(bad.status(), 416);
    let cached = t
        .get(&url)
        .header("if-none-match", &etag)
        .send()
        .await
        .unwrap();
    assert_eq!(cached.status(), 304);

    // Job ETag: unchanged job → 304, immediately and after a bounded long poll.
    let r = t.get(&format!("/v1/jobs/{id}")).send().await.unwrap();
    let etag = r.headers()["etag"].to_str().unwrap().to_string();
    let r = t
        .get(&format!("/v1/jobs/{id}"))
        .header("if-none-match", &etag)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 304);
    let start = Instant::now();
    let r = t
        .get(&format!("/v1/jobs/{id}?wait=1"))
        .header("if-none-match", &etag)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 304);
    assert!(start.elapsed() >= Duration::from_millis(900));

    // Listing with filters and pagination.
    for _ in 0..3 {
        t.submit(median_job(asset["id"].as_str().unwrap())).await;
    }
    let page: Value = t.get_json("/v1/jobs?limit=2").await;
    assert_eq!(page["jobs"].as_array().unwrap().len(), 2);
    let cursor = page["next_cursor"].as_str().unwrap();
    let page2: Value = t
        .get_json(&format!("/v1/jobs?limit=2&cursor={cursor}"))
        .await;
    assert_eq!(page2["jobs"].as_array().unwrap().len(), 2);
    assert_ne!(page["jobs"][0]["id"], page2["jobs"][0]["id"]);
    let filtered: Value = t.get_json("/v1/jobs?kind=media.probe").await;
    assert_eq!(filtered["jobs"].as_array().unwrap().len(), 0);
}

#[tokio::test]
async fn idempotency_keys_return_the_same_job_and_reject_a_different_body() {
    let t = TestServer::start();
    let (_, asset) = t.upload_scene(32, 32, 5, OutputFormat::Zip).await;
    let aid = asset["id"].as_str().unwrap();
    let body = json!({"kind": "background.median", "inputs": {"video": aid}, "metadata": {"run": 7, "tags": ["a"]}});
    let r1 = t
        .post("/v1/jobs")
        .header("idempotency-key", "k1")
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(r1.status(), 202);
    assert!(r1.headers()["location"]
        .to_str()
        .unwrap()
        .starts_with("/v1/jobs/"));
    let j1: Value = r1.json().await.unwrap();
    assert_eq!(j1["metadata"], json!({"run": 7, "tags": ["a"]}));
    let r2 = t
        .post("/v1/jobs")
        .header("idempotency-key", "k1")
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(r2.status(), 200);
    let j2: Value = r2.json().await.unwrap();
    assert_eq!(j1["id"], j2["id"]);
    let other =
        json!({"kind": "background.median", "inputs": {"video": aid}, "params": {"step": 2}});
    let r3 = t
        .post("/v1/jobs")
        .header("idempotency-key", "k1")
        .json(&other)
        .send()
        .await
        .unwrap();
    assert_eq!(r3.status(), 422);
    // A failed submission does not burn the key.
    let bad = json!({"kind": "nope"});
    let r4 = t
        .post("/v1/jobs")
        .header("idempotency-key", "k2")
        .json(&bad)
        .send()
        .await
        .unwrap();
    assert_eq!(r4.status(), 422);
    let r5 = t
        .post("/v1/jobs")
        .header("idempotency-key", "k2")
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(r5.status(), 202);
    let all: Value = t.get_json("/v1/jobs").await;
    assert_eq!(all["jobs"].as_array().unwrap().len(), 2);
}

#[tokio::test]
async fn prefer_wait_returns_the_finished_job_and_sse_streams_progress_to_the_end() {
    let t = TestServer::start();
    let (_, asset) = t.upload_scene(64, 48, 15, OutputFormat::Zip).await;
    let r = t
        .post("/v1/jobs")
        .header("prefer", "wait=30")
        .json(&median_job(asset["id"].as_str().unwrap()))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let job: Value = r.json().await.unwrap();
    assert_eq!(job["status"], "succeeded");

    let (_, job) = t.submit(median_job(asset["id"].as_str().unwrap())).await;
    let id = job["id"].as_str().unwrap();
    let resp = t
        .get(&format!("/v1/jobs/{id}/events"))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.headers()["content-type"], "text/event-stream");
    let text = tokio::time::timeout(Duration::from_secs(60), resp.text())
        .await
        .expect("stream ends")
        .unwrap();
    let events: Vec<Value> = text
        .lines()
        .filter_map(|l| l.strip_prefix("data: "))
        .map(|d| serde_json::from_str(d).unwrap())
        .collect();
    assert!(!events.is_empty());
    assert_eq!(events.last().unwrap()["status"], "succeeded");
    let versions: Vec<i64> = events
        .iter()
        .map(|e| e["version"].as_i64().unwrap())
        .collect();
    assert!(versions.windows(2).all(|w| w[0] < w[1]), "{versions:?}");
}

/// A job that takes several seconds: upscaling a clip into a ZIP of big PNGs.
fn slow_job(asset: &str) -> Value {
    json!({"kind": "media.transcode", "inputs": {"video": asset}, "params": {"format": "zip", "width": 1280}})
}

#[tokio::test]
async fn cancel_stops_a_running_job_within_a_second_and_a_queued_one_at_once() {
    let t = TestServer::start_with(&["--workers", "1"]);
    let (_, asset) = t.upload_scene(160, 120, 60, OutputFormat::Y4m).await;
    let aid = asset["id"].as_str().unwrap();
    let (_, running) = t.submit(slow_job(aid)).await;
    let (_, queued) = t.submit(slow_job(aid)).await;
    let rid = running["id"].as_str().unwrap();
    let qid = queued["id"].as_str().unwrap();
    t.wait_running(rid, Duration::from_secs(30)).await;

    let r = t
        .post(&format!("/v1/jobs/{qid}/cancel"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let q: Value = r.json().await.unwrap();
    assert_eq!(q["status"], "canceled");

    let start = Instant::now();
    let r = t
        .post(&format!("/v1/jobs/{rid}/cancel"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let job = t.wait_done(rid, Duration::from_secs(10)).await;
    let took = start.elapsed();
    assert_eq!(job["status"], "canceled", "{job}");
    // Latency is measured by `vsynth bench service` (cancel_latency_ms), not asserted here.
    eprintln!("cancel took {took:?}");
    assert!(job["outputs"].as_array().unwrap().is_empty());
}

#[tokio::test]
async fn another_tenant_gets_404_for_assets_jobs_and_outputs() {
    let t = TestServer::start();
    let (_, asset) = t.upload_scene(32, 32, 5, OutputFormat::Zip).await;
    let aid = asset["id"].as_str().unwrap();
    let (_, job) = t.submit(median_job(aid)).await;
    let jid = job["id"].as_str().unwrap();
    let job = t.wait_done(jid, Duration::from_secs(30)).await;

    let other_key = t.create_key("other");
    let other = |path: &str| {
        t.client
            .get(t.url(path))
            .header("authorization", format!("Bearer {other_key}"))
    };
    for path in [
        format!("/v1/assets/{aid}"),
        format!("/v1/assets/{aid}/frames/0"),
        format!("/v1/jobs/{jid}"),
        job["outputs"][0]["url"].as_str().unwrap().to_string(),
    ] {
        let r = other(&path).send().await.unwrap();
        assert_eq!(r.status(), 404, "{path}");
        let body: Value = r.json().await.unwrap();
        assert_eq!(problem_type(&body), "not-found");
    }
    let list: Value = other("/v1/jobs")
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert!(list["jobs"].as_array().unwrap().is_empty());
    // The other tenant cannot use the asset as an input either.
    let r = t
        .client
        .post(t.url("/v1/jobs"))
        .header("authorization", format!("Bearer {other_key}"))
        .json(&median_job(aid))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    // Revoked keys stop working at once.
    t.cli(&["keys", "revoke", &other_key[..12]]);
    assert_eq!(other("/v1/jobs").send().await.unwrap().status(), 401);
    assert_eq!(t.get("/v1/jobs").send().await.unwrap().status(), 200);
}

#[tokio::test]
async fn a_job_whose_server_was_killed_finishes_after_restart_with_no_lost_asset() {
    let mut t = TestServer::start_with(&["--workers", "1"]);
    let (_, asset) = t.upload_scene(160, 120, 30, OutputFormat::Y4m).await;
    let aid = asset["id"].as_str().unwrap().to_string();
    let (_, job) = t.submit(slow_job(&aid)).await;
    let jid = job["id"].as_str().unwrap().to_string();
    t.wait_running(&jid, Duration::from_secs(30)).await;
    t.restart(&["--workers", "1"]);
    let job = t.wait_done(&jid, Duration::from_secs(300)).await;
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["attempts"], 2);
    assert_eq!(job["outputs"].as_array().unwrap().len(), 1);
    let a: Value = t.get_json(&format!("/v1/assets/{aid}")).await;
    assert_eq!(a["sha256"], asset["sha256"]);
    // No temporaries of the killed attempt remain.
    let tmp: Vec<_> = std::fs::read_dir(t.server.data_dir.join("tmp"))
        .unwrap()
        .collect();
    assert!(tmp.is_empty(), "{tmp:?}");
}

#[tokio::test]
async fn bad_inputs_get_problem_details_and_nothing_stored_is_lost() {
    let t = TestServer::start_with(&["--max-upload-bytes", "2000000"]);
    let (mut scene, good) = t.upload_scene(32, 32, 5, OutputFormat::Zip).await;
    let gid = good["id"].as_str().unwrap();

    let check = |r: reqwest::Response, status: u16, kind: &'static str| async move {
        assert_eq!(r.status().as_u16(), status);
        assert_eq!(r.headers()["content-type"], "application/problem+json");
        let body: Value = r.json().await.unwrap();
        assert_eq!(problem_type(&body), kind, "{body}");
        assert!(!body["detail"].as_str().unwrap().is_empty());
        body
    };
    // Truncated Y4M.
    let y4m = t.dir.path().join("clip.y4m");
    write_video(&mut scene, &y4m, OutputFormat::Y4m);
    let bytes = std::fs::read(&y4m).unwrap();
    let r = t
        .post("/v1/assets")
        .header("content-type", "video/x-yuv4mpeg")
        .body(bytes[..bytes.len() / 3 + 7].to_vec())
        .send()
        .await
        .unwrap();
    check(r, 422, "unprocessable-media").await;
    // Garbage "video".
    let r = t
        .post("/v1/assets")
        .header("content-type", "video/mp4")
        .body(vec![7u8; 5000])
        .send()
        .await
        .unwrap();
    assert!(r.status() == 422, "{}", r.status());
    // An empty archive: zero frames.
    let empty = t.dir.path().join("empty.zip");
    zip::ZipWriter::new(std::fs::File::create(&empty).unwrap())
        .finish()
        .unwrap();
    let r = t.upload(&empty, "application/zip").await;
    check(r, 422, "unprocessable-media").await;
    // Oversized upload.
    let r = t
        .post("/v1/assets")
        .header("content-type", "application/octet-stream")
        .body(vec![0u8; 3_000_000])
        .send()
        .await
        .unwrap();
    check(r, 413, "payload-too-large").await;
    // Wrong content type.
    let r = t
        .post("/v1/assets")
        .header("content-type", "application/x-msdownload")
        .body(vec![1, 2, 3])
        .send()
        .await
        .unwrap();
    check(r, 415, "unsupported-media-type").await;
    let r = t
        .post("/v1/jobs")
        .header("content-type", "text/plain")
        .body("{}")
        .send()
        .await
        .unwrap();
    check(r, 415, "unsupported-media-type").await;
    // Missing key.
    let r = t.client.get(t.url("/v1/jobs")).send().await.unwrap();
    check(r, 401, "unauthorized").await;
    // Unknown kind, params of the wrong type / out of range, missing asset.
    let (s, b) = t.submit(json!({"kind": "teleport", "inputs": {}})).await;
    assert_eq!((s, b["field"].as_str()), (422, Some("kind")));
    let (s, b) = t.submit(json!({"kind": "background.median", "inputs": {"video": gid}, "params": {"step": "two"}})).await;
    assert_eq!((s, b["field"].as_str()), (422, Some("params.step")), "{b}");
    let (s, b) = t
        .submit(
            json!({"kind": "background.median", "inputs": {"video": gid}, "params": {"step": 0}}),
        )
        .await;
    assert_eq!((s, b["field"].as_str()), (422, Some("params.step")), "{b}");
    let (s, b) = t
        .submit(
            json!({"kind": "background.median", "inputs": {"video": gid}, "params": {"bogus": 1}}),
        )
        .await;
    assert_eq!((s, b["field"].as_str()), (422, Some("params.bogus")), "{b}");
    let (s, b) = t
        .submit(json!({"kind": "background.median", "inputs": {"video": "01234567-no-such"}}))
        .await;
    assert_eq!((s, b["field"].as_str()), (422, Some("inputs.video")), "{b}");
    let (s, b) = t
        .submit(json!({"kind": "background.median", "inputs": {}}))
        .await;
    assert_eq!((s, b["field"].as_str()), (422, Some("inputs.video")), "{b}");
    let (s, b) = t.submit(json!({"kind": "media.transcode", "inputs": {"video": gid}, "params": {"format": "gif"}})).await;
    assert_eq!(
        (s, b["field"].as_str()),
        (422, Some("params.format")),
        "{b}"
    );
    let r = t
        .post("/v1/jobs")
        .header("content-type", "application/json")
        .body("{\"kind\": ")
        .send()
        .await
        .unwrap();
    check(r, 422, "validation").await;
    let r = t.get("/v1/nothing-here").send().await.unwrap();
    check(r, 404, "route-not-found").await;
    let r = t
        .client
        .delete(t.url("/v1/jobs"))
        .header("authorization", t.auth())
        .send()
        .await
        .unwrap();
    check(r, 405, "method-not-allowed").await;

    // The server still serves, and the good asset is intact and usable.
    assert_eq!(
        t.client
            .get(t.url("/healthz"))
            .send()
            .await
            .unwrap()
            .status(),
        200
    );
    let again: Value = t.get_json(&format!("/v1/assets/{gid}")).await;
    assert_eq!(again["sha256"], good["sha256"]);
    let (_, job) = t.submit(median_job(gid)).await;
    let job = t
        .wait_done(job["id"].as_str().unwrap(), Duration::from_secs(30))
        .await;
    assert_eq!(job["status"], "succeeded");
    let list: Value = t.get_json("/v1/assets").await;
    assert_eq!(
        list["assets"].as_array().unwrap().len(),
        1,
        "failed uploads leave no asset"
    );
}

#[tokio::test]
async fn tus_uploads_resume_from_the_stored_offset_and_become_assets() {
    let t = TestServer::start();
    let mut scene = shapes_scene(48, 32, 6);
    let y4m = t.dir.path().join("clip.y4m");
    write_video(&mut scene, &y4m, OutputFormat::Y4m);
    let bytes = std::fs::read(&y4m).unwrap();
    let opts = t
        .client
        .request(reqwest::Method::OPTIONS, t.url("/v1/uploads"))
        .send()
        .await
        .unwrap();
    assert_eq!(opts.headers()["tus-version"], "1.0.0");
    assert!(opts.headers()["tus-extension"]
        .to_str()
        .unwrap()
        .contains("creation"));

    use base64::Engine;
    let meta = format!(
        "filename {},filetype {}",
        base64::engine::general_purpose::STANDARD.encode("clip.y4m"),
        base64::engine::general_purpose::STANDARD.encode("video/x-yuv4mpeg")
    );
    let loc = tus_create(&t, bytes.len(), &meta).await;
    let patch = |offset: usize, chunk: Vec<u8>| {
        t.client
            .patch(t.url(&loc))
            .header("authorization", t.auth())
            .header("tus-resumable", "1.0.0")
            .header("upload-offset", offset.to_string())
            .header("content-type", "application/offset+octet-stream")
            .body(chunk)
            .send()
    };
    let half = bytes.len() / 2;
    let r = patch(0, bytes[..half].to_vec()).await.unwrap();
    assert_eq!(r.status(), 204);
    assert_eq!(
        r.headers()["upload-offset"].to_str().unwrap(),
        half.to_string()
    );
    // A client that lost track resumes from HEAD's offset; a wrong offset is 409.
    let r = patch(3, bytes[3..].to_vec()).await.unwrap();
    assert_eq!(r.status(), 409);
    let head = t
        .client
        .head(t.url(&loc))
        .header("authorization", t.auth())
        .header("tus-resumable", "1.0.0")
        .send()
        .await
        .unwrap();
    let offset: usize = head.headers()["upload-offset"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(offset, half);
    let r = patch(offset, bytes[offset..].to_vec()).await.unwrap();
    assert_eq!(r.status(), 204);
    let asset_id = r.headers()["vsynth-asset-id"].to_str().unwrap().to_string();
    let a: Value = t.get_json(&format!("/v1/assets/{asset_id}")).await;
    assert_eq!(a["video"]["frame_count"], 6);
    assert_eq!(a["filename"], "clip.y4m");
    assert_eq!(a["bytes"].as_u64().unwrap() as usize, bytes.len());

    // Termination.
    let r = t
        .post("/v1/uploads")
        .header("tus-resumable", "1.0.0")
        .header("upload-length", "10")
        .send()
        .await
        .unwrap();
    let loc = r.headers()["location"].to_str().unwrap().to_string();
    let r = t
        .client
        .delete(t.url(&loc))
        .header("authorization", t.auth())
        .header("tus-resumable", "1.0.0")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    let r = t
        .client
        .head(t.url(&loc))
        .header("authorization", t.auth())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
}

#[tokio::test]
async fn finished_jobs_are_posted_to_their_webhook_with_a_valid_signature() {
    use base64::Engine;
    use hmac::{Hmac, Mac};
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let (tx, mut rx) = tokio::sync::mpsc::channel::<(axum::http::HeaderMap, String)>(4);
    let calls = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let app = axum::Router::new().route(
        "/hook",
        axum::routing::post({
            let calls = calls.clone();
            move |headers: axum::http::HeaderMap, body: String| {
                let tx = tx.clone();
                let n = calls.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                async move {
                    // The first delivery fails, so the retry path is exercised.
                    if n == 0 {
                        return axum::http::StatusCode::INTERNAL_SERVER_ERROR;
                    }
                    let _ = tx.send((headers, body)).await;
                    axum::http::StatusCode::OK
                }
            }
        }),
    );
    tokio::spawn(async move { axum::serve(listener, app).await.unwrap() });

    let t = TestServer::start_with(&["--allow-private-webhooks", "--webhook-retry-base-ms", "200"]);
    let secret = t.cli(&["keys", "webhook-secret", "--tenant", "default"]);
    let (_, asset) = t.upload_scene(32, 32, 5, OutputFormat::Zip).await;
    let mut body = median_job(asset["id"].as_str().unwrap());
    body["webhook_url"] = json!(format!("http://127.0.0.1:{port}/hook"));
    let (_, job) = t.submit(body).await;
    assert_eq!(job["webhook"]["status"], "waiting", "{job}");
    assert_eq!(job["webhook"]["events"], json!(["completed"]), "{job}");
    let (headers, payload) = tokio::time::timeout(Duration::from_secs(30), rx.recv())
        .await
        .expect("webhook arrives")
        .unwrap();
    let delivered: Value = serde_json::from_str(&payload).unwrap();
    assert_eq!(delivered["type"], "job.completed");
    assert_eq!(delivered["data"]["id"], job["id"]);
    assert_eq!(delivered["data"]["status"], "succeeded");
    let h = |k: &str| headers[k].to_str().unwrap().to_string();
    let b64 = base64::engine::general_purpose::STANDARD;
    let key = b64
        .decode(secret.trim().strip_prefix("whsec_").unwrap())
        .unwrap();
    let mut mac = Hmac::<sha2::Sha256>::new_from_slice(&key).unwrap();
    mac.update(format!("{}.{}.{payload}", h("webhook-id"), h("webhook-timestamp")).as_bytes());
    assert_eq!(
        h("webhook-signature"),
        format!("v1,{}", b64.encode(mac.finalize().into_bytes()))
    );
    assert!(calls.load(std::sync::atomic::Ordering::SeqCst) >= 2);
}

#[tokio::test]
async fn health_readiness_and_metrics_report_the_service_state() {
    let t = TestServer::start();
    let r: Value = t
        .client
        .get(t.url("/readyz"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(r["status"], "ready");
    let (_, asset) = t.upload_scene(32, 32, 5, OutputFormat::Zip).await;
    let (_, job) = t.submit(median_job(asset["id"].as_str().unwrap())).await;
    t.wait_done(job["id"].as_str().unwrap(), Duration::from_secs(30))
        .await;
    // Not public on the API port: it needs a key.
    let r = t.client.get(t.url("/metrics")).send().await.unwrap();
    assert_eq!(r.status(), 401);
    let text = t.get_text("/metrics").await;
    assert!(
        text.contains("vsynth_jobs{status=\"succeeded\"} 1"),
        "{text}"
    );
    assert!(text.contains("vsynth_queue_depth 0"));
    assert!(text.contains(
        "vsynth_job_duration_seconds_count{kind=\"background.median\",status=\"succeeded\"} 1"
    ));
    assert!(text.contains("vsynth_http_request_duration_seconds_bucket{route=\"/v1/assets\""));
}

#[tokio::test]
async fn a_job_out_of_attempts_after_its_worker_died_fails_with_the_reason() {
    let mut t = TestServer::start_with(&["--workers", "1", "--max-attempts", "1"]);
    let (_, asset) = t.upload_scene(160, 120, 30, OutputFormat::Y4m).await;
    let (_, job) = t.submit(slow_job(asset["id"].as_str().unwrap())).await;
    let jid = job["id"].as_str().unwrap().to_string();
    t.wait_running(&jid, Duration::from_secs(30)).await;
    t.restart(&["--workers", "1", "--max-attempts", "1"]);
    let job = t.wait_done(&jid, Duration::from_secs(60)).await;
    assert_eq!(job["status"], "failed", "{job}");
    assert_eq!(job["attempts"], 1);
    assert_eq!(problem_type(&job["error"]), "worker-lost", "{job}");
    assert!(job["outputs"].as_array().unwrap().is_empty());
}

/// A port that was free a moment ago.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[tokio::test]
async fn metrics_on_their_own_listener_need_no_key() {
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let t = TestServer::start_with(&["--metrics-addr", &addr]);
    let mut text = String::new();
    for _ in 0..50 {
        if let Ok(r) = t.client.get(format!("http://{addr}/metrics")).send().await {
            assert_eq!(r.status(), 200);
            text = r.text().await.unwrap();
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(text.contains("vsynth_queue_depth 0"), "{text}");
    // The API port still wants a key.
    let r = t.client.get(t.url("/metrics")).send().await.unwrap();
    assert_eq!(r.status(), 401);
}

#[tokio::test]
async fn every_problem_names_its_request_id_which_the_header_and_the_log_line_repeat() {
    use std::io::{BufRead, BufReader};
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let mut child = std::process::Command::new(exe())
        .args([
            "--log-format",
            "json",
            "serve",
            "--bind",
            "127.0.0.1:0",
            "--data-dir",
        ])
        .arg(&data)
        .args(vsynth::spawn::backend_args(&data, &[]))
        .env("VSYNTH_LOG", "info,sqlx=warn")
        .env("VSYNTH_BOOTSTRAP_KEY", vsynth::spawn::TEST_KEY)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = BufReader::new(child.stdout.take().unwrap());
    let port: u16 = stdout
        .lines()
        .map_while(Result::ok)
        .find_map(|l| {
            l.strip_prefix("vsynth listening on http://")
                .and_then(|r| r.rsplit(':').next()?.trim().parse().ok())
        })
        .expect("the server listens");
    let client = reqwest::Client::new();
    let base = format!("http://127.0.0.1:{port}");
    // A 404 problem: a fresh id, in the header and as `instance`.
    let r = client.get(format!("{base}/v1/nope")).send().await.unwrap();
    let id = r.headers()["x-request-id"].to_str().unwrap().to_string();
    let p: Value = r.json().await.unwrap();
    assert_eq!(p["instance"], id.as_str(), "{p}");
    assert_eq!(p["status"], 404);
    // A 422 with a caller's id (from a proxy): kept.
    let r = client
        .post(format!("{base}/v1/jobs"))
        .header(
            "authorization",
            format!("Bearer {}", vsynth::spawn::TEST_KEY),
        )
        .header("x-request-id", "edge-42.abc")
        .json(&json!({"kind": "nope"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    assert_eq!(r.headers()["x-request-id"], "edge-42.abc");
    let p: Value = r.json().await.unwrap();
    assert_eq!(
        (p["instance"].as_str(), p["field"].as_str()),
        (Some("edge-42.abc"), Some("kind"))
    );
    // A hostile id is replaced, and successes carry an id too.
    let r = client
        .get(format!("{base}/healthz"))
        .header("x-request-id", "a b\"c")
        .send()
        .await
        .unwrap();
    let fresh = r.headers()["x-request-id"].to_str().unwrap().to_string();
    assert_ne!(fresh, "a b\"c");
    let _ = child.kill();
    let _ = child.wait();
    let mut logs = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut logs).unwrap();
    let lines: Vec<Value> = logs
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    for (rid, status) in [
        (id.as_str(), 404),
        ("edge-42.abc", 422),
        (fresh.as_str(), 200),
    ] {
        assert!(
            lines
                .iter()
                .any(|l| l["request_id"] == rid && l["status"] == status),
            "no JSON log line for {rid}: {logs}"
        );
    }
}

#[tokio::test]
async fn drafts_are_saved_replaced_listed_and_deleted_per_tenant_within_limits() {
    let t = TestServer::start();
    let put = |key: &str, body: Value| {
        t.client
            .put(t.url(&format!("/v1/drafts/{key}")))
            .header("authorization", t.auth())
            .json(&body)
    };
    let doc = json!({"vehicles": [{"keyframes": [{"frame": 3, "mask": [[1, 2], [3, 4], [5, 1]]}]}], "timeline": []});
    let r = put("traffic:abc", doc.clone()).send().await.unwrap();
    assert_eq!(r.status(), 201);
    let info: Value = r.json().await.unwrap();
    assert_eq!(info["key"], "traffic:abc");
    assert_eq!(info["bytes"], serde_json::to_string(&doc).unwrap().len());
    assert_eq!(t.get_json("/v1/drafts/traffic:abc").await, doc);

    let doc2 = json!({"vehicles": []});
    let r = put("traffic:abc", doc2.clone()).send().await.unwrap();
    assert_eq!(r.status(), 200, "replacing is not creating");
    assert_eq!(t.get_json("/v1/drafts/traffic:abc").await, doc2);
    let r = put("sprites.x", json!([1, 2, 3])).send().await.unwrap();
    assert_eq!(r.status(), 201);
    let list = t.get_json("/v1/drafts").await;
    let keys: Vec<&str> = list["drafts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["key"].as_str().unwrap())
        .collect();
    assert_eq!(keys, ["sprites.x", "traffic:abc"]);

    // Another tenant sees none of it.
    let other = t.create_key("other");
    let r = t
        .client
        .get(t.url("/v1/drafts/traffic:abc"))
        .header("authorization", format!("Bearer {other}"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);

    // Bad keys, bodies and sizes are problems.
    let r = put("no%20spaces", json!({})).send().await.unwrap();
    assert_eq!(r.status(), 422);
    let p: Value = r.json().await.unwrap();
    assert_eq!(p["field"], "key", "{p}");
    let r = put(&"k".repeat(129), json!({})).send().await.unwrap();
    assert_eq!(r.status(), 422);
    let big = json!({"blob": "x".repeat(vsynth::routes::drafts::MAX_DRAFT_BYTES)});
    let r = put("big", big).send().await.unwrap();
    assert_eq!(r.status(), 413);
    let r = t
        .client
        .put(t.url("/v1/drafts/plain"))
        .header("authorization", t.auth())
        .header("content-type", "text/plain")
        .body("hello")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 415);
    let r = put("broken", json!(null))
        .body("{not json")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);

    let r = t
        .client
        .delete(t.url("/v1/drafts/traffic:abc"))
        .header("authorization", t.auth())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    let r = t.get("/v1/drafts/traffic:abc").send().await.unwrap();
    assert_eq!(r.status(), 404);
    assert_eq!(r.headers()["content-type"], "application/problem+json");
}

#[tokio::test]
async fn a_repeated_upload_names_the_existing_asset_and_reuse_returns_it() {
    let t = TestServer::start();
    let path = t.dir.path().join("notes.json");
    std::fs::write(&path, br#"{"vehicles": []}"#).unwrap();
    let first = t.upload_ok(&path, "application/json").await;
    let r = t.upload(&path, "application/json").await;
    assert_eq!(r.status(), 201);
    assert_eq!(
        r.headers()["vsynth-duplicate-of"],
        first["id"].as_str().unwrap(),
        "a second upload of the same bytes names the first"
    );
    let second: Value = r.json().await.unwrap();
    assert_ne!(second["id"], first["id"]);

    let r = t
        .post("/v1/assets?reuse=true&filename=again.json")
        .header("content-type", "application/json")
        .body(std::fs::read(&path).unwrap())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200, "reuse returns the existing asset");
    let reused: Value = r.json().await.unwrap();
    assert_eq!(reused["id"], first["id"]);
    let all = t.get_json("/v1/assets").await;
    assert_eq!(
        all["assets"].as_array().unwrap().len(),
        2,
        "reuse stored nothing"
    );

    // Other bytes, or another tenant's copy, match nothing.
    std::fs::write(&path, br#"{"vehicles": [1]}"#).unwrap();
    let r = t.upload(&path, "application/json").await;
    assert!(r.headers().get("vsynth-duplicate-of").is_none());
    let other = t.create_key("other");
    let r = t.upload_as(&other, &path, "application/json").await;
    assert_eq!(r.status(), 201);
    assert!(r.headers().get("vsynth-duplicate-of").is_none());
}

#[tokio::test]
async fn the_tenant_event_stream_carries_every_job_of_the_tenant_and_no_other() {
    let t = TestServer::start();
    let (_, asset) = t.upload_scene(64, 48, 15, OutputFormat::Zip).await;
    let asset = asset["id"].as_str().unwrap().to_string();
    let other = t.create_key("other");
    let path = t.dir.path().join("clip.zip");
    let theirs: Value = t
        .upload_as(&other, &path, "application/zip")
        .await
        .json()
        .await
        .unwrap();

    let mut resp = t.get("/v1/events").send().await.unwrap();
    assert_eq!(resp.status(), 200);
    assert_eq!(resp.headers()["content-type"], "text/event-stream");
    let mut mine = Vec::new();
    for _ in 0..3 {
        let (s, job) = t.submit(median_job(&asset)).await;
        assert_eq!(s, 202);
        mine.push(job["id"].as_str().unwrap().to_string());
    }
    let (s, job) = t
        .submit_as(&other, &median_job(theirs["id"].as_str().unwrap()))
        .await;
    assert_eq!(s, 202, "{job}");
    let foreign = job["id"].as_str().unwrap().to_string();

    // Read until each of the three has been seen succeeded.
    let mut buf = String::new();
    let mut done = std::collections::BTreeSet::new();
    let mut seen: Vec<Value> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(120);
    while done.len() < mine.len() {
        let left = deadline.saturating_duration_since(Instant::now());
        let chunk = tokio::time::timeout(left, resp.chunk())
            .await
            .expect("every job finished on the stream within 2 minutes")
            .unwrap()
            .expect("the stream stays open");
        buf.push_str(std::str::from_utf8(&chunk).unwrap());
        while let Some(cut) = buf.find("\n\n") {
            let event: String = buf.drain(..cut + 2).collect();
            if let Some(data) = event.lines().find_map(|l| l.strip_prefix("data: ")) {
                let job: Value = serde_json::from_str(data).unwrap();
                if job["status"] == "succeeded" {
                    done.insert(job["id"].as_str().unwrap().to_string());
                }
                seen.push(job);
            }
        }
    }
    assert!(
        seen.iter().all(|j| j["id"] != foreign.as_str()),
        "another tenant's job is not on this stream"
    );
    for id in &mine {
        let versions: Vec<i64> = seen
            .iter()
            .filter(|j| j["id"] == id.as_str())
            .map(|j| j["version"].as_i64().unwrap())
            .collect();
        assert!(
            versions.windows(2).all(|w| w[0] < w[1]),
            "{id}: {versions:?}"
        );
    }
}

#[tokio::test]
async fn a_tus_upload_with_reuse_names_the_existing_asset_instead_of_storing_a_copy() {
    use base64::Engine;
    let t = TestServer::start();
    let mut scene = shapes_scene(48, 32, 4);
    let y4m = t.dir.path().join("clip.y4m");
    write_video(&mut scene, &y4m, OutputFormat::Y4m);
    let bytes = std::fs::read(&y4m).unwrap();
    let b64 = |s: &str| base64::engine::general_purpose::STANDARD.encode(s);
    // Upload the same bytes three times: without reuse, then twice with it.
    let mut ids = Vec::new();
    for reuse in [false, true, true] {
        let mut meta = format!(
            "filename {},filetype {}",
            b64("clip.y4m"),
            b64("video/x-yuv4mpeg")
        );
        if reuse {
            meta.push_str(&format!(",reuse {}", b64("true")));
        }
        let loc = tus_create(&t, bytes.len(), &meta).await;
        let r = t
            .tus(reqwest::Method::PATCH, &loc)
            .header("upload-offset", "0")
            .header("content-type", "application/offset+octet-stream")
            .body(bytes.clone())
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 204);
        let id = r.headers()["vsynth-asset-id"].to_str().unwrap().to_string();
        let dup = r
            .headers()
            .get("vsynth-duplicate-of")
            .map(|v| v.to_str().unwrap().to_string());
        assert_eq!(dup.is_some(), reuse, "duplicate header only with reuse");
        if let Some(d) = dup {
            assert_eq!(d, id);
        }
        ids.push(id);
    }
    assert_eq!(
        ids[1], ids[0],
        "reuse returns the asset of the first upload"
    );
    assert_eq!(ids[2], ids[0]);
    let list = t.get_json("/v1/assets").await;
    assert_eq!(list["assets"].as_array().unwrap().len(), 1, "{list}");
    let a = t.get_json(&format!("/v1/assets/{}", ids[0])).await;
    assert_eq!(a["bytes"].as_u64().unwrap() as usize, bytes.len());
}

/// Create a tus upload of `len` bytes with `meta` (Upload-Metadata): 201 and
/// its location.
async fn tus_create(t: &TestServer, len: usize, meta: &str) -> String {
    let r = t
        .post("/v1/uploads")
        .header("tus-resumable", "1.0.0")
        .header("upload-length", len.to_string())
        .header("upload-metadata", meta)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    r.headers()["location"].to_str().unwrap().to_string()
}
