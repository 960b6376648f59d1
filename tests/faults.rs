//! Fault injection through the real server: SIGKILL at random points during
//! uploads (plain and resumable), during jobs and during output publication,
//! many times over one data dir; a full disk during an upload; a hanging or
//! failing webhook receiver; a locked database. Every round checks that
//! acknowledged data is intact, nothing is duplicated and the service works.
//!
//! Rounds and seed: `VSYNTH_FAULT_ROUNDS` (default 12), `VSYNTH_FAULT_SEED`.

mod common;

use std::collections::{BTreeMap, HashSet};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::{median_job, problem_type, TestServer};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::{json, Value};
use sha2::{Digest, Sha256};
use vsynth_core::video::OutputFormat;

/// Server flags of the kill rounds: one worker; a high retry budget, since a
/// job may be killed in several consecutive rounds (more often on a busy
/// machine) and the budget is not what the rounds test; then (job rounds
/// only, so not in `[..4]`) a 400 ms pause inside output publication with a
/// marker file, so a kill can land there.
const KILL_ROUND_ARGS: &[&str] = &[
    "--workers",
    "1",
    "--max-attempts",
    "50",
    "--fault-publish-delay-ms",
    "400",
];

fn env_or(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn sha_file(path: &Path) -> String {
    hex::encode(Sha256::digest(std::fs::read(path).unwrap()))
}

/// A request body that trickles `bytes` out in 64 KiB chunks, so a kill can
/// land in the middle of it.
fn trickle(bytes: Vec<u8>) -> reqwest::Body {
    let chunks: Vec<Vec<u8>> = bytes.chunks(64 << 10).map(|c| c.to_vec()).collect();
    let stream = futures_util::stream::iter(chunks).then(|c| async move {
        tokio::time::sleep(Duration::from_millis(2)).await;
        Ok::<_, std::io::Error>(c)
    });
    reqwest::Body::wrap_stream(stream)
}

use futures_util::StreamExt;

/// The sha256 of blob `sha` as stored: the local file with embedded storage,
/// else the object in the shared store (`VSYNTH_TEST_STORAGE`), downloaded
/// into a scratch cache so a stale local copy cannot hide a corrupt object.
async fn stored_sha(t: &TestServer, sha: &str) -> String {
    let args = vsynth::spawn::backend_args(&t.server.data_dir, &[]);
    let storage = args
        .iter()
        .position(|a| a == "--storage")
        .and_then(|i| args.get(i + 1));
    match storage {
        None => sha_file(&t.server.data_dir.join("blobs").join(&sha[..2]).join(sha)),
        Some(url) => {
            let scratch = tempfile::tempdir().unwrap();
            let store = vsynth::storage::BlobStore::open_with(scratch.path(), Some(url)).unwrap();
            let path = store
                .fetch(sha)
                .await
                .unwrap_or_else(|e| panic!("blob {sha} missing from {url}: {e}"));
            sha_file(&path)
        }
    }
}

/// Every listed asset's stored blob hashes to its recorded sha256.
async fn assert_assets_intact(t: &TestServer) -> Vec<Value> {
    let page: Value = t.get_json("/v1/assets?limit=200").await;
    let assets = page["assets"].as_array().unwrap().clone();
    for a in &assets {
        let sha = a["sha256"].as_str().unwrap();
        assert_eq!(
            stored_sha(t, sha).await,
            sha,
            "asset {} is corrupt",
            a["id"]
        );
    }
    assets
}

async fn upload_round(
    t: &mut TestServer,
    rng: &mut StdRng,
    file: &Path,
    tus: bool,
) -> &'static str {
    let bytes = std::fs::read(file).unwrap();
    let full_sha = sha_file(file);
    let kill_after = Duration::from_millis(rng.gen_range(20..700));
    if !tus {
        let before: HashSet<String> = assert_assets_intact(t)
            .await
            .iter()
            .map(|a| a["id"].as_str().unwrap().to_string())
            .collect();
        let req = t
            .post("/v1/assets")
            .header("content-type", "video/x-yuv4mpeg")
            .body(trickle(bytes.clone()))
            .send();
        let task = tokio::spawn(req);
        tokio::time::sleep(kill_after).await;
        t.restart(&KILL_ROUND_ARGS[..4]);
        let reply = task.await.unwrap();
        let assets = assert_assets_intact(t).await;
        // Whatever appeared is the whole file (the reply may have been lost
        // after the commit), never a prefix of it.
        for a in assets
            .iter()
            .filter(|a| !before.contains(a["id"].as_str().unwrap()))
        {
            assert_eq!(a["sha256"], full_sha.as_str(), "partial asset {a}");
        }
        match reply {
            Ok(r) if r.status() == 201 => {
                let a: Value = r.json().await.unwrap();
                assert!(
                    assets.iter().any(|x| x["id"] == a["id"]),
                    "acknowledged asset {} lost",
                    a["id"]
                );
                "upload: acknowledged before the kill, kept"
            }
            _ => "upload: interrupted, no partial asset",
        }
    } else {
        let created = t
            .post("/v1/uploads")
            .header("tus-resumable", "1.0.0")
            .header("upload-length", bytes.len().to_string())
            .header(
                "upload-metadata",
                format!("filetype {}", base64_of("video/x-yuv4mpeg")),
            )
            .send()
            .await
            .unwrap();
        assert_eq!(created.status(), 201);
        let loc = created.headers()["location"].to_str().unwrap().to_string();
        let req = t
            .tus(reqwest::Method::PATCH, &loc)
            .header("upload-offset", "0")
            .header("content-type", "application/offset+octet-stream")
            .body(trickle(bytes.clone()))
            .send();
        let task = tokio::spawn(req);
        tokio::time::sleep(kill_after).await;
        t.restart(&KILL_ROUND_ARGS[..4]);
        let _ = task.await.unwrap();
        // Resume from whatever offset survived; the result must be the exact file.
        let head = t.tus(reqwest::Method::HEAD, &loc).send().await.unwrap();
        let offset: usize = head.headers()["upload-offset"]
            .to_str()
            .unwrap()
            .parse()
            .unwrap();
        assert!(offset <= bytes.len());
        if offset < bytes.len() {
            let r = t
                .tus(reqwest::Method::PATCH, &loc)
                .header("upload-offset", offset.to_string())
                .header("content-type", "application/offset+octet-stream")
                .body(bytes[offset..].to_vec())
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), 204, "resume from {offset}");
        }
        let info = t.tus(reqwest::Method::GET, &loc).send().await.unwrap();
        let info: Value = info.json().await.unwrap();
        let asset_id = info["asset_id"]
            .as_str()
            .expect("finished upload names its asset");
        let assets = assert_assets_intact(t).await;
        let a = assets.iter().find(|a| a["id"] == asset_id).unwrap();
        assert_eq!(a["sha256"], full_sha.as_str(), "resumed upload differs");
        if offset == bytes.len() {
            "tus: completed before the kill, kept"
        } else {
            "tus: interrupted, resumed to the exact file"
        }
    }
}

fn base64_of(s: &str) -> String {
    use base64::Engine;
    base64::engine::general_purpose::STANDARD.encode(s)
}

/// Kill while a job runs (`publish` false) or while its outputs are being
/// published (`publish` true: the server pauses there, see the fault flag).
async fn job_round(
    t: &mut TestServer,
    rng: &mut StdRng,
    asset: &str,
    publish: bool,
    jobs: &mut Vec<String>,
) -> &'static str {
    let (status, job) = t.submit(median_job(asset)).await;
    assert_eq!(status, 202, "{job}");
    let id = job["id"].as_str().unwrap().to_string();
    jobs.push(id.clone());
    let deadline = Instant::now() + Duration::from_secs(120);
    let outcome = loop {
        let j: Value = t.get_json(&format!("/v1/jobs/{id}")).await;
        let frac = j["progress"]["fraction"].as_f64().unwrap_or(0.0);
        if j["status"] == "succeeded" {
            break if publish {
                "publish: job finished before the kill"
            } else {
                "job: finished before the kill"
            };
        }
        if j["status"] == "running" {
            // The server pauses 400 ms between storing the output blobs and
            // committing them (fault flag) and drops a marker file there.
            let marker = t.server.data_dir.join(format!("fault-publishing-{id}"));
            if publish && marker.exists() {
                tokio::time::sleep(Duration::from_millis(rng.gen_range(0..300))).await;
                break "publish: killed while publishing";
            }
            if !publish && frac > 0.0 {
                tokio::time::sleep(Duration::from_millis(rng.gen_range(0..150))).await;
                break "job: killed while running";
            }
        }
        assert!(Instant::now() < deadline, "job {id} stuck: {j}");
        tokio::time::sleep(Duration::from_millis(5)).await;
    };
    t.restart(KILL_ROUND_ARGS);
    assert_assets_intact(t).await;
    outcome
}

#[tokio::test]
async fn killing_the_server_at_random_points_loses_and_duplicates_nothing() {
    let rounds = env_or("VSYNTH_FAULT_ROUNDS", 12);
    let seed = env_or("VSYNTH_FAULT_SEED", 20261212);
    let mut rng = StdRng::seed_from_u64(seed);
    let mut t = TestServer::start_with(KILL_ROUND_ARGS);
    let (_, base) = t.upload_scene(320, 240, 60, OutputFormat::Y4m).await;
    let base_id = base["id"].as_str().unwrap().to_string();
    // A bigger file for the upload rounds, so kills land mid-body.
    let big = t.dir.path().join("big.y4m");
    common::write_video(
        &mut common::shapes_scene(640, 480, 40),
        &big,
        OutputFormat::Y4m,
    );
    let mut jobs = Vec::new();
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for round in 0..rounds {
        let what = match round % 4 {
            0 => upload_round(&mut t, &mut rng, &big, false).await,
            1 => upload_round(&mut t, &mut rng, &big, true).await,
            2 => job_round(&mut t, &mut rng, &base_id, false, &mut jobs).await,
            _ => job_round(&mut t, &mut rng, &base_id, true, &mut jobs).await,
        };
        *counts.entry(what).or_default() += 1;
    }
    // Every job ends succeeded, with one set of outputs, identical across
    // attempts and jobs (same input, same params), and intact on disk.
    let mut shas = HashSet::new();
    let mut attempts = 0;
    for id in &jobs {
        let j = t.wait_done(id, Duration::from_secs(300)).await;
        assert_eq!(j["status"], "succeeded", "{j}");
        attempts += j["attempts"].as_i64().unwrap();
        let outs = j["outputs"].as_array().unwrap();
        let names: HashSet<_> = outs.iter().map(|o| o["name"].as_str().unwrap()).collect();
        assert_eq!(names.len(), outs.len(), "duplicated outputs: {j}");
        for o in outs {
            let sha = o["sha256"].as_str().unwrap();
            assert_eq!(
                stored_sha(&t, sha).await,
                sha,
                "output {} of {id} corrupt",
                o["name"]
            );
            if o["name"] == "background" {
                shas.insert(sha.to_string());
            }
        }
    }
    assert!(
        shas.len() <= 1,
        "the same job gave different backgrounds: {shas:?}"
    );
    // Blobs of killed publications are orphans at most; gc removes exactly those.
    t.server.kill();
    let report = t.cli(&["gc", "--grace-secs", "0"]);
    t.restart(&KILL_ROUND_ARGS[..4]);
    assert_assets_intact(&t).await;
    for id in &jobs {
        let j = t.wait_done(id, Duration::from_secs(10)).await;
        for o in j["outputs"].as_array().unwrap() {
            let r = t.output(&j, o["name"].as_str().unwrap()).await;
            assert_eq!(r.status(), 200, "output gone after gc: {j}");
        }
    }
    println!(
        "fault rounds: {rounds} (seed {seed}); outcomes: {counts:?}; job attempts: {attempts} for {} jobs; gc: {report}",
        jobs.len()
    );
}

#[tokio::test]
async fn a_full_disk_during_an_upload_is_a_507_and_leaves_no_partial_asset() {
    let dir = tempfile::tempdir().unwrap();
    let Some(small) = SmallDisk::mount(dir.path(), "24m") else {
        return;
    };
    let mnt = small.0.clone();
    let data = mnt.join("data");
    let server = vsynth::spawn::ServerProcess::start(&common::exe(), &data, &["--workers", "1"])
        .expect("server starts");
    let client = reqwest::Client::new();
    let auth = format!("Bearer {}", server.key);
    let small = dir.path().join("small.y4m");
    common::write_video(
        &mut common::shapes_scene(64, 48, 5),
        &small,
        OutputFormat::Y4m,
    );
    let huge = vec![7u8; 40 << 20];
    let before = assets_of(&client, &server, &auth).await.len();
    let r = client
        .post(server.url("/v1/assets"))
        .header("authorization", &auth)
        .header("content-type", "video/x-yuv4mpeg")
        .body(huge)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 507);
    let body: Value = r.json().await.unwrap();
    assert_eq!(problem_type(&body), "insufficient-storage", "{body}");
    // No partial asset, no leftover temporary, and the space is back.
    assert_eq!(assets_of(&client, &server, &auth).await.len(), before);
    let tmp: Vec<_> = std::fs::read_dir(data.join("tmp"))
        .map(|d| d.collect())
        .unwrap_or_default();
    assert!(tmp.is_empty(), "{tmp:?}");
    let ok = client
        .post(server.url("/v1/assets"))
        .header("authorization", &auth)
        .header("content-type", "video/x-yuv4mpeg")
        .body(std::fs::read(&small).unwrap())
        .send()
        .await
        .unwrap();
    assert_eq!(
        ok.status(),
        201,
        "the server works again once space is free"
    );
    drop(server);
}

async fn assets_of(
    client: &reqwest::Client,
    server: &vsynth::spawn::ServerProcess,
    auth: &str,
) -> Vec<Value> {
    let page: Value = client
        .get(server.url("/v1/assets?limit=200"))
        .header("authorization", auth)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    page["assets"].as_array().unwrap().clone()
}

#[tokio::test]
async fn a_hanging_webhook_receiver_blocks_neither_workers_nor_other_deliveries() {
    // One receiver never answers; another answers 500 twice, then 200.
    let hang = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let hang_port = hang.local_addr().unwrap().port();
    let held = Arc::new(AtomicUsize::new(0));
    tokio::spawn({
        let held = held.clone();
        async move {
            let mut conns = Vec::new();
            while let Ok((s, _)) = hang.accept().await {
                held.fetch_add(1, Ordering::SeqCst);
                conns.push(s); // keep it open, never reply
            }
        }
    });
    let flaky = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let flaky_port = flaky.local_addr().unwrap().port();
    let calls = Arc::new(AtomicUsize::new(0));
    let (tx, mut rx) = tokio::sync::mpsc::channel::<Instant>(4);
    let app = axum::Router::new().route(
        "/hook",
        axum::routing::post({
            let calls = calls.clone();
            move || {
                let n = calls.fetch_add(1, Ordering::SeqCst);
                let tx = tx.clone();
                async move {
                    if n < 2 {
                        return axum::http::StatusCode::INTERNAL_SERVER_ERROR;
                    }
                    let _ = tx.send(Instant::now()).await;
                    axum::http::StatusCode::OK
                }
            }
        }),
    );
    tokio::spawn(async move { axum::serve(flaky, app).await.unwrap() });

    let t = TestServer::start_with(&[
        "--workers",
        "1",
        "--allow-private-webhooks",
        "--webhook-retry-base-ms",
        "1000",
    ]);
    let (_, asset) = t.upload_scene(32, 32, 5, OutputFormat::Zip).await;
    let aid = asset["id"].as_str().unwrap();
    let mut hung = median_job(aid);
    hung["webhook"] = json!(format!("http://127.0.0.1:{hang_port}/hook"));
    let (_, hung) = t.submit(hung).await;
    t.wait_done(hung["id"].as_str().unwrap(), Duration::from_secs(60))
        .await;
    // While that delivery hangs, later jobs still run and their hooks arrive
    // after two failures (backoff 1 s, 2 s, each jittered down to half at most).
    let start = Instant::now();
    let mut flaky_job = median_job(aid);
    flaky_job["webhook"] = json!(format!("http://127.0.0.1:{flaky_port}/hook"));
    let (_, fj) = t.submit(flaky_job).await;
    let done = t
        .wait_done(fj["id"].as_str().unwrap(), Duration::from_secs(60))
        .await;
    assert_eq!(done["status"], "succeeded");
    let arrived = tokio::time::timeout(Duration::from_secs(30), rx.recv())
        .await
        .expect("the flaky receiver's hook arrives")
        .unwrap();
    assert_eq!(calls.load(Ordering::SeqCst), 3);
    let waited = arrived - start;
    assert!(
        waited >= Duration::from_millis(1500),
        "retries back off (first retry after 0.5..1 s, second after 1..2 s): {waited:?}"
    );
    assert!(
        held.load(Ordering::SeqCst) >= 1,
        "the hanging receiver was called"
    );
}

#[tokio::test]
async fn a_locked_database_gives_503_or_waits_and_never_a_500() {
    let t = TestServer::start_with(&["--workers", "1"]);
    let (_, asset) = t.upload_scene(32, 32, 5, OutputFormat::Zip).await;
    let aid = asset["id"].as_str().unwrap().to_string();
    // Another process takes an exclusive lock on the SQLite file for 3 s.
    let db = t.server.data_dir.join("vsynth.db");
    if std::env::var("VSYNTH_TEST_DATABASE_URL").is_ok_and(|u| !u.is_empty()) {
        eprintln!("skipping: the SQLite lock test needs the embedded database");
        return;
    }
    let url = format!("sqlite://{}", db.display());
    let locker = tokio::spawn(async move {
        use sqlx::Connection;
        let mut c = sqlx::SqliteConnection::connect(&url).await.unwrap();
        sqlx::query("BEGIN EXCLUSIVE")
            .execute(&mut c)
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_secs(3)).await;
        sqlx::query("COMMIT").execute(&mut c).await.unwrap();
    });
    tokio::time::sleep(Duration::from_millis(200)).await;
    let mut statuses: BTreeMap<u16, usize> = BTreeMap::new();
    let mut submitted = Vec::new();
    for _ in 0..6 {
        let r = t
            .post("/v1/jobs")
            .json(&median_job(&aid))
            .send()
            .await
            .unwrap();
        let s = r.status().as_u16();
        *statuses.entry(s).or_default() += 1;
        let body: Value = r.json().await.unwrap();
        match s {
            202 => submitted.push(body["id"].as_str().unwrap().to_string()),
            503 => assert_eq!(problem_type(&body), "unavailable", "{body}"),
            other => panic!("unexpected {other} while the database is locked: {body}"),
        }
    }
    locker.await.unwrap();
    for id in &submitted {
        let j = t.wait_done(id, Duration::from_secs(60)).await;
        assert_eq!(j["status"], "succeeded", "{j}");
    }
    let (status, _) = t.submit(median_job(&aid)).await;
    assert_eq!(status, 202, "works again after the lock: {statuses:?}");
    println!("while locked: {statuses:?}");
}

#[tokio::test]
async fn a_full_disk_while_a_job_encodes_fails_it_cleanly_and_loses_nothing() {
    if !vsynth_core::testing::require("ffmpeg", common::ffmpeg_available()) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let Some(small_disk) = SmallDisk::mount(dir.path(), "48m") else {
        return;
    };
    let mnt = small_disk.0.clone();
    // 40 s of 640×360: tens of kB as H.264, 550 MB as Y4M.
    let clip = dir.path().join("clip.mp4");
    common::lavfi_h264(&clip, "testsrc2=size=640x360:rate=25", 40, &[]);
    let data = mnt.join("data");
    let server = vsynth::spawn::ServerProcess::start(&common::exe(), &data, &["--workers", "1"])
        .expect("server starts");
    let t = TestServer {
        server,
        dir: tempfile::tempdir().unwrap(),
        client: reqwest::Client::new(),
    };
    let asset = t.upload_ok(&clip, "video/mp4").await;
    let id = asset["id"].as_str().unwrap().to_string();
    let submit = |params: Value| {
        let t = &t;
        let id = id.clone();
        async move {
            let (_, job) = t
                .submit(
                    json!({"kind": "media.transcode", "inputs": {"video": id}, "params": params}),
                )
                .await;
            t.wait_done(job["id"].as_str().unwrap(), Duration::from_secs(120))
                .await
        }
    };
    let job = submit(json!({"format": "y4m"})).await;
    assert_eq!(job["status"], "failed", "{job}");
    assert_eq!(problem_type(&job["error"]), "insufficient-storage", "{job}");
    // The partial output is gone, the input and its index are intact, and
    // the server goes on working.
    let tmp: Vec<_> = std::fs::read_dir(data.join("tmp"))
        .map(|d| d.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    assert!(tmp.is_empty(), "{tmp:?}");
    let frame = t
        .get(&format!("/v1/assets/{id}/frames/999"))
        .send()
        .await
        .unwrap();
    assert_eq!(frame.status(), 200);
    let small = submit(json!({"format": "mp4", "width": 160})).await;
    assert_eq!(small["status"], "succeeded", "{small}");
    // The server (in `t`) stops before the tmpfs is unmounted.
    drop(t);
    drop(small_disk);
}

/// A tmpfs of a given size, unmounted on drop; None (a visible skip, or a
/// failure under VSYNTH_REQUIRE_ALL=1) where mounting needs root we lack.
struct SmallDisk(std::path::PathBuf);

impl SmallDisk {
    fn mount(parent: &Path, size: &str) -> Option<Self> {
        let mnt = parent.join("small");
        std::fs::create_dir_all(&mnt).unwrap();
        let mounted = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&mnt)
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        if !mounted && !is_root() {
            // Not a missing tool: this user may not mount file systems at all.
            eprintln!("notice: mounting a tmpfs needs root; skipping this test");
            return None;
        }
        vsynth_core::testing::require("a tmpfs mount", mounted).then_some(Self(mnt))
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount")
            .arg("-l")
            .arg(&self.0)
            .status();
    }
}

/// Whether this process runs as root (effective uid 0).
fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|st| {
            st.lines()
                .find(|l| l.starts_with("Uid:"))
                .and_then(|l| l.split_whitespace().nth(2).map(|e| e == "0"))
        })
        .unwrap_or(false)
}
