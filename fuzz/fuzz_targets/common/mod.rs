//! Helpers shared by the fuzz targets.
#![allow(dead_code)]

use std::path::PathBuf;

use vsynth_core::video::{self, MediaFormat, MediaLimits};

/// The server's default media limits (`src/config.rs`), with ffmpeg pointed
/// at nothing: the native readers are what is fuzzed, never a subprocess.
pub fn limits() -> MediaLimits {
    MediaLimits {
        ffmpeg: PathBuf::from("/nonexistent/ffmpeg"),
        ffprobe: PathBuf::from("/nonexistent/ffprobe"),
        ..MediaLimits::default()
    }
}

/// A per-process scratch file holding `data` (the media readers take paths,
/// as the server hands them its stored uploads). In /dev/shm when present.
pub fn scratch(data: &[u8], name: &str) -> PathBuf {
    let dir = if std::path::Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    let path = dir.join(format!("vsynth-fuzz-{}-{name}", std::process::id()));
    std::fs::write(&path, data).expect("write scratch file");
    path
}

/// What the server does with an uploaded media file it reads natively:
/// `probe` at upload, then `open` and random frame reads in jobs.
pub fn exercise_media(data: &[u8], name: &str, accept: &[MediaFormat]) {
    let path = scratch(data, name);
    let Ok(format) = video::sniff(&path) else {
        return;
    };
    if !accept.contains(&format) {
        return;
    }
    let limits = limits();
    let Ok(info) = video::probe(&path, &limits) else {
        return;
    };
    let cache = path.with_extension("cache");
    let Ok(mut src) = video::open(&path, &limits, &cache) else {
        return;
    };
    assert_eq!(src.info(), &info, "probe and open disagree");
    let n = info.frame_count;
    for i in [0, n / 2, n.saturating_sub(1)] {
        if let Ok(f) = src.frame(i) {
            assert_eq!(f.dimensions(), (info.width, info.height));
        }
    }
    let _ = src.frame(n);
    let rows = info.height.div_ceil(3);
    let _ = src.frame_rows(0, info.height - rows, rows);
}
