//! Shared helpers for the integration tests: a real server child process on an
//! ephemeral port with a fresh data dir, and small procedural media files.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use vsynth::spawn::ServerProcess;
use vsynth_core::video::{self, FrameSource, MediaLimits, OutputFormat};
use vsynth_scenes::shapes::{ShapesParams, ShapesScene};

pub struct TestServer {
    pub server: ServerProcess,
    pub dir: tempfile::TempDir,
    pub client: reqwest::Client,
}

pub fn exe() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_vsynth"))
}

impl TestServer {
    pub fn start() -> Self {
        Self::start_with(&[])
    }

    pub fn start_with(args: &[&str]) -> Self {
        let dir = tempfile::tempdir().expect("tempdir");
        let server =
            ServerProcess::start(&exe(), &dir.path().join("data"), args).expect("server starts");
        Self {
            server,
            dir,
            client: reqwest::Client::new(),
        }
    }

    /// Restart on the same data dir (after a kill).
    pub fn restart(&mut self, args: &[&str]) {
        self.server.kill();
        self.server = ServerProcess::start(&exe(), &self.server.data_dir.clone(), args)
            .expect("server restarts");
    }

    pub fn url(&self, path: &str) -> String {
        self.server.url(path)
    }

    pub fn auth(&self) -> String {
        format!("Bearer {}", self.server.key)
    }

    pub fn get(&self, path: &str) -> reqwest::RequestBuilder {
        self.client
            .get(self.url(path))
            .header("authorization", self.auth())
    }

    /// A tus request (`Tus-Resumable: 1.0.0`, authorised) to `path`.
    /// GET `path` with the bootstrap key and parse the JSON answer.
    /// GET `path` (with the key) as text.
    pub async fn get_text(&self, path: &str) -> String {
        self.get(path)
            .send()
            .await
            .expect("GET")
            .text()
            .await
            .expect("body")
    }

    pub async fn get_json(&self, path: &str) -> Value {
        self.get(path)
            .send()
            .await
            .expect("an answer")
            .json()
            .await
            .expect("a JSON body")
    }

    pub fn tus(&self, method: reqwest::Method, path: &str) -> reqwest::RequestBuilder {
        self.client
            .request(method, self.url(path))
            .header("authorization", self.auth())
            .header("tus-resumable", "1.0.0")
    }

    pub fn post(&self, path: &str) -> reqwest::RequestBuilder {
        self.client
            .post(self.url(path))
            .header("authorization", self.auth())
    }

    pub async fn upload(&self, path: &Path, content_type: &str) -> reqwest::Response {
        let key = self.server.key.clone();
        self.upload_as(&key, path, content_type).await
    }

    /// [`Self::upload`] as the tenant of `key`.
    pub async fn upload_as(&self, key: &str, path: &Path, content_type: &str) -> reqwest::Response {
        let bytes = std::fs::read(path).expect("read fixture");
        self.client
            .post(self.url("/v1/assets"))
            .header("authorization", format!("Bearer {key}"))
            .header("content-type", content_type)
            .body(bytes)
            .send()
            .await
            .expect("upload request")
    }

    pub async fn upload_ok(&self, path: &Path, content_type: &str) -> Value {
        let r = self.upload(path, content_type).await;
        let status = r.status();
        let body: Value = r.json().await.expect("json");
        assert_eq!(status, 201, "upload failed: {body}");
        body
    }

    pub async fn submit(&self, body: Value) -> (u16, Value) {
        let r = self
            .post("/v1/jobs")
            .json(&body)
            .send()
            .await
            .expect("submit");
        let s = r.status().as_u16();
        (s, r.json().await.expect("json"))
    }

    /// Poll until the job is terminal (long-polling), or panic after `timeout`.
    pub async fn wait_done(&self, id: &str, timeout: Duration) -> Value {
        let key = self.server.key.clone();
        self.wait_done_as(&key, id, timeout).await
    }

    /// [`Self::wait_done`] as the tenant of `key`.
    pub async fn wait_done_as(&self, key: &str, id: &str, timeout: Duration) -> Value {
        let deadline = Instant::now() + timeout;
        loop {
            let job: Value = self
                .client
                .get(self.url(&format!("/v1/jobs/{id}?wait=5")))
                .header("authorization", format!("Bearer {key}"))
                .send()
                .await
                .expect("get job")
                .json()
                .await
                .expect("json");
            let status = job["status"].as_str().unwrap_or("");
            if ["succeeded", "failed", "canceled"].contains(&status) {
                return job;
            }
            assert!(Instant::now() < deadline, "job {id} did not finish: {job}");
        }
    }

    /// Upload `frames` as a ZIP of PNG frames (`<name>.zip` in the test dir);
    /// returns the asset id.
    pub async fn upload_frames(
        &self,
        frames: &[vsynth_core::Frame],
        fps: f64,
        name: &str,
    ) -> String {
        let mut src = video::MemorySource::new(frames.to_vec(), fps).expect("frames of one size");
        let zip = self.dir.path().join(format!("{name}.zip"));
        write_video(&mut src, &zip, OutputFormat::Zip);
        self.upload_ok(&zip, "application/zip").await["id"]
            .as_str()
            .expect("an asset id")
            .to_string()
    }

    /// Write a procedural shapes clip in `format` into the test dir and upload it.
    pub async fn upload_scene(
        &self,
        width: u32,
        height: u32,
        frames: u64,
        format: OutputFormat,
    ) -> (ShapesScene, Value) {
        let mut scene = shapes_scene(width, height, frames);
        let name = format!("clip.{}", format.extension());
        let content_type = format.media_type();
        let path = self.dir.path().join(name);
        write_video(&mut scene, &path, format);
        let asset = self.upload_ok(&path, content_type).await;
        (scene, asset)
    }

    /// Submit a job, wait for it, and insist that it succeeded.
    pub async fn run_ok(&self, body: Value, timeout: Duration) -> Value {
        let (s, job) = self.submit(body).await;
        assert_eq!(s, 202, "{job}");
        let job = self.wait_done(job["id"].as_str().unwrap(), timeout).await;
        assert_eq!(job["status"], "succeeded", "{job}");
        job
    }

    /// Fetch output `name` of a finished job.
    pub async fn output(&self, job: &Value, name: &str) -> reqwest::Response {
        self.get(&output_url(job, name))
            .send()
            .await
            .expect("output")
    }

    /// Poll until the job is running.
    pub async fn wait_running(&self, id: &str, timeout: Duration) -> Value {
        let deadline = Instant::now() + timeout;
        loop {
            let job: Value = self
                .get(&format!("/v1/jobs/{id}"))
                .send()
                .await
                .unwrap()
                .json()
                .await
                .unwrap();
            if job["status"] == "running"
                && job["progress"]["fraction"].as_f64().unwrap_or(0.0) > 0.0
            {
                return job;
            }
            assert!(Instant::now() < deadline, "job {id} never ran: {job}");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
}

/// A small static-camera clip with an exactly known background.
pub fn shapes_scene(width: u32, height: u32, frames: u64) -> ShapesScene {
    ShapesScene::new(&ShapesParams {
        width,
        height,
        frames,
        noise_sigma: 0.0,
        ..ShapesParams::default()
    })
}

pub fn write_video(src: &mut dyn FrameSource, path: &Path, format: OutputFormat) {
    let info = src.info().clone();
    let limits = MediaLimits::default();
    let mut w = video::create_writer(path, format, info.width, info.height, info.fps, &limits)
        .expect("writer");
    for i in 0..info.frame_count {
        w.push(&src.frame(i).expect("frame")).expect("push");
    }
    w.finish().expect("finish");
}

pub fn ffmpeg_available() -> bool {
    let ok = video::ffmpeg_available(&MediaLimits::default());
    if !ok {
        eprintln!("notice: ffmpeg is not installed; skipping the MP4 parts of this test");
    }
    ok
}

pub fn problem_type(body: &Value) -> &str {
    body["type"]
        .as_str()
        .unwrap_or("")
        .rsplit('/')
        .next()
        .unwrap_or("")
}

pub fn median_job(asset: &str) -> Value {
    json!({"kind": "background.median", "inputs": {"video": asset}})
}

/// Output `name` of a finished job (its entry in `outputs`).
pub fn output_entry(job: &Value, name: &str) -> Value {
    job["outputs"]
        .as_array()
        .and_then(|o| o.iter().find(|o| o["name"] == name))
        .unwrap_or_else(|| panic!("no output {name} in {job}"))
        .clone()
}

/// The URL of output `name` of a finished job.
pub fn output_url(job: &Value, name: &str) -> String {
    output_entry(job, name)["url"].as_str().unwrap().to_string()
}

impl TestServer {
    /// Run `vsynth <args> --data-dir <the server's>` with the server's backend
    /// flags; asserts success and returns its stdout.
    pub fn cli(&self, args: &[&str]) -> String {
        let out = std::process::Command::new(exe())
            .args(args)
            .arg("--data-dir")
            .arg(&self.server.data_dir)
            .args(vsynth::spawn::backend_args(&self.server.data_dir, &[]))
            .output()
            .expect("the CLI runs");
        assert!(
            out.status.success(),
            "vsynth {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// Create an API key for a new tenant with the CLI (same database as the server).
    pub fn create_key(&self, name: &str) -> String {
        self.cli(&["keys", "create", "--name", name])
            .trim()
            .to_string()
    }

    /// Submit a job as the tenant of `key`.
    pub async fn submit_as(&self, key: &str, body: &Value) -> (u16, Value) {
        let r = self
            .client
            .post(self.url("/v1/jobs"))
            .header("authorization", format!("Bearer {key}"))
            .json(body)
            .send()
            .await
            .expect("submit");
        let s = r.status().as_u16();
        (s, r.json().await.expect("json"))
    }
}

/// Encode `secs` seconds of an ffmpeg lavfi `source` (e.g.
/// `testsrc2=size=320x180:rate=25`) as H.264 yuv420p into `path`, with extra
/// encoder arguments (`-g 50`); the default is the `ultrafast` preset.
pub fn lavfi_h264(path: &Path, source: &str, secs: u32, extra: &[&str]) {
    let st = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-nostdin", "-y", "-f", "lavfi", "-i", source])
        .args([
            "-t",
            &secs.to_string(),
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
        ])
        .args(if extra.is_empty() {
            &["-preset", "ultrafast"][..]
        } else {
            extra
        })
        .arg(path)
        .status()
        .expect("ffmpeg runs");
    assert!(st.success(), "ffmpeg could not encode {source}");
}
