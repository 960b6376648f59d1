//! Hostile files and params through the real server (issue #9): every case is
//! refused with a problem document in bounded time and memory, the server
//! stays healthy, and nothing outside its data dir is ever read.
//!
//! Cases refused at upload or submission must answer 4xx
//! `application/problem+json` with a `type`. Documents that are only parsed
//! when a job runs (motion capture) must make the job fail with an
//! `invalid-input` problem document instead. Each case prints one row of the
//! table kept in RELIABILITY.md ("## Hostile input").

mod common;

use std::io::Write;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::*;
use image::ImageEncoder;
use serde_json::{json, Value};
use vsynth_core::video::OutputFormat;

/// Longest any hostile request (or the job it queued) may take.
const BOUND: Duration = Duration::from_secs(20);
/// Peak resident memory the server may reach while handling all of this.
const MAX_PEAK_RSS_MB: u64 = 1536;
/// A token written into the secret file outside the data dir.
const SECRET: &str = "vsynth-hostile-secret-7f3a9c1e";

/// What a case must end in.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Expect {
    /// The upload itself is refused with this status.
    UploadRefused(u16),
    /// The upload is stored as a document; the job that reads it fails
    /// with an `invalid-input` problem document.
    JobFails,
    /// The upload is stored (the file is valid within the limits); reading
    /// its frame answers in bounded time and memory.
    StoredBounded,
}

/// One hostile file.
struct FileCase {
    name: &'static str,
    file: PathBuf,
    content_type: &'static str,
    expect: Expect,
    /// The job to run on a stored document (`{file}` is replaced by its id).
    job: Option<Value>,
}

/// Peak and current resident set of a process, in MiB, from /proc.
fn rss_mb(pid: u32) -> (u64, u64) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|kb| kb.parse::<u64>().ok())
            .map_or(0, |kb| kb / 1024)
    };
    (field("VmHWM:"), field("VmRSS:"))
}

/// The response's `Content-Type`, empty when absent.
fn content_type(r: &reqwest::Response) -> String {
    r.headers()
        .get("content-type")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string()
}

fn is_problem(resp_ct: &str, body: &Value) -> bool {
    resp_ct.starts_with("application/problem+json") && body["type"].as_str().is_some()
}

/// The server answers `/healthz` and accepts and probes a small ordinary video.
async fn assert_healthy(t: &TestServer, after: &str) {
    let r = t
        .client
        .get(t.url("/healthz"))
        .timeout(BOUND)
        .send()
        .await
        .unwrap_or_else(|e| panic!("after {after}: /healthz failed: {e}"));
    assert_eq!(r.status(), 200, "after {after}: /healthz");
    let path = t.dir.path().join("healthy.y4m");
    if !path.exists() {
        write_video(&mut shapes_scene(32, 24, 4), &path, OutputFormat::Y4m);
    }
    let r = t.upload(&path, "video/x-yuv4mpeg").await;
    assert_eq!(r.status(), 201, "after {after}: a normal upload fails");
}

/// Every byte the server wrote under its data dir, searched for the secret.
fn assert_secret_not_in(dir: &Path) {
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if let Ok(bytes) = std::fs::read(&p) {
                assert!(
                    !bytes.windows(SECRET.len()).any(|w| w == SECRET.as_bytes()),
                    "the secret from outside the data dir appears in {}",
                    p.display()
                );
            }
        }
    }
}

// ---------------------------------------------------------------- fixtures

fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xffff_ffffu32;
    for &b in bytes {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 == 1 {
                (c >> 1) ^ 0xedb8_8320
            } else {
                c >> 1
            };
        }
    }
    !c
}

fn png_chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    let mut body = kind.to_vec();
    body.extend_from_slice(data);
    out.extend_from_slice(&body);
    out.extend_from_slice(&crc32(&body).to_be_bytes());
}

/// A PNG whose header declares `w`×`h` RGB8 and whose IDAT is `idat`.
fn png_with_header(w: u32, h: u32, idat: &[u8]) -> Vec<u8> {
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    png_chunk(&mut out, b"IHDR", &ihdr);
    png_chunk(&mut out, b"IDAT", idat);
    png_chunk(&mut out, b"IEND", &[]);
    out
}

fn small_png() -> Vec<u8> {
    let img = image::RgbImage::from_pixel(16, 12, image::Rgb([40, 90, 200]));
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .unwrap();
    out
}

/// A ZIP entry: its name and a writer of its content.
type ZipEntry<'a> = (&'a str, &'a dyn Fn(&mut dyn Write));

fn zip_of(path: &Path, entries: &[ZipEntry]) {
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .compression_level(Some(1))
        .large_file(true);
    for (name, write) in entries {
        z.start_file(*name, opts).unwrap();
        write(&mut z);
    }
    z.finish().unwrap();
}

/// A tiny H.264 MP4 made by ffmpeg, cut to 40 % of its bytes.
fn truncated_mp4(dir: &Path) -> PathBuf {
    let full = dir.join("full.mp4");
    write_video(&mut shapes_scene(64, 48, 20), &full, OutputFormat::Mp4);
    let bytes = std::fs::read(&full).unwrap();
    let path = dir.join("truncated.mp4");
    std::fs::write(&path, &bytes[..bytes.len() * 2 / 5]).unwrap();
    path
}

/// A 16×16 raw-video MOV/MP4 whose sample entry and track header are
/// rewritten to declare 60000×60000 (still a few kilobytes).
fn huge_resolution_mp4(dir: &Path) -> PathBuf {
    let small = dir.join("small-raw.mp4");
    let st = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-f", "lavfi", "-i"])
        .arg("color=c=gray:s=16x16:r=25:d=0.2")
        .args(["-c:v", "rawvideo", "-pix_fmt", "rgb24", "-f", "mov"])
        .arg(&small)
        .status()
        .expect("ffmpeg runs");
    assert!(st.success());
    let mut b = std::fs::read(&small).unwrap();
    let find = |b: &[u8], tag: &[u8]| b.windows(4).position(|w| w == tag).expect("box");
    // Visual sample entry: type, 6 reserved, data ref (2), version, revision,
    // vendor, temporal and spatial quality, then width and height (16 bit).
    let raw = find(&b, b"raw ") + 4 + 6 + 2 + 2 + 2 + 4 + 4 + 4;
    b[raw..raw + 2].copy_from_slice(&60000u16.to_be_bytes());
    b[raw + 2..raw + 4].copy_from_slice(&60000u16.to_be_bytes());
    // tkhd v0: width and height (16.16 fixed) are its last 8 bytes (at +76 + 4).
    let tkhd = find(&b, b"tkhd") + 4 + 76;
    b[tkhd..tkhd + 4].copy_from_slice(&(60000u32 << 16).to_be_bytes());
    b[tkhd + 4..tkhd + 8].copy_from_slice(&(60000u32 << 16).to_be_bytes());
    let path = dir.join("huge-resolution.mp4");
    std::fs::write(&path, b).unwrap();
    path
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

/// A BVH whose hierarchy nests `n` joints.
fn deep_bvh(n: usize) -> String {
    let mut s = String::with_capacity(n * 40);
    s.push_str("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n");
    for i in 0..n {
        s.push_str("JOINT j");
        s.push_str(&i.to_string());
        s.push_str("\n{\nOFFSET 0 1 0\n");
    }
    s
}

fn nested_json(depth: usize) -> String {
    let mut s = "[".repeat(depth);
    s.push_str(&"]".repeat(depth));
    s
}

const CYCLIC_ASF: &str = ":version 1.10\n:name cyclic\n:units\n  angle deg\n:root\n  order TX TY TZ RX RY RZ\n  axis XYZ\n  position 0 0 0\n  orientation 0 0 0\n:bonedata\n  begin\n    name a\n    direction 0 1 0\n    length 1\n    axis 0 0 0 XYZ\n    dof rx\n  end\n  begin\n    name b\n    direction 0 1 0\n    length 1\n    axis 0 0 0 XYZ\n    dof rx\n  end\n:hierarchy\n  begin\n    a b\n    b a\n  end\n";

// ------------------------------------------------------------------ cases

fn file_cases(dir: &Path, secret: &Path, trap_port: u16, ffmpeg: bool) -> Vec<FileCase> {
    let mut cases = Vec::new();
    let doc_job = |format: &str| json!({"kind": "skeleton.import", "inputs": {"file": "{file}"}, "params": {"format": format}});
    if ffmpeg {
        cases.push(FileCase {
            name: "truncated MP4",
            file: truncated_mp4(dir),
            content_type: "video/mp4",
            expect: Expect::UploadRefused(422),
            job: None,
        });
        cases.push(FileCase {
            name: "MP4 declaring 60000x60000",
            file: huge_resolution_mp4(dir),
            content_type: "video/mp4",
            expect: Expect::UploadRefused(422),
            job: None,
        });
    }
    let secret_url = format!("file://{}", secret.display());
    cases.push(FileCase {
        name: "HLS playlist naming a local file",
        file: write(
            dir,
            "local.m3u8",
            format!("#EXTM3U\n#EXT-X-TARGETDURATION:10\n#EXTINF:10,\n{secret_url}\n#EXTINF:10,\n{}\n#EXT-X-ENDLIST\n", secret.display()).as_bytes(),
        ),
        content_type: "application/vnd.apple.mpegurl",
        expect: Expect::UploadRefused(415),
        job: None,
    });
    cases.push(FileCase {
        name: "HLS playlist as video/mp4, local file",
        file: write(
            dir,
            "local-as-mp4.m3u8",
            format!(
                "#EXTM3U\n#EXT-X-TARGETDURATION:10\n#EXTINF:10,\n{}\n#EXT-X-ENDLIST\n",
                secret.display()
            )
            .as_bytes(),
        ),
        content_type: "video/mp4",
        expect: Expect::UploadRefused(422),
        job: None,
    });
    cases.push(FileCase {
        name: "HLS playlist as video/mp4, URL",
        file: write(
            dir,
            "url.m3u8",
            format!("#EXTM3U\n#EXT-X-TARGETDURATION:10\n#EXTINF:10,\nhttp://127.0.0.1:{trap_port}/segment.ts\n#EXT-X-ENDLIST\n").as_bytes(),
        ),
        content_type: "video/mp4",
        expect: Expect::UploadRefused(422),
        job: None,
    });
    let mut disguised = vec![0u8; 16];
    disguised.extend_from_slice(
        format!("\n#EXTM3U\n#EXTINF:10,\n{}\n#EXTINF:10,\nhttp://127.0.0.1:{trap_port}/x.ts\n#EXT-X-ENDLIST\n", secret.display()).as_bytes(),
    );
    cases.push(FileCase {
        name: "playlist behind binary bytes",
        file: write(dir, "disguised.bin", &disguised),
        content_type: "application/octet-stream",
        expect: Expect::UploadRefused(422),
        job: None,
    });
    cases.push(FileCase {
        name: "ffconcat list naming a local file",
        file: write(
            dir,
            "list.ffconcat",
            format!("ffconcat version 1.0\nfile '{}'\n", secret.display()).as_bytes(),
        ),
        content_type: "video/mp4",
        expect: Expect::UploadRefused(422),
        job: None,
    });
    let png = small_png();
    let zip_slip = dir.join("slip.zip");
    zip_of(
        &zip_slip,
        &[
            ("000.png", &|w: &mut dyn Write| w.write_all(&png).unwrap()),
            ("../../etc/001.png", &|w: &mut dyn Write| {
                w.write_all(&png).unwrap()
            }),
        ],
    );
    cases.push(FileCase {
        name: "ZIP with ../ entries",
        file: zip_slip,
        content_type: "application/zip",
        expect: Expect::UploadRefused(422),
        job: None,
    });
    // A valid 16x12 PNG followed by 1 GiB of zeros: ~1 MB compressed.
    let bomb = dir.join("bomb.zip");
    zip_of(
        &bomb,
        &[("000.png", &|w: &mut dyn Write| {
            w.write_all(&png).unwrap();
            let zeros = vec![0u8; 1 << 20];
            for _ in 0..1024 {
                w.write_all(&zeros).unwrap();
            }
        })],
    );
    cases.push(FileCase {
        name: "ZIP decompression bomb (1 GiB entry)",
        file: bomb,
        content_type: "application/zip",
        expect: Expect::UploadRefused(422),
        job: None,
    });
    // 8192x8192 (the size limit) of zeros: 200 MB of pixels in ~200 KB.
    let big = {
        let img = image::RgbImage::new(8192, 8192);
        let mut out = Vec::new();
        image::codecs::png::PngEncoder::new_with_quality(
            &mut out,
            image::codecs::png::CompressionType::Fast,
            image::codecs::png::FilterType::NoFilter,
        )
        .write_image(img.as_raw(), 8192, 8192, image::ExtendedColorType::Rgb8)
        .unwrap();
        out
    };
    cases.push(FileCase {
        name: "PNG decompression bomb (8192x8192 zeros)",
        file: write(dir, "bomb.png", &big),
        content_type: "image/png",
        expect: Expect::StoredBounded,
        job: None,
    });
    cases.push(FileCase {
        name: "PNG header 100000x100000",
        file: write(
            dir,
            "huge.png",
            &png_with_header(100_000, 100_000, &[0x78, 0x9c, 0x03, 0, 0, 0, 0, 1]),
        ),
        content_type: "image/png",
        expect: Expect::UploadRefused(422),
        job: None,
    });
    cases.push(FileCase {
        name: "PNG header 100000x100000 in a ZIP",
        file: {
            let p = dir.join("huge-in.zip");
            let huge = png_with_header(100_000, 100_000, &[0x78, 0x9c, 0x03, 0, 0, 0, 0, 1]);
            zip_of(
                &p,
                &[("000.png", &|w: &mut dyn Write| w.write_all(&huge).unwrap())],
            );
            p
        },
        content_type: "application/zip",
        expect: Expect::UploadRefused(422),
        job: None,
    });
    cases.push(FileCase {
        name: "Y4M 4294967295x4294967295",
        file: write(
            dir,
            "overflow.y4m",
            b"YUV4MPEG2 W4294967295 H4294967295 F25:1 C444\nFRAME\n\0\0\0\0",
        ),
        content_type: "video/x-yuv4mpeg",
        expect: Expect::UploadRefused(422),
        job: None,
    });
    cases.push(FileCase {
        name: "Y4M 8192x8192 with 10 bytes of frame",
        file: write(
            dir,
            "short.y4m",
            b"YUV4MPEG2 W8192 H8192 F25:1 C444\nFRAME\n0123456789",
        ),
        content_type: "video/x-yuv4mpeg",
        expect: Expect::UploadRefused(422),
        job: None,
    });
    let mut many = b"YUV4MPEG2 W1 H1 F25:1 Cmono\n".to_vec();
    for _ in 0..100_001 {
        many.extend_from_slice(b"FRAME\n\x80");
    }
    cases.push(FileCase {
        name: "Y4M with 100001 frames (over the frame limit)",
        file: write(dir, "many.y4m", &many),
        content_type: "video/x-yuv4mpeg",
        expect: Expect::UploadRefused(422),
        job: None,
    });
    cases.push(FileCase {
        name: "BVH with 10^6 nested joints",
        file: write(dir, "deep.bvh", deep_bvh(1_000_000).as_bytes()),
        content_type: "text/plain",
        expect: Expect::JobFails,
        job: Some(doc_job("bvh")),
    });
    let mut wide = String::from("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 0\n");
    for i in 0..1_000_000 {
        wide.push_str(&format!("JOINT j{i}\n{{\nOFFSET 0 1 0\n}}\n"));
    }
    cases.push(FileCase {
        name: "BVH with 10^6 sibling joints",
        file: write(dir, "wide.bvh", wide.as_bytes()),
        content_type: "text/plain",
        expect: Expect::JobFails,
        job: Some(doc_job("bvh")),
    });
    cases.push(FileCase {
        name: "BVH with unbalanced hierarchy",
        file: write(
            dir,
            "unbalanced.bvh",
            b"HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n}\n}\nJOINT b\n{\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n\n",
        ),
        content_type: "text/plain",
        expect: Expect::JobFails,
        job: Some(doc_job("bvh")),
    });
    cases.push(FileCase {
        name: "BVH declaring 10^18 frames of no channels",
        file: write(
            dir,
            "frames.bvh",
            b"HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 0\n}\nMOTION\nFrames: 1000000000000000000\nFrame Time: 0.1\n",
        ),
        content_type: "text/plain",
        expect: Expect::JobFails,
        job: Some(doc_job("bvh")),
    });
    cases.push(FileCase {
        name: "ASF with a cyclic hierarchy (AMC import)",
        file: write(dir, "cyclic.amc", b":DEGREES\n1\nroot 0 0 0 0 0 0\n"),
        content_type: "text/plain",
        expect: Expect::JobFails,
        job: Some(
            json!({"kind": "skeleton.import", "inputs": {"file": "{file}", "asf": "{asf}"}, "params": {"format": "amc"}}),
        ),
    });
    cases.push(FileCase {
        name: "skeleton JSON nested 10^5 deep",
        file: write(dir, "deep.json", nested_json(100_000).as_bytes()),
        content_type: "application/json",
        expect: Expect::UploadRefused(422),
        job: None,
    });
    cases
}

#[tokio::test]
async fn hostile_files_are_refused_in_bounded_time_and_memory() {
    let t = TestServer::start();
    let pid = t.server.child.id();
    let dir = t.dir.path().join("fixtures");
    std::fs::create_dir_all(&dir).unwrap();
    // Outside the server's data dir (t.dir/data).
    let secret = t.dir.path().join("secret.txt");
    std::fs::write(&secret, format!("{SECRET}\n")).unwrap();
    // Anything the server fetches from this port is a failure.
    let trap = TcpListener::bind("127.0.0.1:0").unwrap();
    trap.set_nonblocking(true).unwrap();
    let trap_port = trap.local_addr().unwrap().port();
    let asf = write(&dir, "cyclic.asf", CYCLIC_ASF.as_bytes());
    let asf_id = t.upload_ok(&asf, "text/plain").await["id"]
        .as_str()
        .unwrap()
        .to_string();

    let ffmpeg = ffmpeg_available();
    let cases = file_cases(&dir, &secret, trap_port, ffmpeg);
    let mut failures = Vec::new();
    let mut table = Vec::new();
    for case in &cases {
        let start = Instant::now();
        let (observed, ok) = run_file_case(&t, case, &asf_id).await;
        let elapsed = start.elapsed();
        let (peak, _) = rss_mb(pid);
        let row = format!(
            "| {} | {:?} | {observed} | {:.2} s | {peak} MiB |",
            case.name,
            case.expect,
            elapsed.as_secs_f64()
        );
        eprintln!("{row}");
        table.push(row);
        if let Err(why) = ok {
            failures.push(format!("{}: {why}", case.name));
        }
        if elapsed > BOUND {
            failures.push(format!("{}: took {elapsed:?}", case.name));
        }
        if peak > MAX_PEAK_RSS_MB {
            failures.push(format!(
                "{}: server peak RSS {peak} MiB > {MAX_PEAK_RSS_MB}",
                case.name
            ));
        }
        assert_healthy(&t, case.name).await;
    }
    // Nothing fetched from the trap port, nothing of the secret stored.
    assert!(
        trap.accept().is_err(),
        "the server connected to a URL named in a playlist"
    );
    assert_secret_not_in(&t.server.data_dir);
    eprintln!("hostile files: {} cases", cases.len());
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Upload, check the expected refusal; run the document's job when there is one.
async fn run_file_case(
    t: &TestServer,
    case: &FileCase,
    asf_id: &str,
) -> (String, Result<(), String>) {
    let r = t
        .client
        .post(t.url("/v1/assets"))
        .header("authorization", t.auth())
        .header("content-type", case.content_type)
        .timeout(BOUND)
        .body(std::fs::read(&case.file).unwrap())
        .send()
        .await;
    let r = match r {
        Ok(r) => r,
        Err(e) => return (format!("no answer: {e}"), Err(format!("upload: {e}"))),
    };
    let status = r.status().as_u16();
    let ct = content_type(&r);
    let body: Value = r.json().await.unwrap_or(Value::Null);
    if body.to_string().contains(SECRET) {
        return (
            "secret leaked".into(),
            Err("the secret is in the answer".into()),
        );
    }
    match case.expect {
        Expect::UploadRefused(want) => {
            let observed = format!("{status} {}", problem_type(&body));
            if status != want || !is_problem(&ct, &body) {
                return (
                    observed,
                    Err(format!("want a {want} problem, got {status} {ct} {body}")),
                );
            }
            (observed, Ok(()))
        }
        Expect::StoredBounded => {
            if status != 201 {
                return (
                    format!("{status} {}", problem_type(&body)),
                    Err(format!("want 201, got {status} {body}")),
                );
            }
            let id = body["id"].as_str().unwrap_or("");
            let f = t
                .get(&format!("/v1/assets/{id}/frames/0"))
                .timeout(BOUND)
                .send()
                .await;
            match f {
                Ok(f) => {
                    let fs = f.status().as_u16();
                    let fct = content_type(&f);
                    let ok = fs == 200 && fct == "image/png"
                        || (400..500).contains(&fs) && fct.starts_with("application/problem+json");
                    let observed = format!("201 stored; frame 0: {fs} {fct}");
                    (observed.clone(), if ok { Ok(()) } else { Err(observed) })
                }
                Err(e) => ("frame fetch: no answer".into(), Err(format!("frame: {e}"))),
            }
        }
        Expect::JobFails => {
            if status != 201 {
                return (
                    format!("{status}"),
                    Err(format!("want the document stored, got {status} {body}")),
                );
            }
            let id = body["id"].as_str().unwrap_or("").to_string();
            let job = case
                .job
                .as_ref()
                .expect("a job for the document")
                .to_string()
                .replace("{file}", &id)
                .replace("{asf}", asf_id);
            let (s, j) = t.submit(serde_json::from_str(&job).unwrap()).await;
            if s != 202 {
                let observed = format!("submit {s} {}", problem_type(&j));
                return (
                    observed.clone(),
                    if (400..500).contains(&s) {
                        Ok(())
                    } else {
                        Err(observed)
                    },
                );
            }
            let done = t.wait_done(j["id"].as_str().unwrap(), BOUND).await;
            let err_type = done["error"]["type"]
                .as_str()
                .unwrap_or("")
                .rsplit('/')
                .next()
                .unwrap_or("")
                .to_string();
            let observed = format!(
                "201; job {} {err_type}",
                done["status"].as_str().unwrap_or("")
            );
            if done["status"] != "failed" || err_type != "invalid-input" {
                return (
                    observed,
                    Err(format!("want a failed invalid-input job: {done}")),
                );
            }
            if done.to_string().contains(SECRET) {
                return (observed, Err("the secret is in the job".into()));
            }
            (observed, Ok(()))
        }
    }
}

// ------------------------------------------------------- JSON as job params

#[tokio::test]
async fn job_params_nested_100000_deep_are_a_problem_not_a_stack_overflow() {
    let t = TestServer::start();
    let deep = nested_json(100_000);
    for (what, body) in [
        (
            "params",
            format!(r#"{{"kind": "media.probe", "inputs": {{}}, "params": {deep}}}"#),
        ),
        (
            "metadata",
            format!(r#"{{"kind": "media.probe", "metadata": {deep}}}"#),
        ),
        ("body", deep.clone()),
    ] {
        let start = Instant::now();
        let (status, ct, b) = submit_raw(&t, body).await;
        eprintln!(
            "| JSON nested 10^5 deep as job {what} | 4xx problem | {status} {} | {:.2} s |",
            problem_type(&b),
            start.elapsed().as_secs_f64()
        );
        assert!(
            (400..500).contains(&status) && is_problem(&ct, &b),
            "{what}: {status} {b}"
        );
        assert_healthy(&t, what).await;
    }
}

// ------------------------------------------- hostile numbers in every param

/// Tokens put in place of each numeric param. The first three are not JSON
/// (a client cannot send NaN), `1e999` overflows f64, the rest are huge
/// floats and the edges of u64, i64 and u32.
const HOSTILE_NUMBERS: [&str; 11] = [
    "NaN",
    "Infinity",
    "-Infinity",
    "1e999",
    "1e308",
    "-1e308",
    "18446744073709551615",
    "18446744073709551616",
    "9223372036854775807",
    "-9223372036854775809",
    "4294967296",
];

/// Paths (JSON pointers) of the numeric or null leaves of `v`, taking only
/// the first element of arrays.
fn numeric_leaves(v: &Value, at: String, out: &mut Vec<String>) {
    match v {
        Value::Number(_) | Value::Null => out.push(at),
        Value::Object(m) => {
            for (k, x) in m {
                numeric_leaves(x, format!("{at}/{k}"), out);
            }
        }
        Value::Array(a) => {
            if let Some(x) = a.first() {
                numeric_leaves(x, format!("{at}/0"), out);
            }
        }
        _ => {}
    }
}

/// Inputs and base params of one kind.
struct KindCase {
    kind: &'static str,
    inputs: Value,
    params: Value,
}

async fn upload_bytes(t: &TestServer, name: &str, bytes: &[u8], ct: &str) -> String {
    let p = write(t.dir.path(), name, bytes);
    t.upload_ok(&p, ct).await["id"]
        .as_str()
        .unwrap()
        .to_string()
}

/// Every job kind with small valid inputs and params.
async fn kind_cases(t: &TestServer) -> Vec<KindCase> {
    let (_, video) = t.upload_scene(48, 32, 8, OutputFormat::Y4m).await;
    let video = video["id"].as_str().unwrap().to_string();
    let bvh = upload_bytes(
        t,
        "tiny.bvh",
        b"HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\nJOINT LeftUpLeg\n{\nOFFSET 1 0 0\nCHANNELS 1 Xrotation\nEnd Site\n{\nOFFSET 0 -4 0\n}\n}\n}\nMOTION\nFrames: 2\nFrame Time: 0.04\n0 1 0 0\n1 1 0 9\n",
        "text/plain",
    )
    .await;
    let pose21: Vec<[f32; 2]> = (0..21).map(|i| [10.0 + i as f32, 4.0 + i as f32]).collect();
    let seq = json!({"topology": "human21", "fps": 25, "frames": [{"joints": pose21}, {"joints": pose21}]});

    // A panning clip and its registration, for the panorama stages.
    let cam = vsynth_scenes::camera::render(&vsynth_scenes::camera::CameraSceneParams {
        width: 96,
        height: 64,
        frames: 10,
        pan_deg: 6.0,
        tilt_deg: 1.0,
        loops: 0.5,
        actors: 1,
        ..Default::default()
    })
    .unwrap();
    let pan = t.upload_frames(&cam.frames, 25.0, "pan").await;
    let reg = t
        .run_ok(
            json!({"kind": "panorama.register", "inputs": {"video": pan}}),
            Duration::from_secs(300),
        )
        .await["id"]
        .as_str()
        .unwrap()
        .to_string();

    // A procedural road, its exact annotations and analysed scene.
    let clip = vsynth_bench::traffic::procedural::procedural_clip(192, 144, 2, 40, 3);
    let road = t.upload_frames(&clip.frames, 25.0, "road").await;
    let vehicles = serde_json::to_value(&clip.annotations).unwrap();
    let scene = t
        .run_ok(
            json!({"kind": "traffic.analyze", "inputs": {"video": road}, "params": {"vehicles": vehicles}}),
            Duration::from_secs(300),
        )
        .await["id"]
        .as_str()
        .unwrap()
        .to_string();

    // Three photos with masks for pose synthesis.
    let wardrobe = vsynth_scenes::wardrobe::scene(64, 80, 2);
    let mut pose_inputs = serde_json::Map::new();
    let mut skeletons = Vec::new();
    for (i, shot) in wardrobe.inputs.iter().enumerate() {
        for (name, img) in [
            ("photo", image::DynamicImage::ImageRgb8(shot.image.clone())),
            ("mask", image::DynamicImage::ImageLuma8(shot.mask.clone())),
        ] {
            let mut png = Vec::new();
            img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
                .unwrap();
            let id = upload_bytes(t, &format!("{name}{i}.png"), &png, "image/png").await;
            pose_inputs.insert(format!("{name}{}", i + 1), json!(id));
        }
        skeletons.push(json!(shot.pose.to_vec()));
    }

    let v = |extra: Value| {
        let mut m = json!({"video": video});
        if let Value::Object(e) = extra {
            m.as_object_mut().unwrap().extend(e);
        }
        m
    };
    let stage = json!({"video": pan, "registration": reg});
    vec![
        KindCase {
            kind: "media.probe",
            inputs: v(json!({})),
            params: json!({}),
        },
        KindCase {
            kind: "media.transcode",
            inputs: v(json!({})),
            params: json!({"format": "y4m", "fps": 10.0, "width": 24, "height": 16}),
        },
        KindCase {
            kind: "background.median",
            inputs: v(json!({})),
            params: json!({}),
        },
        KindCase {
            kind: "skeleton.import",
            inputs: json!({"file": bvh}),
            params: json!({"format": "bvh"}),
        },
        KindCase {
            kind: "sprites.track",
            inputs: v(json!({})),
            params: json!({"initial": pose21}),
        },
        KindCase {
            kind: "sprites.animate",
            inputs: v(json!({})),
            params: json!({"source_skeletons": seq, "target_skeletons": seq, "synthesize_above": 1.0}),
        },
        KindCase {
            kind: "pose.synthesize",
            inputs: Value::Object(pose_inputs),
            params: json!({"skeletons": skeletons, "target": wardrobe.target.pose.to_vec()}),
        },
        KindCase {
            kind: "panorama.register",
            inputs: json!({"video": pan}),
            params: json!({}),
        },
        KindCase {
            kind: "panorama.background",
            inputs: stage.clone(),
            params: json!({}),
        },
        KindCase {
            kind: "panorama.segment",
            inputs: stage.clone(),
            params: json!({}),
        },
        KindCase {
            kind: "panorama.augment",
            inputs: stage.clone(),
            params: json!({"smoothing": 2.0, "keyframes": [{"frame": 0, "pan_deg": 1.0, "tilt_deg": 0.0, "roll_deg": 0.0}]}),
        },
        KindCase {
            kind: "traffic.propose",
            inputs: json!({"video": road}),
            params: json!({}),
        },
        KindCase {
            kind: "traffic.analyze",
            inputs: json!({"video": road}),
            params: json!({"vehicles": vehicles}),
        },
        KindCase {
            kind: "traffic.synthesize",
            inputs: json!({"scene": scene}),
            params: json!({"preset": "jam", "preset_options": {"duration_s": 2.0, "fps": 10.0}}),
        },
        KindCase {
            kind: "traffic.synthesize",
            inputs: json!({"scene": scene}),
            params: json!({"scenario": {"duration_s": 1.0, "fps": 10.0, "instances": [{"vehicle": "#0", "entry_s": 0.0, "profile": {"initial": 1.0, "phases": [{"target": 0.5, "ramp_s": 0.2, "until": {"seconds": 0.5}}]}}]}}),
        },
    ]
}

/// Send `body` (JSON text) as a job submission: status, content type, body.
async fn submit_raw(t: &TestServer, body: String) -> (u16, String, Value) {
    let r = t
        .post("/v1/jobs")
        .header("content-type", "application/json")
        .timeout(BOUND)
        .body(body)
        .send()
        .await
        .expect("an answer");
    let s = r.status().as_u16();
    let ct = content_type(&r);
    (s, ct, r.json().await.unwrap_or(Value::Null))
}

#[tokio::test]
async fn nan_infinity_and_huge_numbers_in_every_numeric_param_are_refused_or_bounded() {
    // A job that slips through validation must still end: give every kind a
    // short runtime limit so a hang shows up as a timed-out job.
    let kinds = [
        "media.probe",
        "media.transcode",
        "background.median",
        "skeleton.import",
        "sprites.track",
        "sprites.animate",
        "pose.synthesize",
        "panorama.register",
        "panorama.background",
        "panorama.segment",
        "panorama.augment",
        "traffic.propose",
        "traffic.analyze",
        "traffic.synthesize",
    ];
    let limits: Vec<String> = kinds.iter().map(|k| format!("{k}=60")).collect();
    let limits = limits.join(",");
    let t = TestServer::start_with(&["--max-runtime", &limits]);
    let pid = t.server.child.id();
    let cases = kind_cases(&t).await;
    let mut failures = Vec::new();
    let mut accepted = Vec::new();
    let (mut refused, mut tried) = (0, 0);
    for case in &cases {
        // The normalised params (defaults filled in) name every field.
        let base = json!({"kind": case.kind, "inputs": case.inputs, "params": case.params});
        let (s, job) = t.submit(base.clone()).await;
        assert_eq!(s, 202, "{}: base params refused: {job}", case.kind);
        let id = job["id"].as_str().unwrap().to_string();
        let _ = t.post(&format!("/v1/jobs/{id}/cancel")).send().await;
        let mut leaves = Vec::new();
        numeric_leaves(&job["params"], String::new(), &mut leaves);
        let mut kind_refused = 0;
        for leaf in &leaves {
            for token in HOSTILE_NUMBERS {
                let mut body = base.clone();
                body["params"] = job["params"].clone();
                *body["params"].pointer_mut(leaf).unwrap() = json!("@@HOSTILE@@");
                let text = body.to_string().replace("\"@@HOSTILE@@\"", token);
                let (s, ct, b) = submit_raw(&t, text).await;
                tried += 1;
                let what = format!("{} params{leaf} = {token}", case.kind);
                match s {
                    202 => accepted.push((what, b["id"].as_str().unwrap_or("").to_string())),
                    400..=499 if is_problem(&ct, &b) => {
                        refused += 1;
                        kind_refused += 1;
                    }
                    _ => failures.push(format!("{what}: {s} {ct} {b}")),
                }
            }
        }
        eprintln!(
            "| {} | {} numeric fields × {} values | {} refused |",
            case.kind,
            leaves.len(),
            HOSTILE_NUMBERS.len(),
            kind_refused
        );
    }
    // Whatever was accepted must end (not hang) without an internal error.
    let deadline = Instant::now() + Duration::from_secs(240);
    for (what, id) in &accepted {
        let left = deadline.saturating_duration_since(Instant::now());
        let job = t.wait_done(id, left.max(Duration::from_secs(1))).await;
        let err = problem_type(&job["error"]).to_string();
        eprintln!("accepted: {what}: {} {err}", job["status"]);
        if err == "internal" || err == "timed-out" {
            failures.push(format!("{what}: accepted, then {err}: {}", job["error"]));
        }
    }
    let (peak, _) = rss_mb(pid);
    eprintln!(
        "hostile numbers: {tried} submissions, {refused} refused with a 4xx problem, {} accepted and finished; server peak RSS {peak} MiB",
        accepted.len()
    );
    assert!(peak <= MAX_PEAK_RSS_MB, "server peak RSS {peak} MiB");
    assert_healthy(&t, "hostile numbers").await;
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
