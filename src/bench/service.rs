//! Suite `service`: upload throughput, job acceptance rate, the load test
//! (see [`super::load`]: 200 pollers, 20 uploaders, all workers busy), cancel
//! latency, and small-job throughput on SQLite and (if configured) PostgreSQL.
//! The server is a real child process on loopback.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use vsynth_core::video::MediaLimits;
use vsynth_scenes::shapes::{ShapesParams, ShapesScene};

use super::{percentile, BenchResult};
use crate::spawn::ServerProcess;

async fn running_here(client: &reqwest::Client, server: &ServerProcess) -> f64 {
    let Ok(r) = client
        .get(server.url("/metrics"))
        .header("authorization", format!("Bearer {}", server.key))
        .send()
        .await
    else {
        return 0.0;
    };
    let text = r.text().await.unwrap_or_default();
    text.lines()
        .find_map(|l| l.strip_prefix("vsynth_jobs_running_local "))
        .and_then(|v| v.trim().parse::<f64>().ok())
        .unwrap_or(0.0)
}

pub async fn run(quick: bool, load_secs: Option<u64>) -> BenchResult {
    let dir = tempfile::tempdir()?;
    let exe = std::env::current_exe()?;
    let workers = crate::config::default_workers();
    let server = ServerProcess::start(
        &exe,
        &dir.path().join("data"),
        &["--workers", &workers.to_string()],
    )?;
    let client = reqwest::Client::builder()
        .pool_max_idle_per_host(128)
        .build()?;
    let auth = format!("Bearer {}", server.key);
    let mut m = BTreeMap::new();

    // A video big enough that median jobs keep the CPU busy.
    let (w, h, n) = if quick {
        (640, 360, 60)
    } else {
        (1280, 720, 150)
    };
    let video = dir.path().join("load.y4m");
    let mut scene = ShapesScene::new(&ShapesParams {
        width: w,
        height: h,
        frames: n,
        ..ShapesParams::default()
    });
    crate::demo::write_y4m(&mut scene, &video, &MediaLimits::default())?;
    let bytes = tokio::fs::read(&video).await?;
    let mb = bytes.len() as f64 / 1e6;

    // Upload throughput: median of 3 uploads (each streamed to disk, hashed and probed).
    let mut rates = Vec::new();
    let mut asset_id = String::new();
    for _ in 0..3 {
        let t = Instant::now();
        let r: Value = client
            .post(server.url("/v1/assets"))
            .header("authorization", &auth)
            .header("content-type", "video/x-yuv4mpeg")
            .body(bytes.clone())
            .send()
            .await?
            .error_for_status()?
            .json()
            .await?;
        rates.push(mb / t.elapsed().as_secs_f64());
        asset_id = r["id"].as_str().unwrap_or_default().to_string();
    }
    m.insert("upload_mb_per_s".into(), super::median(rates));

    // Acceptance rate: cheap probe jobs submitted by 16 concurrent clients.
    let total = if quick { 100 } else { 400 };
    let t = Instant::now();
    let mut tasks = tokio::task::JoinSet::new();
    for c in 0..16 {
        let (client, auth, url, asset) = (
            client.clone(),
            auth.clone(),
            server.url("/v1/jobs"),
            asset_id.clone(),
        );
        tasks.spawn(async move {
            for _ in (c..total).step_by(16) {
                let _ = client
                    .post(&url)
                    .header("authorization", &auth)
                    .json(&json!({"kind": "media.probe", "inputs": {"video": asset}}))
                    .send()
                    .await;
            }
        });
    }
    while tasks.join_next().await.is_some() {}
    m.insert(
        "jobs_accepted_per_s".into(),
        total as f64 / t.elapsed().as_secs_f64(),
    );

    // The load test: 200 pollers, 20 uploaders, CPU jobs on every worker.
    let spec = super::load::LoadSpec {
        duration: Duration::from_secs(load_secs.unwrap_or(if quick { 20 } else { 600 })),
        ..super::load::LoadSpec::default()
    };
    let small = dir.path().join("upload.y4m");
    let mut scene = ShapesScene::new(&ShapesParams {
        width: 320,
        height: 240,
        frames: 10,
        ..ShapesParams::default()
    });
    crate::demo::write_y4m(&mut scene, &small, &MediaLimits::default())?;
    let upload = Arc::new(tokio::fs::read(&small).await?);
    m.extend(super::load::run(&server, &spec, &asset_id, upload, workers).await?);

    // Cancel latency, with every worker busy again.
    let mut job_ids = Vec::new();
    for _ in 0..(workers + 2) {
        let r: Value = client
            .post(server.url("/v1/jobs"))
            .header("authorization", &auth)
            .json(&json!({"kind": "background.median", "inputs": {"video": asset_id}}))
            .send()
            .await?
            .json()
            .await?;
        job_ids.push(r["id"].as_str().unwrap_or_default().to_string());
    }
    let deadline = Instant::now() + Duration::from_secs(120);
    while Instant::now() < deadline && running_here(&client, &server).await < workers as f64 {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // Cancel latency: from the cancel request to the job being reported canceled.
    let mut cancel_ms = Vec::new();
    for id in &job_ids {
        let job: Value = client
            .get(server.url(&format!("/v1/jobs/{id}")))
            .header("authorization", &auth)
            .send()
            .await?
            .json()
            .await?;
        if job["status"] != "running" || cancel_ms.len() >= 3 {
            continue;
        }
        let t = Instant::now();
        client
            .post(server.url(&format!("/v1/jobs/{id}/cancel")))
            .header("authorization", &auth)
            .send()
            .await?;
        loop {
            let job: Value = client
                .get(server.url(&format!("/v1/jobs/{id}?wait=10")))
                .header("authorization", &auth)
                .send()
                .await?
                .json()
                .await?;
            if job["status"] != "running" {
                break;
            }
        }
        cancel_ms.push(t.elapsed().as_secs_f64() * 1000.0);
    }
    if !cancel_ms.is_empty() {
        m.insert("cancel_latency_ms".into(), super::median(cancel_ms));
    }
    for id in &job_ids {
        let _ = client
            .post(server.url(&format!("/v1/jobs/{id}/cancel")))
            .header("authorization", &auth)
            .send()
            .await;
    }
    drop(server);
    // Scale-out: the same small-job workload on 1 API + 3 worker processes over
    // PostgreSQL, against one SQLite process with 3 job threads as the baseline.
    let admin = std::env::var("VSYNTH_BENCH_DATABASE_URL")
        .or_else(|_| std::env::var("VSYNTH_TEST_DATABASE_URL"))
        .ok()
        .filter(|u| !u.is_empty());
    let jobs = if quick { 30 } else { 90 };
    let single = ServerProcess::start(&exe, &dir.path().join("single"), &["--workers", "3"])?;
    let (rate, p99) = small_job_throughput(&client, &single, dir.path(), jobs).await?;
    m.insert("jobs_per_s_sqlite_3_threads".into(), rate);
    m.insert("status_p99_ms_sqlite_3_threads".into(), p99);
    drop(single);
    if let Some(admin) = admin {
        let spec = crate::spawn::ClusterSpec::new(&dir.path().join("cluster"), &admin, &[]);
        let api = spec.start_api(&exe)?;
        let _workers = (0..3)
            .map(|n| spec.start_worker(&exe, n))
            .collect::<std::io::Result<Vec<_>>>()?;
        let (rate, p99) = small_job_throughput(&client, &api, dir.path(), jobs).await?;
        m.insert("jobs_per_s_postgres_3_workers".into(), rate);
        m.insert("status_p99_ms_postgres_3_workers".into(), p99);
    }
    Ok(m)
}

/// Submit `jobs` small median jobs and time them to completion while 32
/// clients poll job status; returns (jobs per second, status p99 in ms).
async fn small_job_throughput(
    client: &reqwest::Client,
    server: &ServerProcess,
    dir: &std::path::Path,
    jobs: usize,
) -> Result<(f64, f64), Box<dyn std::error::Error + Send + Sync>> {
    let auth = format!("Bearer {}", server.key);
    let video = dir.join("small.y4m");
    if !video.exists() {
        let mut scene = ShapesScene::new(&ShapesParams {
            width: 160,
            height: 120,
            frames: 30,
            ..ShapesParams::default()
        });
        crate::demo::write_y4m(&mut scene, &video, &MediaLimits::default())?;
    }
    let asset: Value = client
        .post(server.url("/v1/assets"))
        .header("authorization", &auth)
        .header("content-type", "video/x-yuv4mpeg")
        .body(tokio::fs::read(&video).await?)
        .send()
        .await?
        .error_for_status()?
        .json()
        .await?;
    let start = Instant::now();
    let mut ids = Vec::new();
    for _ in 0..jobs {
        let r: Value = client
            .post(server.url("/v1/jobs"))
            .header("authorization", &auth)
            .json(&json!({"kind": "background.median", "inputs": {"video": asset["id"]}}))
            .send()
            .await?
            .json()
            .await?;
        ids.push(r["id"].as_str().unwrap_or_default().to_string());
    }
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let latencies = Arc::new(std::sync::Mutex::new(Vec::new()));
    let mut pollers = tokio::task::JoinSet::new();
    for c in 0..32 {
        let (client, auth, lat, stop) = (
            client.clone(),
            auth.clone(),
            latencies.clone(),
            stop.clone(),
        );
        let url = server.url(&format!("/v1/jobs/{}", ids[c % ids.len()]));
        pollers.spawn(async move {
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let t = Instant::now();
                let ok = client.get(&url).header("authorization", &auth).send().await;
                if matches!(ok, Ok(r) if r.status().is_success()) {
                    if let Ok(mut l) = lat.lock() {
                        l.push(t.elapsed().as_secs_f64() * 1000.0);
                    }
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        });
    }
    let deadline = Instant::now() + Duration::from_secs(600);
    loop {
        let page: Value = client
            .get(server.url("/v1/jobs?status=succeeded&kind=background.median&limit=200"))
            .header("authorization", &auth)
            .send()
            .await?
            .json()
            .await?;
        let done = page["jobs"].as_array().map(|j| j.len()).unwrap_or(0);
        if done >= jobs || Instant::now() > deadline {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let elapsed = start.elapsed().as_secs_f64();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    while pollers.join_next().await.is_some() {}
    let mut l = latencies.lock().map(|l| l.clone()).unwrap_or_default();
    l.sort_by(|a, b| a.total_cmp(b));
    Ok((jobs as f64 / elapsed, percentile(&l, 0.99)))
}
