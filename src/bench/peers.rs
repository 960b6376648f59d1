//! `vsynth bench peers --json` (issue #20): vsynth's kernels side by side
//! with the classic implementations (OpenCV, numpy) on identical inputs
//! generated in the run.
//!
//! vsynth's kernel is called directly; the peer runs through
//! `scripts/peers.py` (opencv-python-headless + numpy), which receives the
//! inputs as raw files and a JSON request in a temporary directory, times
//! its calls and answers with its times and outputs. Quality figures are
//! computed here, against the truth, for both sides. Times are medians of
//! several repetitions with one and two threads (vsynth: a rayon pool of
//! that size; OpenCV: `cv2.setNumThreads`). When python3, numpy or cv2 is
//! missing the pair reports `<pair>_skipped = 1` and no peer figures.
//!
//! Metric names: `<pair>_vsynth_ms`, `<pair>_peer_ms`, `<pair>_speedup`
//! (peer time ÷ vsynth time; two threads) and the same with `_1t` (one
//! thread); quality figures beside them.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::Matrix3;
use serde::Deserialize;

mod homography;
mod lk;
mod median;
mod poisson;
mod register;
mod segment;

pub type Metrics = BTreeMap<String, f64>;
pub type BenchError = Box<dyn std::error::Error + Send + Sync>;

/// Every pair, in order; a pair's failure is an error (a skipped peer is not).
/// `VSYNTH_PEERS_PAIRS` (e.g. `homography,lk`) runs only the pairs it names.
pub fn run(quick: bool) -> Result<Metrics, BenchError> {
    let peer = Peer::from_env();
    let only = std::env::var("VSYNTH_PEERS_PAIRS").ok();
    let wanted = |pair: &str| {
        only.as_deref()
            .is_none_or(|list| list.split(',').any(|p| p.trim() == pair))
    };
    let mut m = Metrics::new();
    if wanted("homography") {
        m.extend(homography::run(&peer, quick)?);
    }
    if wanted("median") {
        m.extend(median::run(&peer, quick)?);
    }
    if wanted("lk") {
        m.extend(lk::run(&peer, quick)?);
    }
    if wanted("poisson") {
        m.extend(poisson::run(&peer, quick)?);
    }
    if wanted("register") {
        m.extend(register::run(&peer, quick)?);
    }
    if wanted("segment") {
        m.extend(segment::run(quick)?);
    }
    Ok(m)
}

/// Thread counts of every figure: one and two.
pub const THREADS: [usize; 2] = [1, 2];

/// How to call the peer script.
#[derive(Debug, Clone)]
pub struct Peer {
    pub python: String,
    pub script: PathBuf,
}

impl Peer {
    /// `VSYNTH_PYTHON` (default `python3`) and `VSYNTH_PEERS_SCRIPT`
    /// (default `scripts/peers.py` of this source tree).
    pub fn from_env() -> Self {
        Self {
            python: std::env::var("VSYNTH_PYTHON").unwrap_or_else(|_| "python3".into()),
            script: std::env::var_os("VSYNTH_PEERS_SCRIPT")
                .map(PathBuf::from)
                .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/peers.py")),
        }
    }

    /// Run the script on `request` (written into `dir`). `Missing` when the
    /// interpreter, the script, numpy or cv2 is not there; an error when the
    /// peer ran and failed.
    pub fn call(&self, dir: &Path, request: &serde_json::Value) -> Result<PeerOutcome, BenchError> {
        if !self.script.is_file() {
            return Ok(PeerOutcome::Missing(format!(
                "peer script {} not found",
                self.script.display()
            )));
        }
        let req_path = dir.join("request.json");
        std::fs::write(&req_path, serde_json::to_vec(request)?)?;
        let out = match std::process::Command::new(&self.python)
            .arg(&self.script)
            .arg(&req_path)
            .stdin(std::process::Stdio::null())
            .output()
        {
            Ok(o) => o,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Ok(PeerOutcome::Missing(format!("{} not found", self.python)))
            }
            Err(e) => return Err(e.into()),
        };
        let stdout = String::from_utf8_lossy(&out.stdout);
        match out.status.code() {
            Some(0) => Ok(PeerOutcome::Ran(parse_reply(&stdout)?)),
            Some(3) => Ok(PeerOutcome::Missing(
                error_of(&stdout).unwrap_or_else(|| "peer unavailable".into()),
            )),
            _ => Err(format!(
                "peer script failed ({}): {}{}",
                out.status,
                error_of(&stdout).unwrap_or_default(),
                String::from_utf8_lossy(&out.stderr)
            )
            .into()),
        }
    }
}

fn error_of(stdout: &str) -> Option<String> {
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).ok()?;
    Some(v.get("error")?.as_str()?.to_string())
}

/// What the peer answered.
#[derive(Debug)]
pub enum PeerOutcome {
    Ran(PeerReply),
    Missing(String),
}

/// The script's answer: every repetition's time, per method and thread count.
#[derive(Debug, Clone, Deserialize)]
pub struct PeerReply {
    pub pair: String,
    pub peer: String,
    pub times_ms: BTreeMap<String, BTreeMap<String, Vec<f64>>>,
    #[serde(default)]
    pub outputs: serde_json::Value,
}

impl PeerReply {
    /// Median time of `method` with `threads` threads (recomputed from the
    /// repetitions, not trusted from the script).
    pub fn median_ms(&self, method: &str, threads: usize) -> Result<f64, BenchError> {
        let v = self
            .times_ms
            .get(method)
            .and_then(|t| t.get(&threads.to_string()))
            .filter(|v| !v.is_empty())
            .ok_or_else(|| format!("peer reply has no times for {method} at {threads} threads"))?;
        Ok(median_of(v))
    }

    pub fn output(&self, method: &str) -> Result<&serde_json::Value, BenchError> {
        self.outputs
            .get(method)
            .ok_or_else(|| format!("peer reply has no output for {method}").into())
    }
}

/// Parse and check the script's JSON answer.
pub fn parse_reply(stdout: &str) -> Result<PeerReply, BenchError> {
    let reply: PeerReply = serde_json::from_str(stdout.trim())
        .map_err(|e| format!("peer reply is not the expected JSON ({e}): {stdout}"))?;
    for (m, by_t) in &reply.times_ms {
        for (t, v) in by_t {
            if v.is_empty() || v.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(format!("peer reply: bad times for {m} at {t} threads: {v:?}").into());
            }
        }
    }
    Ok(reply)
}

/// The median (upper middle for an even count) of times.
pub fn median_of(v: &[f64]) -> f64 {
    super::median(v.to_vec())
}

/// `f` run `reps` times; every duration in milliseconds and the last result.
pub fn time_ms<R>(reps: usize, mut f: impl FnMut() -> R) -> (Vec<f64>, R) {
    let mut times = Vec::with_capacity(reps);
    let mut out = None;
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        let r = std::hint::black_box(f());
        times.push(t.elapsed().as_secs_f64() * 1e3);
        out = Some(r);
    }
    (times, out.expect("at least one repetition"))
}

/// Run `f` inside a rayon pool of `threads` threads.
pub fn in_pool<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> Result<R, BenchError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    Ok(pool.install(f))
}

/// vsynth and peer medians (ms) at each of [`THREADS`] → `<pair>_vsynth_ms`,
/// `<pair>_peer_ms`, `<pair>_speedup` and their `_1t` variants.
pub fn speed_metrics(pair: &str, vsynth_ms: [f64; 2], peer_ms: [f64; 2]) -> Metrics {
    let mut m = Metrics::new();
    for (i, suffix) in ["_1t", ""].iter().enumerate() {
        m.insert(format!("{pair}_vsynth_ms{suffix}"), vsynth_ms[i]);
        m.insert(format!("{pair}_peer_ms{suffix}"), peer_ms[i]);
        m.insert(format!("{pair}_speedup{suffix}"), peer_ms[i] / vsynth_ms[i]);
    }
    m
}

/// The metrics of a pair whose peer is missing: `<pair>_skipped = 1` and the
/// vsynth figures only (printed notice on stderr).
pub fn skipped(pair: &str, why: &str, vsynth_ms: [f64; 2]) -> Metrics {
    eprintln!("notice: peers/{pair}: peer unavailable ({why}); pair skipped");
    Metrics::from([
        (format!("{pair}_skipped"), 1.0),
        (format!("{pair}_vsynth_ms_1t"), vsynth_ms[0]),
        (format!("{pair}_vsynth_ms"), vsynth_ms[1]),
    ])
}

/// RMS distance in pixels between `π(H_est p)` and `π(H_true p)` over an
/// `n × n` grid of points spanning `[0, w] × [0, h]`; infinite when a grid
/// point maps to infinity under the estimate.
pub fn grid_error(h_est: &Matrix3<f64>, h_true: &Matrix3<f64>, w: f64, h: f64, n: usize) -> f64 {
    let n = n.max(2);
    let mut sum = 0.0;
    for i in 0..n {
        for j in 0..n {
            let p = [w * i as f64 / (n - 1) as f64, h * j as f64 / (n - 1) as f64];
            let a = vsynth_core::homography::apply(h_est, p);
            let b = vsynth_core::homography::apply(h_true, p);
            let d2 = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
            if !d2.is_finite() {
                return f64::INFINITY;
            }
            sum += d2;
        }
    }
    (sum / (n * n) as f64).sqrt()
}

/// A 3×3 matrix from the peer's JSON rows.
pub fn matrix_from_json(v: &serde_json::Value) -> Option<Matrix3<f64>> {
    let rows = v.as_array()?;
    if rows.len() != 3 {
        return None;
    }
    let mut m = Matrix3::zeros();
    for (r, row) in rows.iter().enumerate() {
        let row = row.as_array()?;
        if row.len() != 3 {
            return None;
        }
        for (c, x) in row.iter().enumerate() {
            m[(r, c)] = x.as_f64()?;
        }
    }
    Some(m)
}

/// A raw little-endian input file for the peer and its JSON description.
pub fn write_raw(
    dir: &Path,
    name: &str,
    dtype: &str,
    shape: &[usize],
    bytes: &[u8],
) -> Result<serde_json::Value, BenchError> {
    let path = dir.join(name);
    let mut f = std::io::BufWriter::new(std::fs::File::create(&path)?);
    f.write_all(bytes)?;
    f.flush()?;
    Ok(serde_json::json!({"path": path, "dtype": dtype, "shape": shape}))
}

/// `f64` values as little-endian bytes.
pub fn f64_bytes(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// `f32` values as little-endian bytes.
pub fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A temporary directory for one pair's files.
pub fn scratch(pair: &str) -> Result<tempfile::TempDir, BenchError> {
    Ok(tempfile::Builder::new()
        .prefix(&format!("vsynth-peers-{pair}-"))
        .tempdir()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_error_of_the_truth_is_zero_and_a_shift_is_measured_in_pixels() {
        let h = Matrix3::new(1.02, 0.01, 5.0, -0.01, 0.99, 3.0, 1e-5, 2e-5, 1.0);
        assert!(grid_error(&h, &h, 640.0, 480.0, 11) < 1e-12);
        let shift = Matrix3::new(1.0, 0.0, 0.3, 0.0, 1.0, -0.4, 0.0, 0.0, 1.0) * h;
        let e = grid_error(&shift, &h, 640.0, 480.0, 11);
        assert!((e - 0.5).abs() < 1e-9, "{e}");
        // A scale error grows toward the corners: RMS over the grid, not one point.
        let s = Matrix3::new(1.001, 0.0, 0.0, 0.0, 1.001, 0.0, 0.0, 0.0, 1.0);
        let e = grid_error(&s, &Matrix3::identity(), 640.0, 480.0, 11);
        assert!(e > 0.2 && e < 0.5, "{e}");
        let singular = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0);
        assert!(grid_error(&singular, &h, 640.0, 480.0, 11).is_infinite());
    }

    #[test]
    fn a_peer_reply_is_parsed_and_its_medians_recomputed_from_the_repetitions() {
        let r = parse_reply(
            r#"{"pair":"homography","peer":"opencv 5.1.0","numpy":"2.0",
                "times_ms":{"ransac":{"1":[3.0,1.0,2.0],"2":[0.5,0.7,0.6]}},
                "median_ms":{"ransac":{"1":99.0}},
                "outputs":{"ransac":{"h":[[1,0,0],[0,1,0],[0,0,1]],"inliers":600}}}"#,
        )
        .unwrap();
        assert_eq!(r.median_ms("ransac", 1).unwrap(), 2.0);
        assert_eq!(r.median_ms("ransac", 2).unwrap(), 0.6);
        assert!(r.median_ms("magsac", 2).is_err());
        let h = matrix_from_json(&r.output("ransac").unwrap()["h"]).unwrap();
        assert_eq!(h, Matrix3::identity());
        assert!(r.output("magsac").is_err());
    }

    #[test]
    fn a_malformed_or_negative_peer_reply_is_an_error() {
        assert!(parse_reply("Traceback (most recent call last)").is_err());
        assert!(
            parse_reply(r#"{"pair":"lk","peer":"x","times_ms":{"pyrlk":{"1":[-1.0]}}}"#).is_err()
        );
        assert!(parse_reply(r#"{"pair":"lk","peer":"x","times_ms":{"pyrlk":{"1":[]}}}"#).is_err());
        assert!(matrix_from_json(&serde_json::json!([[1, 0], [0, 1]])).is_none());
        assert!(matrix_from_json(&serde_json::json!(null)).is_none());
    }

    #[test]
    fn a_missing_script_or_interpreter_is_reported_as_missing_not_as_a_pass() {
        let dir = scratch("test").unwrap();
        let no_script = Peer {
            python: "python3".into(),
            script: dir.path().join("absent.py"),
        };
        let req = serde_json::json!({"pair": "median"});
        assert!(matches!(
            no_script.call(dir.path(), &req).unwrap(),
            PeerOutcome::Missing(_)
        ));
        let script = dir.path().join("peer.py");
        std::fs::write(&script, "print('{}')").unwrap();
        let no_python = Peer {
            python: "/nonexistent/python3-for-vsynth-tests".into(),
            script,
        };
        assert!(matches!(
            no_python.call(dir.path(), &req).unwrap(),
            PeerOutcome::Missing(_)
        ));
        // The script's own "cv2 unavailable" answer (exit 3) is a skip too;
        // any other failure is an error, not a skip.
        let no_cv2 = dir.path().join("no_cv2.py");
        std::fs::write(
            &no_cv2,
            "import sys\nprint('{\"error\": \"cv2 unavailable\"}')\nsys.exit(3)\n",
        )
        .unwrap();
        let crashing = dir.path().join("crash.py");
        std::fs::write(&crashing, "raise SystemExit(1)\n").unwrap();
        if std::process::Command::new("python3")
            .arg("-V")
            .output()
            .is_ok()
        {
            let p = Peer {
                python: "python3".into(),
                script: no_cv2,
            };
            match p.call(dir.path(), &req).unwrap() {
                PeerOutcome::Missing(why) => assert_eq!(why, "cv2 unavailable"),
                PeerOutcome::Ran(r) => panic!("ran: {r:?}"),
            }
            let p = Peer {
                python: "python3".into(),
                script: crashing,
            };
            assert!(p.call(dir.path(), &req).is_err());
        } else {
            // Fails under VSYNTH_REQUIRE_ALL=1, else a visible skip.
            vsynth_core::testing::require("python3", false);
        }
        let m = skipped("median", "test", [2.0, 1.0]);
        assert_eq!(m["median_skipped"], 1.0);
        assert!(!m.contains_key("median_peer_ms") && !m.contains_key("median_speedup"));
    }

    #[test]
    fn speed_metrics_divide_the_peer_time_by_ours_per_thread_count() {
        let m = speed_metrics("homography", [4.0, 2.0], [2.0, 1.0]);
        assert_eq!(m["homography_speedup_1t"], 0.5);
        assert_eq!(m["homography_speedup"], 0.5);
        assert_eq!(m["homography_vsynth_ms"], 2.0);
        assert_eq!(m["homography_peer_ms_1t"], 2.0);
    }

    #[test]
    fn a_pool_runs_with_the_requested_thread_count() {
        assert_eq!(in_pool(1, rayon::current_num_threads).unwrap(), 1);
        assert_eq!(in_pool(2, rayon::current_num_threads).unwrap(), 2);
    }
}
