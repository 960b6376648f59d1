//! Pair `segment` (thesis §4.3.4–4.3.5): static-camera foreground on a
//! dynamic background (waving foliage, rippling water; `vsynth_scenes::
//! dynamic_bg`, exact actor masks), vsynth's
//! `vsynth_panorama::segment::static_camera::segment_static_frames` against
//! OpenCV's MOG2 background subtractor with a 3×3 opening
//! (`scripts/bg_subtract.py`, the baseline of `vsynth bench panorama`).
//! Quality: foreground F1 against the truth (`segment_f1`, `mog2_f1`,
//! `segment_f1_gain` = ours − MOG2's). The script runs OpenCV with its
//! default thread count; its figure stands in both thread columns.

use vsynth_bench::panorama::bench_segment::{dyn_bg_scene_params, fg_f1, opencv_baselines};
use vsynth_core::NoProgress;
use vsynth_panorama::segment::static_camera::{segment_static_frames, StaticSegmentParams};

use super::{in_pool, skipped, speed_metrics, time_ms, BenchError, Metrics, THREADS};

pub fn run(quick: bool) -> Result<Metrics, BenchError> {
    let scene = vsynth_scenes::dynamic_bg::render(&dyn_bg_scene_params(quick))?;
    let params = StaticSegmentParams::default();
    let mut vs = [0.0; 2];
    let mut masks = None;
    for (i, &t) in THREADS.iter().enumerate() {
        let (times, out) = in_pool(t, || {
            time_ms(1, || {
                segment_static_frames(&scene.frames, &params, &NoProgress)
            })
        })?;
        vs[i] = super::median_of(&times);
        masks = Some(out?.masks);
    }
    let ours = fg_f1(&masks.ok_or("no segmentation run")?, &scene.fg_masks);
    let mut m = match opencv_baselines(&scene.frames) {
        Err(why) => skipped("segment", &why, vs),
        Ok(base) => {
            let mog2_ms = base.mog2.1 * 1e3;
            let mog2 = fg_f1(&base.mog2.0, &scene.fg_masks);
            let mut m = speed_metrics("segment", vs, [mog2_ms, mog2_ms]);
            m.insert("mog2_f1".into(), mog2);
            m.insert("segment_f1_gain".into(), ours - mog2);
            m
        }
    };
    m.insert("segment_f1".into(), ours);
    Ok(m)
}
