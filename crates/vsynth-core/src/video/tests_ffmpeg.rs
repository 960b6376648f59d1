//! Tests of the ffmpeg paths (probe, cached decode, MP4 writer, transcode).
//! Each test prints a notice and passes when ffmpeg is not installed,
//! unless `VSYNTH_REQUIRE_ALL=1` (CI), where a missing ffmpeg fails them.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use super::tests::clip;
use super::*;
use crate::NoProgress;

fn have_ffmpeg() -> bool {
    crate::testing::require("ffmpeg/ffprobe", ffmpeg_available(&MediaLimits::default()))
}

/// Smooth moving content that H.264 keeps close to the original.
fn smooth_clip(n: usize, w: u32, h: u32) -> Vec<Frame> {
    (0..n)
        .map(|i| {
            Frame::from_fn(w, h, |x, y| {
                let t = i as f32 * 0.2;
                let fx = x as f32 / w as f32;
                let fy = y as f32 / h as f32;
                image::Rgb([
                    (128.0 + 100.0 * (6.0 * fx + t).sin()) as u8,
                    (128.0 + 100.0 * (4.0 * fy - t).cos()) as u8,
                    (60.0 + 150.0 * fx * fy) as u8,
                ])
            })
        })
        .collect()
}

fn write_mp4(path: &Path, frames: &[Frame], fps: f64) {
    let (w, h) = frames[0].dimensions();
    let mut sink =
        create_writer(path, OutputFormat::Mp4, w, h, fps, &MediaLimits::default()).unwrap();
    for f in frames {
        sink.push(f).unwrap();
    }
    sink.finish().unwrap();
}

fn psnr(a: &Frame, b: &Frame) -> f64 {
    crate::metrics::psnr_u8(a.as_raw(), b.as_raw())
}

fn dir() -> (tempfile::TempDir, PathBuf) {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().to_path_buf();
    (d, p)
}

#[test]
fn mp4_round_trip_probes_exactly_and_decodes_close_to_the_originals() {
    if !have_ffmpeg() {
        return;
    }
    let (_d, dir) = dir();
    let frames = smooth_clip(24, 64, 48);
    let path = dir.join("clip.mp4");
    write_mp4(&path, &frames, 12.0);
    assert_eq!(sniff(&path).unwrap(), MediaFormat::Ffmpeg);
    let info = probe(&path, &MediaLimits::default()).unwrap();
    assert_eq!((info.width, info.height, info.frame_count), (64, 48, 24));
    assert!((info.fps - 12.0).abs() < 1e-9, "{}", info.fps);
    assert_eq!(info.codec.as_deref(), Some("h264"));
    assert!(info.container.contains("mp4"), "{}", info.container);
    let cache = dir.join("cache");
    let mut src = open(&path, &MediaLimits::default(), &cache).unwrap();
    assert_eq!(src.info(), &info);
    let seq: Vec<Frame> = (0..24).map(|i| src.frame(i).unwrap()).collect();
    for (i, (a, b)) in frames.iter().zip(&seq).enumerate() {
        let q = psnr(a, b);
        assert!(q > 32.0, "frame {i}: PSNR {q:.1}");
    }
    for i in [23, 0, 11, 11, 5] {
        assert_eq!(src.frame(i).unwrap(), seq[i as usize]);
    }
    assert_eq!(
        src.frame_rows(7, 10, 5).unwrap(),
        crop_rows(&seq[7], 10, 5).unwrap()
    );
    assert!(matches!(
        src.frame(24),
        Err(CoreError::FrameOutOfRange { .. })
    ));
    drop(src);
    // The stored index is reused: no second decode pass (ffprobe) is needed.
    let no_probe = MediaLimits {
        ffprobe: "/nonexistent/ffprobe".into(),
        ..MediaLimits::default()
    };
    let mut again = open(&path, &no_probe, &cache).unwrap();
    assert_eq!(again.frame(11).unwrap(), seq[11]);
    drop(again);
    // No raw copy of the video is written: the cache holds only the index.
    let cached: u64 = std::fs::read_dir(&cache)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum();
    assert!(cached < 4096, "{cached} bytes cached");
    let no_ffmpeg = MediaLimits {
        ffmpeg: "/nonexistent/ffmpeg".into(),
        ffprobe: "/nonexistent/ffprobe".into(),
        ..MediaLimits::default()
    };
    // Without the index the video is indexed again (and needs ffprobe).
    std::fs::remove_file(cache.join("frames.idx.json")).unwrap();
    assert!(matches!(
        open(&path, &no_ffmpeg, &cache),
        Err(CoreError::FfmpegMissing)
    ));
    assert!(matches!(
        probe(&path, &no_ffmpeg),
        Err(CoreError::FfmpegMissing)
    ));
}

#[test]
fn odd_sizes_are_padded_to_even_in_mp4() {
    if !have_ffmpeg() {
        return;
    }
    let (_d, dir) = dir();
    let path = dir.join("odd.mp4");
    write_mp4(&path, &smooth_clip(3, 33, 17), 25.0);
    let info = probe(&path, &MediaLimits::default()).unwrap();
    assert_eq!((info.width, info.height, info.frame_count), (34, 18, 3));
}

#[test]
fn truncated_mp4_is_corrupt_with_ffmpegs_message() {
    if !have_ffmpeg() {
        return;
    }
    let (_d, dir) = dir();
    let path = dir.join("clip.mp4");
    write_mp4(&path, &smooth_clip(30, 64, 48), 25.0);
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.join("cut.mp4");
    // faststart puts the index first, so this keeps the index and loses frames.
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let err = probe(&cut, &MediaLimits::default()).unwrap_err();
    assert!(
        matches!(&err, CoreError::Corrupt(m) if m.contains("truncated")),
        "{err}"
    );
    assert!(matches!(
        open(&cut, &MediaLimits::default(), &dir.join("c")),
        Err(CoreError::Corrupt(_))
    ));
    // Cut before the index: ffmpeg cannot parse it at all.
    std::fs::write(&cut, &bytes[..40]).unwrap();
    let err = probe(&cut, &MediaLimits::default()).unwrap_err();
    assert!(
        matches!(&err, CoreError::Corrupt(m) if !m.is_empty()),
        "{err}"
    );
}

#[test]
fn playlists_and_concat_lists_are_refused_without_opening_what_they_name() {
    if !have_ffmpeg() {
        return;
    }
    let (_d, dir) = dir();
    let target = dir.join("secret.mp4");
    write_mp4(&target, &smooth_clip(3, 16, 16), 25.0);
    let m3u = dir.join("list.m3u8");
    std::fs::write(
        &m3u,
        format!(
            "#EXTM3U\n#EXT-X-TARGETDURATION:1\n#EXTINF:1,\n{}\n#EXT-X-ENDLIST\n",
            target.display()
        ),
    )
    .unwrap();
    assert!(matches!(
        probe(&m3u, &MediaLimits::default()),
        Err(CoreError::Unsupported(_))
    ));
    assert!(open(&m3u, &MediaLimits::default(), &dir.join("c")).is_err());
    // A NUL byte slips past the text check; the demuxer whitelist still refuses it.
    let concat = dir.join("list.bin");
    std::fs::write(
        &concat,
        format!("ffconcat version 1.0\nfile '{}'\n\0", target.display()),
    )
    .unwrap();
    let err = probe(&concat, &MediaLimits::default()).unwrap_err();
    assert!(matches!(err, CoreError::Corrupt(_)), "{err}");
    std::fs::write(&concat, b"").unwrap();
    assert!(matches!(
        probe(&concat, &MediaLimits::default()),
        Err(CoreError::Corrupt(_))
    ));
}

#[test]
fn frame_size_and_count_limits_and_timeouts_apply_before_decoding() {
    if !have_ffmpeg() {
        return;
    }
    let (_d, dir) = dir();
    let path = dir.join("clip.mp4");
    write_mp4(&path, &smooth_clip(12, 64, 48), 25.0);
    let few = MediaLimits {
        max_frames: 10,
        ..MediaLimits::default()
    };
    assert!(matches!(
        probe(&path, &few),
        Err(CoreError::LimitExceeded { got: 12, .. })
    ));
    let narrow = MediaLimits {
        max_width: 32,
        ..MediaLimits::default()
    };
    assert!(matches!(
        open(&path, &narrow, &dir.join("c")),
        Err(CoreError::LimitExceeded { .. })
    ));
    let cancel = Counting {
        checks: AtomicUsize::new(0),
        cancel_after: 4,
    };
    let r = open_with_progress(&path, &MediaLimits::default(), &dir.join("c"), &cancel);
    assert!(matches!(r, Err(CoreError::Canceled)), "{:?}", r.err());
    let hasty = MediaLimits {
        ffmpeg_timeout: std::time::Duration::from_millis(1),
        ..MediaLimits::default()
    };
    assert!(matches!(probe(&path, &hasty), Err(CoreError::Timeout(_))));
}

/// Cancels once it has been asked `cancel_after` times.
struct Counting {
    checks: AtomicUsize,
    cancel_after: usize,
}

impl Progress for Counting {
    fn report(&self, _: &str, _: f64, _: &str) {}
    fn is_canceled(&self) -> bool {
        self.checks.fetch_add(1, Ordering::Relaxed) + 1 >= self.cancel_after
    }
}

#[test]
fn transcode_changes_rate_and_size_and_can_be_canceled() {
    let (_d, dir) = dir();
    let src_path = dir.join("in.y4m");
    let frames = clip(10, 40, 20);
    let lim = MediaLimits::default();
    let mut sink = create_writer(&src_path, OutputFormat::Y4m, 40, 20, 20.0, &lim).unwrap();
    for f in &frames {
        sink.push(f).unwrap();
    }
    sink.finish().unwrap();
    let mut src = open(&src_path, &lim, &dir).unwrap();
    let params = TranscodeParams {
        fps: Some(10.0),
        width: Some(20),
        height: None,
    };
    let out = dir.join("out.zip");
    let info = transcode(
        src.as_mut(),
        &out,
        OutputFormat::Zip,
        &params,
        &lim,
        &NoProgress,
    )
    .unwrap();
    assert_eq!(
        (info.width, info.height, info.frame_count, info.fps),
        (20, 10, 5, 10.0)
    );
    let back = probe(&out, &lim).unwrap();
    assert_eq!((back.width, back.height, back.frame_count), (20, 10, 5));
    let cancel = Counting {
        checks: AtomicUsize::new(0),
        cancel_after: 3,
    };
    let out2 = dir.join("out2.zip");
    let r = transcode(
        src.as_mut(),
        &out2,
        OutputFormat::Zip,
        &params,
        &lim,
        &cancel,
    );
    assert!(matches!(r, Err(CoreError::Canceled)));
    assert!(!out2.exists());
    if !have_ffmpeg() {
        return;
    }
    let mp4 = dir.join("out.mp4");
    let p = TranscodeParams {
        fps: Some(40.0),
        width: None,
        height: Some(15),
    };
    let info = transcode(src.as_mut(), &mp4, OutputFormat::Mp4, &p, &lim, &NoProgress).unwrap();
    let probed = probe(&mp4, &lim).unwrap();
    assert_eq!((probed.width, probed.height), (info.width, info.height));
    assert_eq!(
        (probed.width, probed.height, probed.frame_count),
        (30, 16, 20)
    );
    assert!((probed.fps - 40.0).abs() < 1e-9);
}

#[test]
fn our_y4m_decoding_agrees_with_ffmpegs() {
    if !have_ffmpeg() {
        return;
    }
    let (_d, dir) = dir();
    let frames = clip(2, 24, 10);
    let path = dir.join("a.y4m");
    let lim = MediaLimits::default();
    let mut sink = create_y4m_writer(&path, 24, 10, 25.0, Y4mChroma::C444, &lim).unwrap();
    for f in &frames {
        sink.push(f).unwrap();
    }
    sink.finish().unwrap();
    let out = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-nostdin", "-i"])
        .arg(&path)
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let mut src = open(&path, &lim, &dir).unwrap();
    let ours: Vec<u8> = (0..2)
        .flat_map(|i| src.frame(i).unwrap().into_raw())
        .collect();
    assert_eq!(ours.len(), out.stdout.len());
    let worst = ours
        .iter()
        .zip(&out.stdout)
        .map(|(a, b)| a.abs_diff(*b))
        .max()
        .unwrap();
    assert!(worst <= 2, "max difference from ffmpeg {worst}");
}

#[test]
fn mp4_writer_without_ffmpeg_reports_it_missing() {
    let (_d, dir) = dir();
    let lim = MediaLimits {
        ffmpeg: "/nonexistent/ffmpeg".into(),
        ..MediaLimits::default()
    };
    let r = create_writer(&dir.join("a.mp4"), OutputFormat::Mp4, 8, 8, 25.0, &lim);
    assert!(matches!(r, Err(CoreError::FfmpegMissing)));
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
}

#[test]
fn a_quarter_turned_mp4_is_probed_and_decoded_upright() {
    if !have_ffmpeg() {
        return;
    }
    let (_d, dir) = dir();
    let path = dir.join("a.mp4");
    write_mp4(&path, &smooth_clip(3, 64, 48), 25.0);
    let rot = dir.join("rot.mp4");
    let ok = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-nostdin", "-i"])
        .arg(&path)
        .args(["-c", "copy", "-metadata:s:v:0", "rotate=90", "-y"])
        .arg(&rot)
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        eprintln!("NOTICE: this ffmpeg cannot tag rotation; skipping");
        return;
    }
    let info = probe(&rot, &MediaLimits::default()).unwrap();
    assert_eq!((info.width, info.height), (48, 64));
    let mut src = open(&rot, &MediaLimits::default(), &dir.join("c")).unwrap();
    let f = src.frame(2).unwrap();
    assert_eq!(f.dimensions(), (48, 64));
    let reference = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-nostdin", "-i"])
        .arg(&rot)
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"])
        .output()
        .unwrap();
    assert_eq!(&reference.stdout[2 * 48 * 64 * 3..], f.as_raw().as_slice());
}

#[test]
fn truncated_matroska_is_corrupt_too() {
    if !have_ffmpeg() {
        return;
    }
    let (_d, dir) = dir();
    let path = dir.join("a.mkv");
    let frames = smooth_clip(30, 64, 48);
    let raw: Vec<u8> = frames.iter().flat_map(|f| f.as_raw().clone()).collect();
    let mut child = std::process::Command::new("ffmpeg")
        .args([
            "-v", "error", "-nostdin", "-f", "rawvideo", "-pix_fmt", "rgb24",
        ])
        .args([
            "-s", "64x48", "-r", "10", "-i", "pipe:0", "-c:v", "libx264", "-pix_fmt", "yuv420p",
            "-y",
        ])
        .arg(&path)
        .stdin(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::io::Write::write_all(&mut child.stdin.take().unwrap(), &raw).unwrap();
    assert!(child.wait().unwrap().success());
    assert_eq!(
        probe(&path, &MediaLimits::default()).unwrap().frame_count,
        30
    );
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let err = probe(&path, &MediaLimits::default()).unwrap_err();
    assert!(
        matches!(&err, CoreError::Corrupt(m) if m.contains("truncated")),
        "{err}"
    );
}

/// Encode `frames` with ffmpeg's libx264 with keyframes every `gop` frames
/// and B-frames, so decode order differs from display order.
fn write_gop_mp4(dir: &Path, frames: &[Frame], gop: u32) -> PathBuf {
    let y4m = dir.join("gop-src.y4m");
    let (w, h) = frames[0].dimensions();
    let mut sink =
        create_writer(&y4m, OutputFormat::Y4m, w, h, 25.0, &MediaLimits::default()).unwrap();
    for f in frames {
        sink.push(f).unwrap();
    }
    sink.finish().unwrap();
    let out = dir.join(format!("gop{gop}.mp4"));
    let st = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-nostdin", "-y", "-i"])
        .arg(&y4m)
        .args(["-c:v", "libx264", "-preset", "veryfast", "-bf", "3"])
        .args(["-g", &gop.to_string(), "-keyint_min", &gop.to_string()])
        .args(["-pix_fmt", "yuv420p"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    out
}

#[test]
fn random_reads_start_at_the_keyframe_and_match_the_sequential_decode() {
    if !have_ffmpeg() {
        return;
    }
    let (_d, dir) = dir();
    let frames = smooth_clip(70, 64, 48);
    let path = write_gop_mp4(&dir, &frames, 16);
    let cache = dir.join("cache");
    let mut src = open(&path, &MediaLimits::default(), &cache).unwrap();
    assert_eq!(src.info().frame_count, 70);
    assert!(src.sequential_reads_preferred());
    let seq: Vec<Frame> = (0..70).map(|i| src.frame(i).unwrap()).collect();
    for (i, (a, b)) in frames.iter().zip(&seq).enumerate() {
        assert!(
            psnr(a, b) > 30.0,
            "frame {i} is not the frame encoded there"
        );
    }
    // Backwards, across keyframes, repeated, and each from a cold decoder.
    for i in [69u64, 0, 33, 16, 15, 17, 17, 48, 47, 2, 64] {
        assert_eq!(src.frame(i).unwrap(), seq[i as usize], "frame {i}");
        let mut cold = open(&path, &MediaLimits::default(), &cache).unwrap();
        assert_eq!(cold.frame(i).unwrap(), seq[i as usize], "cold frame {i}");
    }
    // Scaled inside ffmpeg, frame for frame.
    let mut small = resized(src.as_mut(), 32, 24);
    assert_eq!(small.info().frame_count, 70);
    let f = small.frame(40).unwrap();
    assert_eq!(f.dimensions(), (32, 24));
    let expect = super::resize::resize_frame(&seq[40], 32, 24);
    assert!(psnr(&f, &expect) > 30.0);
}

#[test]
fn the_shared_avi_counts_the_frames_that_decode_not_its_packets() {
    if !have_ffmpeg() {
        return;
    }
    let Some(path) = crate::testing::shared_file("video/traffic_overpass.avi") else {
        return;
    };
    let (_d, dir) = dir();
    let (info, index) = probe_indexed(&path, &MediaLimits::default(), &NoProgress).unwrap();
    let index = index.unwrap();
    assert_eq!(info.frame_count, 1699);
    assert_eq!(index.packets(), 1702);
    let mut src = open(&path, &MediaLimits::default(), &dir).unwrap();
    let seq: Vec<Frame> = (0..40).map(|i| src.frame(i).unwrap()).collect();
    let last = src.frame(1698).unwrap();
    assert_eq!(last.dimensions(), (320, 240));
    for i in [39u64, 3, 20, 12] {
        let mut cold = open(&path, &MediaLimits::default(), &dir).unwrap();
        assert_eq!(cold.frame(i).unwrap(), seq[i as usize], "frame {i}");
    }
    assert!(matches!(
        src.frame(1699),
        Err(CoreError::FrameOutOfRange { .. })
    ));
}
