//! The media layer through the API: no raw copy of a video on disk,
//! exact frame counts, encoded outputs and per-request transcodes.

mod common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use common::*;
use serde_json::json;
use vsynth::storage::dir_bytes;

fn require_ffmpeg() -> bool {
    vsynth_core::testing::require("ffmpeg", ffmpeg_available())
}

#[tokio::test]
async fn a_tiny_upload_that_decodes_to_gigabytes_costs_no_disk() {
    if !require_ffmpeg() {
        return;
    }
    let t = TestServer::start();
    // 300 black 3840×2160 frames: ~50 kB of H.264, 7.5 GB as raw RGB.
    let bomb = t.dir.path().join("bomb.mp4");
    lavfi_h264(&bomb, "color=black:s=3840x2160:r=25", 12, &[]);
    let upload = std::fs::metadata(&bomb).unwrap().len();
    assert!(upload < 1_000_000, "{upload}");
    let data = t.dir.path().join("data");
    let before = dir_bytes(&data);
    let asset = t.upload_ok(&bomb, "video/mp4").await;
    assert_eq!(asset["video"]["frame_count"], 300);
    let id = asset["id"].as_str().unwrap();
    for n in [0, 299, 150] {
        let r = t
            .get(&format!("/v1/assets/{id}/frames/{n}"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200);
        let png = r.bytes().await.unwrap();
        let img = image::load_from_memory(&png).unwrap();
        assert_eq!((img.width(), img.height()), (3840, 2160));
    }
    let grown = dir_bytes(&data) - before;
    // The cache gauge counts the frame index, and nothing like a frame.
    let metrics = t.get_text("/metrics").await;
    let cache: u64 = metrics
        .lines()
        .find_map(|l| l.strip_prefix("vsynth_cache_bytes "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no vsynth_cache_bytes in {metrics}"));
    assert!(cache > 0 && cache < 100_000, "cache {cache} bytes");
    // The stored upload plus its frame index; no decoded frames.
    assert!(
        grown < upload + 1_000_000,
        "the data dir grew by {grown} bytes for a {upload}-byte upload"
    );
}

#[tokio::test]
async fn an_asset_counts_the_frames_that_decode_and_serves_every_one() {
    if !require_ffmpeg() {
        return;
    }
    let Some(avi) = vsynth_core::testing::shared_file("video/traffic_overpass.avi") else {
        return;
    };
    let t = TestServer::start();
    let asset = t.upload_ok(&avi, "video/x-msvideo").await;
    // The container says 1 702 packets; 1 699 frames decode.
    assert_eq!(asset["video"]["frame_count"], 1699);
    let id = asset["id"].as_str().unwrap();
    let last = t
        .get(&format!("/v1/assets/{id}/frames/1698"))
        .send()
        .await
        .unwrap();
    assert_eq!(last.status(), 200);
    let past = t
        .get(&format!("/v1/assets/{id}/frames/1699"))
        .send()
        .await
        .unwrap();
    assert_eq!(past.status(), 404);
}

#[tokio::test]
async fn video_outputs_are_stored_as_mp4_and_other_formats_are_transcoded_per_request() {
    if !require_ffmpeg() {
        return;
    }
    let t = TestServer::start();
    let (_scene, asset) = t
        .upload_scene(96, 64, 30, vsynth_core::video::OutputFormat::Y4m)
        .await;
    let aid = asset["id"].as_str().unwrap();
    let job = t
        .run_ok(
            json!({"kind": "media.transcode", "inputs": {"video": aid}, "params": {"format": "y4m"}}),
            Duration::from_secs(300),
        )
        .await;
    assert_eq!(job["outputs"][0]["media_type"], "video/x-yuv4mpeg");
    // A pipeline's video output: encoded when it is published.
    let (s, _) = t
        .submit(json!({"kind": "traffic.propose", "inputs": {"video": aid}, "output": {"crf": 99}}))
        .await;
    assert_eq!(s, 422);
    let (s, body) = t
        .submit(json!({"kind": "traffic.propose", "inputs": {"video": aid}, "output": {"format": "avi"}}))
        .await;
    assert_eq!(s, 422, "{body}");
    let encoded = t
        .run_ok(
            json!({"kind": "media.transcode", "inputs": {"video": aid}, "params": {"format": "mp4"}}),
            Duration::from_secs(300),
        )
        .await;
    let out = &encoded["outputs"][0];
    assert_eq!(out["media_type"], "video/mp4");
    let url = out["url"].as_str().unwrap();
    let mp4 = t.get(url).send().await.unwrap().bytes().await.unwrap();
    assert_eq!(&mp4[4..8], b"ftyp");
    let frame = t.get(&format!("{url}/frames/29")).send().await.unwrap();
    assert_eq!(frame.status(), 200);
    let y4m = t.get(&format!("{url}?format=y4m")).send().await.unwrap();
    assert_eq!(y4m.status(), 200);
    // Streamed as ffmpeg writes it: no length known in advance.
    assert!(
        y4m.headers().get("content-length").is_none(),
        "{:?}",
        y4m.headers()
    );
    let y4m = y4m.bytes().await.unwrap();
    assert!(y4m.starts_with(b"YUV4MPEG2 W96 H64"), "{:?}", &y4m[..20]);
    // 30 frames of 96×64 4:2:0, each behind a `FRAME` line.
    assert_eq!(y4m.windows(6).filter(|w| w == b"FRAME\n").count(), 30);
    let mkv = t.get(&format!("{url}?format=mkv")).send().await.unwrap();
    assert_eq!(mkv.status(), 200);
    assert_eq!(mkv.headers()["content-type"], "video/x-matroska");
    let mkv = mkv.bytes().await.unwrap();
    assert_eq!(&mkv[..4], [0x1a, 0x45, 0xdf, 0xa3], "an EBML header");
    // The other way: a stored Y4M as a fragmented MP4 that browsers play.
    let y4m_url = job["outputs"][0]["url"].as_str().unwrap();
    let mp4 = t
        .get(&format!("{y4m_url}?format=mp4"))
        .send()
        .await
        .unwrap();
    assert_eq!(mp4.status(), 200);
    let mp4 = mp4.bytes().await.unwrap();
    assert_eq!(&mp4[4..8], b"ftyp");
    assert!(mp4.windows(4).any(|w| w == b"moof"), "a fragmented MP4");
    // The transcode was for that response only: nothing derived was kept.
    let derived: Vec<PathBuf> = walk(&t.dir.path().join("data"))
        .into_iter()
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.contains("derived") || n.starts_with("as."))
        })
        .collect();
    assert!(derived.is_empty(), "{derived:?}");
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(walk(&p));
            } else {
                out.push(p);
            }
        }
    }
    out
}

#[tokio::test]
async fn a_damaged_group_of_pictures_is_a_warning_naming_the_frames_not_a_failure() {
    if !require_ffmpeg() {
        return;
    }
    let t = TestServer::start();
    let clean = t.dir.path().join("clean.mp4");
    lavfi_h264(&clean, "testsrc2=size=320x180:rate=25", 20, &["-g", "50"]);
    // Overwrite 2 % of the file in its middle with noise: a group of
    // pictures that does not decode, with good ones on both sides.
    let mut bytes = std::fs::read(&clean).unwrap();
    let (start, len) = (bytes.len() / 2, bytes.len() / 50);
    let mut x: u32 = 12345;
    for b in &mut bytes[start..start + len] {
        x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
        *b = (x >> 24) as u8;
    }
    let bad = t.dir.path().join("damaged.mp4");
    std::fs::write(&bad, &bytes).unwrap();
    let asset = t.upload_ok(&bad, "video/mp4").await;
    let count = asset["video"]["frame_count"].as_u64().unwrap();
    assert!(count < 500 && count > 400, "{count} frames");
    let warnings: Vec<String> = asset["video"]["warnings"]
        .as_array()
        .unwrap_or_else(|| panic!("no warnings in {asset}"))
        .iter()
        .map(|w| w.as_str().unwrap().to_string())
        .collect();
    assert!(
        warnings.iter().any(|w| w.contains("did not decode")),
        "{warnings:?}"
    );
    // The frame before the first gap, the one after it, and the last.
    let after: u64 = warnings[0]
        .split("frame ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no frame number in {}", warnings[0]));
    let id = asset["id"].as_str().unwrap();
    for n in [after, after + 1, count - 1] {
        let r = t
            .get(&format!("/v1/assets/{id}/frames/{n}"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "frame {n}");
    }
    // A pipeline reads through the damage and says so.
    let job = t.run_ok(median_job(id), Duration::from_secs(300)).await;
    let job_warnings = job["warnings"].to_string();
    assert!(job_warnings.contains("did not decode"), "{job_warnings}");
}

/// A `testsrc2` H.264 clip of `secs` seconds written by ffmpeg.
fn encoded_clip(dir: &Path, name: &str, secs: u32, size: &str) -> PathBuf {
    let path = dir.join(name);
    lavfi_h264(&path, &format!("testsrc2=size={size}:rate=25"), secs, &[]);
    path
}

fn metric(text: &str, name: &str) -> u64 {
    text.lines()
        .find_map(|l| l.strip_prefix(&format!("{name} ")))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no {name} in {text}"))
}

#[tokio::test]
async fn local_copies_of_shared_objects_stay_under_the_cache_cap_and_come_back_on_use() {
    if !require_ffmpeg() {
        return;
    }
    let shared = tempfile::tempdir().unwrap();
    let url = format!("file://{}", shared.path().display());
    let clips_dir = tempfile::tempdir().unwrap();
    let clips: Vec<PathBuf> = (0..3)
        .map(|i| encoded_clip(clips_dir.path(), &format!("c{i}.mp4"), 5 + i, "640x360"))
        .collect();
    let largest = clips
        .iter()
        .map(|c| std::fs::metadata(c).unwrap().len())
        .max()
        .unwrap();
    // The cache holds a clip and a half: two of the three copies must go.
    let cap = largest * 3 / 2;
    let t = TestServer::start_with(&["--storage", &url, "--cache-max-bytes", &cap.to_string()]);
    let mut ids = Vec::new();
    for clip in &clips {
        let a = t.upload_ok(clip, "video/mp4").await;
        ids.push(a["id"].as_str().unwrap().to_string());
    }
    let data = t.dir.path().join("data");
    let metrics = t.get_text("/metrics").await;
    assert!(metric(&metrics, "vsynth_cache_bytes") <= cap, "{metrics}");
    assert_eq!(metric(&metrics, "vsynth_cache_max_bytes"), cap);
    assert!(
        metric(&metrics, "vsynth_cache_evictions_total") >= 2,
        "{metrics}"
    );
    assert!(dir_bytes(&data.join("blobs")) <= cap);
    // The first clip was evicted here; it is still in the shared store and
    // its frames are served (fetched and indexed again).
    for id in &ids {
        let r = t
            .get(&format!("/v1/assets/{id}/frames/100"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200);
    }
    // A job holds its input for its whole run, and the cap holds afterwards.
    t.run_ok(median_job(&ids[0]), Duration::from_secs(300))
        .await;
    let metrics = t.get_text("/metrics").await;
    assert!(metric(&metrics, "vsynth_cache_bytes") <= cap, "{metrics}");
}

#[tokio::test]
async fn frame_indexes_are_evicted_past_the_cap_and_rebuilt_when_needed() {
    if !require_ffmpeg() {
        return;
    }
    // Local blobs are the truth and never evicted; indexes are cache. The
    // cap is set to one and a half indexes once the size of one is known.
    let mut t = TestServer::start();
    let clip = encoded_clip(t.dir.path(), "i0.mp4", 20, "64x36");
    let mut ids = vec![t.upload_ok(&clip, "video/mp4").await["id"]
        .as_str()
        .unwrap()
        .to_string()];
    let one = metric(&t.get_text("/metrics").await, "vsynth_cache_bytes");
    assert!(one > 1000, "an index of 500 frames is {one} bytes");
    let cap = one * 3 / 2;
    t.restart(&["--cache-max-bytes", &cap.to_string()]);
    for i in 1..3 {
        let clip = encoded_clip(t.dir.path(), &format!("i{i}.mp4"), 20 + i, "64x36");
        ids.push(
            t.upload_ok(&clip, "video/mp4").await["id"]
                .as_str()
                .unwrap()
                .to_string(),
        );
    }
    let data = t.dir.path().join("data");
    let metrics = t.get_text("/metrics").await;
    assert!(metric(&metrics, "vsynth_cache_bytes") <= cap, "{metrics}");
    assert!(
        metric(&metrics, "vsynth_cache_evictions_total") >= 1,
        "{metrics}"
    );
    let indexes = walk(&data.join("cache")).len();
    assert!(indexes < 3, "{indexes} indexes kept");
    // Without a shared store the local blobs are the only copy: never evicted.
    let shared = std::env::var("VSYNTH_TEST_STORAGE").is_ok_and(|s| !s.is_empty());
    if !shared {
        assert_eq!(walk(&data.join("blobs")).len(), 3, "a blob was evicted");
    }
    for id in &ids {
        let r = t
            .get(&format!("/v1/assets/{id}/frames/480"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200);
    }
}

#[tokio::test]
async fn the_storage_quota_counts_the_derived_data_kept_for_a_tenants_videos() {
    if !require_ffmpeg() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let clip = encoded_clip(dir.path(), "q.mp4", 20, "64x36");
    let len = std::fs::metadata(&clip).unwrap().len();
    // Room for the clip and 100 bytes: the clip's frame index (500 frames,
    // kilobytes) uses them up, so even a tiny document no longer fits.
    let quota = (len + 100).to_string();
    let t = TestServer::start_with(&["--tenant-max-storage-bytes", &quota]);
    t.upload_ok(&clip, "video/mp4").await;
    let doc = dir.path().join("doc.json");
    std::fs::write(&doc, b"{\"a\": 1}").unwrap();
    let r = t.upload(&doc, "application/json").await;
    assert_eq!(r.status(), 507);
}

#[tokio::test]
async fn frames_from_a_decoder_kept_open_between_requests_are_the_frames_asked_for() {
    if !require_ffmpeg() {
        return;
    }
    let t = TestServer::start();
    // Keyframes every 25 frames, so the order below steps forward inside a
    // group, jumps back across groups and returns.
    let clip = t.dir.path().join("scrub.mp4");
    lavfi_h264(
        &clip,
        "testsrc2=size=320x240:rate=25",
        3,
        &["-preset", "veryfast", "-g", "25"],
    );
    let asset = t.upload_ok(&clip, "video/mp4").await;
    let id = asset["id"].as_str().unwrap().to_string();
    let frame = |n: u64| {
        let url = format!("/v1/assets/{id}/frames/{n}");
        let req = t.get(&url);
        async move {
            let r = req.send().await.unwrap();
            assert_eq!(r.status(), 200, "frame {n}");
            let png = r.bytes().await.unwrap();
            image::load_from_memory(&png).unwrap().to_rgb8()
        }
    };
    let mut seen: Vec<(u64, image::RgbImage)> = Vec::new();
    for n in [10, 11, 12, 3, 60, 11, 74, 0, 12, 10] {
        let img = frame(n).await;
        if let Some((_, first)) = seen.iter().find(|(m, _)| *m == n) {
            assert!(
                first.as_raw() == img.as_raw(),
                "frame {n} differs between two requests"
            );
        }
        for (m, other) in &seen {
            if *m != n {
                assert!(
                    other.as_raw() != img.as_raw(),
                    "frames {m} and {n} came back identical"
                );
            }
        }
        seen.push((n, img));
    }
    // Each answer is the frame a fresh decoder gives (ffmpeg's CLI, to
    // within its RGB conversion's rounding).
    for n in [11u64, 60] {
        let out = std::process::Command::new("ffmpeg")
            .args(["-v", "error", "-i"])
            .arg(&clip)
            .args(["-vf", &format!("select=eq(n\\,{n})"), "-frames:v", "1"])
            .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
            .output()
            .unwrap();
        assert!(out.status.success());
        let (_, ours) = seen.iter().find(|(m, _)| *m == n).unwrap();
        assert_eq!(out.stdout.len(), ours.as_raw().len());
        let mad = out
            .stdout
            .iter()
            .zip(ours.as_raw())
            .map(|(a, b)| f64::from(a.abs_diff(*b)))
            .sum::<f64>()
            / out.stdout.len() as f64;
        assert!(
            mad < 3.0,
            "frame {n}: mean abs difference {mad:.2} from ffmpeg's"
        );
    }
}
