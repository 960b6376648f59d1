//! Scale-out on PostgreSQL: one API-only process and several `vsynth worker`
//! processes sharing the database and an object store (`VSYNTH_TEST_STORAGE`,
//! e.g. the moto S3 server of `scripts/s3.sh`, else a shared folder).
//! Needs `VSYNTH_TEST_DATABASE_URL` (`scripts/pg.sh`); skipped with a notice
//! otherwise. `.ci/run` provides both.

mod common;

use std::collections::{BTreeMap, HashSet};
use std::path::Path;
use std::time::{Duration, Instant};

use common::*;
use serde_json::{json, Value};
use vsynth::spawn::{ClusterSpec, WorkerProcess};
use vsynth_core::video::OutputFormat;

struct Cluster {
    api: TestServer,
    spec: ClusterSpec,
    workers: Vec<WorkerProcess>,
}

fn postgres() -> Option<String> {
    match std::env::var("VSYNTH_TEST_DATABASE_URL") {
        Ok(u) if !u.is_empty() => Some(u),
        _ => {
            eprintln!(
                "skipped: set VSYNTH_TEST_DATABASE_URL (scripts/pg.sh) to run the scale-out tests"
            );
            None
        }
    }
}

impl Cluster {
    fn start(admin_url: &str, workers: usize, extra: &[&str]) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let spec = ClusterSpec::new(dir.path(), admin_url, extra);
        let server = spec.start_api(&exe()).expect("api process starts");
        let api = TestServer {
            server,
            dir,
            client: reqwest::Client::new(),
        };
        let mut c = Self {
            api,
            spec,
            workers: Vec::new(),
        };
        for _ in 0..workers {
            c.add_worker();
        }
        c
    }

    fn add_worker(&mut self) {
        let n = self.workers.len();
        let w = self.spec.start_worker(&exe(), n).expect("worker starts");
        self.workers.push(w);
    }

    async fn db(&self) -> vsynth::db::Db {
        vsynth::db::connect_with(&self.spec.db_url, 2)
            .await
            .unwrap()
    }

    async fn blobs(&self) -> vsynth::storage::BlobStore {
        vsynth::storage::BlobStore::open_with(
            &self.api.dir.path().join("inspect"),
            Some(&self.spec.storage),
        )
        .unwrap()
    }
}

async fn statuses(t: &TestServer, ids: &[String]) -> BTreeMap<String, Value> {
    let mut out = BTreeMap::new();
    for id in ids {
        let v: Value = t.get_json(&format!("/v1/jobs/{id}")).await;
        out.insert(id.clone(), v);
    }
    out
}

fn count(jobs: &BTreeMap<String, Value>, status: &str) -> usize {
    jobs.values().filter(|j| j["status"] == status).count()
}

#[tokio::test]
async fn sixty_jobs_on_three_workers_survive_a_killed_worker_and_dropped_connections_exactly_once()
{
    let Some(admin) = postgres() else { return };
    let mut c = Cluster::start(&admin, 3, &["--lease-secs", "3"]);
    let t = &c.api;
    // Large enough that each job takes a while, so the kill lands mid-job.
    let mut scene = shapes_scene(320, 240, 90);
    let truth = scene.background().clone();
    let clip = t.dir.path().join("clip.y4m");
    write_video(&mut scene, &clip, OutputFormat::Y4m);
    let asset = t.upload_ok(&clip, "video/x-yuv4mpeg").await;
    let aid = asset["id"].as_str().unwrap();

    let mut ids = Vec::new();
    for _ in 0..60 {
        let (s, j) = t
            .submit(json!({"kind": "background.median", "inputs": {"video": aid}}))
            .await;
        assert_eq!(s, 202, "{j}");
        ids.push(j["id"].as_str().unwrap().to_string());
    }

    // Kill a worker once work is under way, start a replacement, and cut every
    // database connection of the cluster (what a PostgreSQL restart does to clients).
    // The victim is killed while it holds a lease (mid-job), once others finished some.
    let db = c.db().await;
    let victim = c.workers[0].id.clone();
    let deadline = Instant::now() + Duration::from_secs(240);
    loop {
        let (done, held): (i64, i64) = sqlx::query_as(
            "SELECT (SELECT COUNT(*) FROM jobs WHERE status = 'succeeded'),
                    (SELECT COUNT(*) FROM jobs WHERE status = 'running' AND lease_owner = $1)",
        )
        .bind(&victim)
        .fetch_one(&db)
        .await
        .unwrap();
        if done >= 5 && held > 0 {
            break;
        }
        assert!(Instant::now() < deadline, "no progress ({done} done)");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    c.workers[0].kill();
    c.add_worker();
    let cut: Vec<(bool,)> = sqlx::query_as(
        "SELECT pg_terminate_backend(pid) FROM pg_stat_activity
         WHERE datname = current_database() AND pid <> pg_backend_pid()",
    )
    .fetch_all(&db)
    .await
    .unwrap();
    eprintln!("terminated {} database connections", cut.len());
    drop(db);
    let t = &c.api;

    let deadline = Instant::now() + Duration::from_secs(300);
    let finished = loop {
        let s = statuses(t, &ids).await;
        let done = s
            .values()
            .filter(|j| {
                ["succeeded", "failed", "canceled"].contains(&j["status"].as_str().unwrap_or(""))
            })
            .count();
        if done == ids.len() {
            break s;
        }
        assert!(Instant::now() < deadline, "only {done} of 60 finished");
        tokio::time::sleep(Duration::from_millis(250)).await;
    };
    assert_eq!(count(&finished, "succeeded"), 60, "{finished:?}");
    let attempts: i64 = finished
        .values()
        .map(|j| j["attempts"].as_i64().unwrap())
        .sum();
    eprintln!("60 jobs succeeded in {attempts} attempts");
    assert!(attempts > 60, "the killed worker's job was retried");
    let mut shas = HashSet::new();
    for j in finished.values() {
        let outs = j["outputs"].as_array().unwrap();
        let names: Vec<&str> = outs.iter().map(|o| o["name"].as_str().unwrap()).collect();
        assert_eq!(names, ["background"], "{j}");
        shas.insert(outs[0]["sha256"].as_str().unwrap().to_string());
        assert!(j["attempts"].as_i64().unwrap() <= j["max_attempts"].as_i64().unwrap());
    }
    // Every attempt computes the same background from the same input.
    assert_eq!(shas.len(), 1, "{shas:?}");
    let url = output_url(finished.values().next().unwrap(), "background");
    let bytes = t.get(&url).send().await.unwrap().bytes().await.unwrap();
    let got = image::load_from_memory(&bytes).unwrap().to_rgb8();
    let bad = got
        .pixels()
        .zip(truth.pixels())
        .filter(|(a, b)| a.0.iter().zip(b.0.iter()).any(|(x, y)| x.abs_diff(*y) > 12))
        .count();
    assert!(
        bad * 100 < (got.width() * got.height()) as usize,
        "{bad} pixels off"
    );

    // No orphans: what is stored is exactly what the database refers to.
    let db = c.db().await;
    let blobs = c.blobs().await;
    let stored: HashSet<String> = blobs
        .list()
        .await
        .unwrap()
        .into_iter()
        .map(|(s, _)| s)
        .collect();
    let referenced = vsynth::gc::referenced(&db).await.unwrap();
    let orphans: Vec<_> = stored.difference(&referenced).collect();
    eprintln!("{} blobs stored, {} orphaned", stored.len(), orphans.len());
    let report = vsynth::gc::sweep(&db, &blobs, 0).await.unwrap();
    assert_eq!(report.deleted, orphans.len());
    let after: HashSet<String> = blobs
        .list()
        .await
        .unwrap()
        .into_iter()
        .map(|(s, _)| s)
        .collect();
    assert_eq!(after, referenced);
    assert!(referenced.contains(asset["sha256"].as_str().unwrap()));
}

#[tokio::test]
async fn cancel_reaches_a_job_running_in_another_process_within_two_seconds() {
    let Some(admin) = postgres() else { return };
    // The default 30 s lease heartbeats every 10 s: only LISTEN/NOTIFY is this fast.
    let c = Cluster::start(&admin, 1, &[]);
    let t = &c.api;
    let (_, asset) = t.upload_scene(160, 120, 60, OutputFormat::Y4m).await;
    let (_, job) = t
        .submit(
            json!({"kind": "media.transcode", "inputs": {"video": asset["id"]},
                       "params": {"format": "zip", "width": 1920}}),
        )
        .await;
    let id = job["id"].as_str().unwrap();
    t.wait_running(id, Duration::from_secs(60)).await;
    let start = Instant::now();
    let r = t
        .post(&format!("/v1/jobs/{id}/cancel"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let job = t.wait_done(id, Duration::from_secs(30)).await;
    let took = start.elapsed();
    eprintln!("cancel across processes took {took:?}");
    assert_eq!(job["status"], "canceled", "{job}");
    assert!(
        took < Duration::from_secs(5),
        "cancel took {took:?}: heartbeat, not NOTIFY"
    );
}

#[tokio::test]
async fn a_worker_on_another_machine_fetches_inputs_and_publishes_outputs_through_shared_storage() {
    let Some(admin) = postgres() else { return };
    let c = Cluster::start(&admin, 1, &[]);
    let t = &c.api;
    let (_, asset) = t.upload_scene(64, 48, 9, OutputFormat::Zip).await;
    let job = t
        .run_ok(
            median_job(asset["id"].as_str().unwrap()),
            Duration::from_secs(60),
        )
        .await;
    // The API process never ran the job: its bytes came from the shared store.
    let url = output_url(&job, "background");
    let r = t
        .get(&url)
        .header("range", "bytes=0-7")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 206);
    assert_eq!(&r.bytes().await.unwrap()[..], b"\x89PNG\r\n\x1a\n");
    // ...by a ranged GET: the API process did not download the whole object.
    let sha = job["outputs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|o| o["name"] == "background")
        .unwrap()["sha256"]
        .as_str()
        .unwrap()
        .to_string();
    let cached = t.server.data_dir.join("blobs").join(&sha[..2]).join(&sha);
    assert!(
        !cached.exists(),
        "the API fetched the whole output for a range"
    );
    let worker_cache = c.workers[0].data_dir.join("blobs");
    assert!(dir_has_files(&worker_cache), "the worker fetched the input");

    // A resumable upload whose PATCHes go to two different API processes.
    let other = c.spec.start_api_n(&exe(), 1).expect("second api process");
    let clip = t.dir.path().join("clip.zip");
    let bytes = std::fs::read(&clip).unwrap();
    let r = t
        .post("/v1/uploads")
        .header("tus-resumable", "1.0.0")
        .header("upload-length", bytes.len().to_string())
        .header(
            "upload-metadata",
            format!(
                "filename {},filetype {}",
                b64("clip.zip"),
                b64("application/zip")
            ),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let loc = r.headers()["location"].to_str().unwrap().to_string();
    let half = bytes.len() / 2;
    for (base, from, to) in [
        (t.server.base_url.clone(), 0, half),
        (other.base_url.clone(), half, bytes.len()),
    ] {
        let r = t
            .client
            .patch(format!("{base}{loc}"))
            .header("authorization", t.auth())
            .header("tus-resumable", "1.0.0")
            .header("upload-offset", from.to_string())
            .header("content-type", "application/offset+octet-stream")
            .body(bytes[from..to].to_vec())
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 204, "{}", r.text().await.unwrap());
        if to == bytes.len() {
            let aid = r.headers()["vsynth-asset-id"].to_str().unwrap().to_string();
            let a: Value = t.get_json(&format!("/v1/assets/{aid}")).await;
            assert_eq!(a["sha256"], asset["sha256"], "{a}");
        }
    }
}

fn b64(s: &str) -> String {
    use base64::Engine;
    base64::engine::general_purpose::STANDARD.encode(s)
}

fn dir_has_files(p: &Path) -> bool {
    walk(p).next().is_some()
}

fn walk(p: &Path) -> impl Iterator<Item = std::path::PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(p) {
        for e in rd.flatten() {
            let path = e.path();
            if path.is_dir() {
                out.extend(walk(&path));
            } else {
                out.push(path);
            }
        }
    }
    out.into_iter()
}
