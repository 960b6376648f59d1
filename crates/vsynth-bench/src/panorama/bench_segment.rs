//! Measured goals of the static-camera segmentation on dynamic backgrounds
//! (issue #16 item 4; thesis §4.3.4–4.3.5): foreground F1 of
//! [`segment_static_frames`] on the procedural foliage + water scene
//! (`vsynth_scenes::dynamic_bg`), beside OpenCV's MOG2 and KNN background
//! subtractors with a 3×3 opening (`scripts/bg_subtract.py`) on the same
//! frames in the same run. Without python3 + cv2 the baseline metrics are
//! absent and `mog2_skipped` is 1 — never a pass.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde::Serialize;
use vsynth_core::geometry::BinaryMask;
use vsynth_core::{Frame, NoProgress};
use vsynth_scenes::dynamic_bg::{render, DynamicBgParams};

use vsynth_panorama::segment::static_camera::{segment_static_frames, StaticSegmentParams};
use vsynth_panorama::PanoramaError;

/// Static-camera segmentation metrics (flattened into the panorama bench).
#[derive(Debug, Clone, Default, Serialize)]
pub struct StaticSegmentBench {
    /// Frames and size of the foliage + water scene.
    pub dyn_bg_frames: usize,
    pub dyn_bg_frame_size: (u32, u32),
    /// Foreground F1 of `segment_static_frames` over all frames and pixels.
    pub dyn_bg_fg_f1: f64,
    /// The same restricted to pixels of dynamic background (false positives
    /// there are what the dynamic-background reasoning must prevent).
    pub dyn_bg_fp_rate_dynamic: f64,
    pub dyn_bg_segment_s: f64,
    /// F1 of MOG2 / KNN + 3×3 opening; absent when the baseline could not run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mog2_fg_f1: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub knn_fg_f1: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mog2_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub knn_s: Option<f64>,
    /// 1 when python3/cv2 (or the script) is missing: the baseline is absent.
    pub mog2_skipped: u8,
    /// Why the baseline was skipped.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mog2_skip_reason: Option<String>,
    /// The same segmentation (default params) under a ±8 % illumination flicker.
    pub flicker_fg_f1: f64,
}

pub use vsynth_panorama::accuracy::fg_f1;

/// The baseline script (`VSYNTH_BG_SUBTRACT` overrides the path).
pub fn bg_subtract_script() -> PathBuf {
    std::env::var_os("VSYNTH_BG_SUBTRACT")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/bg_subtract.py")
        })
}

/// Masks and wall seconds of one OpenCV baseline.
#[derive(Debug, Clone)]
pub struct BaselineMasks {
    pub mog2: (Vec<BinaryMask>, f64),
    pub knn: (Vec<BinaryMask>, f64),
}

/// Run `scripts/bg_subtract.py` (MOG2 and KNN + 3×3 opening) on `frames`;
/// `Err(reason)` when python3, cv2 or the script is missing or fails.
pub fn opencv_baselines(frames: &[Frame]) -> Result<BaselineMasks, String> {
    let first = frames.first().ok_or("no frames")?;
    let (w, h) = (first.width() as usize, first.height() as usize);
    let script = bg_subtract_script();
    if !script.is_file() {
        return Err(format!("{} not found", script.display()));
    }
    let dir = std::env::temp_dir().join(format!(
        "vsynth-bg-subtract-{}-{}",
        std::process::id(),
        frames.len()
    ));
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let result = (|| {
        let input = dir.join("frames.rgb");
        let mut raw = Vec::with_capacity(frames.len() * w * h * 3);
        for f in frames {
            raw.extend_from_slice(f.as_raw());
        }
        std::fs::write(&input, raw).map_err(|e| e.to_string())?;
        let out = Command::new("python3")
            .arg(&script)
            .arg(&input)
            .args([w.to_string(), h.to_string(), frames.len().to_string()])
            .arg(&dir)
            .output()
            .map_err(|e| format!("python3: {e}"))?;
        let stdout = String::from_utf8_lossy(&out.stdout);
        if !out.status.success() {
            return Err(format!(
                "bg_subtract.py failed ({}): {} {}",
                out.status,
                stdout.trim(),
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        let report: serde_json::Value =
            serde_json::from_str(stdout.trim()).map_err(|e| format!("bg_subtract.py: {e}"))?;
        let read = |name: &str| -> Result<(Vec<BinaryMask>, f64), String> {
            let bytes =
                std::fs::read(dir.join(format!("{name}.mask"))).map_err(|e| e.to_string())?;
            if bytes.len() != frames.len() * w * h {
                return Err(format!("{name}.mask: {} bytes", bytes.len()));
            }
            let masks = bytes
                .chunks(w * h)
                .map(|c| BinaryMask {
                    width: w,
                    height: h,
                    data: c.iter().map(|&v| v != 0).collect(),
                })
                .collect();
            let secs = report[name]["seconds"].as_f64().unwrap_or(f64::NAN);
            Ok((masks, secs))
        };
        Ok(BaselineMasks {
            mog2: read("mog2")?,
            knn: read("knn")?,
        })
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result
}

/// The scene of the metrics: foliage + water, static camera.
pub fn dyn_bg_scene_params(quick: bool) -> DynamicBgParams {
    if quick {
        DynamicBgParams {
            width: 160,
            height: 90,
            frames: 60,
            ..DynamicBgParams::default()
        }
    } else {
        DynamicBgParams::default()
    }
}

/// The static-camera segmentation metrics; `quick` uses a smaller scene.
pub fn bench_static_segment(quick: bool) -> Result<StaticSegmentBench, PanoramaError> {
    let sp = dyn_bg_scene_params(quick);
    let scene = render(&sp)?;
    let params = StaticSegmentParams::default();
    let seg = segment_static_frames(&scene.frames, &params, &NoProgress)?;
    let f1 = fg_f1(&seg.masks, &scene.fg_masks);
    let (mut fp_dyn, mut n_dyn) = (0usize, 0usize);
    for (e, t) in seg.masks.iter().zip(&scene.fg_masks) {
        for ((a, b), d) in e.data.iter().zip(&t.data).zip(&scene.dynamic_mask.data) {
            if *d && !*b {
                n_dyn += 1;
                if *a {
                    fp_dyn += 1;
                }
            }
        }
    }
    let flicker = render(&DynamicBgParams {
        flicker: 0.08,
        ..sp.clone()
    })?;
    let fseg = segment_static_frames(&flicker.frames, &params, &NoProgress)?;
    let mut b = StaticSegmentBench {
        dyn_bg_frames: sp.frames,
        dyn_bg_frame_size: (sp.width, sp.height),
        dyn_bg_fg_f1: f1,
        dyn_bg_fp_rate_dynamic: fp_dyn as f64 / n_dyn.max(1) as f64,
        dyn_bg_segment_s: seg.seconds,
        flicker_fg_f1: fg_f1(&fseg.masks, &flicker.fg_masks),
        ..StaticSegmentBench::default()
    };
    match opencv_baselines(&scene.frames) {
        Ok(base) => {
            b.mog2_fg_f1 = Some(fg_f1(&base.mog2.0, &scene.fg_masks));
            b.knn_fg_f1 = Some(fg_f1(&base.knn.0, &scene.fg_masks));
            b.mog2_s = Some(base.mog2.1);
            b.knn_s = Some(base.knn.1);
        }
        Err(reason) => {
            eprintln!("notice: OpenCV baseline skipped: {reason}");
            b.mog2_skipped = 1;
            b.mog2_skip_reason = Some(reason);
        }
    }
    Ok(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_static_segmentation_beats_mog2_on_foliage_and_water() {
        let b = bench_static_segment(true).unwrap();
        println!("{}", serde_json::to_string(&b).unwrap());
        assert!(b.dyn_bg_fg_f1 >= 0.95, "{b:?}");
        assert!(b.flicker_fg_f1 >= 0.9, "{b:?}");
        let have = vsynth_core::testing::require("python3 with opencv (cv2)", b.mog2_skipped == 0);
        if have {
            let mog2 = b.mog2_fg_f1.unwrap_or(1.0);
            assert!(b.dyn_bg_fg_f1 >= mog2 + 0.03, "{b:?}");
        } else {
            assert!(b.mog2_fg_f1.is_none() && b.knn_fg_f1.is_none());
        }
    }
}
