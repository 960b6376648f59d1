//! The temporal figures of the augmented video on the quick dynamic-pan
//! scene (`bench_augment`'s) for chosen settings of eq. 4.25 and the seam
//! blending, one line per setting:
//!
//! `cargo run -p vsynth-bench --example augment_ablation -- LAMBDA,BAND_PX,BAND_FRAMES …`
//!
//! e.g. `-- 0,0,4 1,0,4 0,4,4 1,4,4` (before, eq. 4.25 alone, seam blending
//! alone, both).

use vsynth_bench::panorama::bench_augment::dynamic_pan_metrics;
use vsynth_panorama::augment::AugmentParams;
use vsynth_scenes::dynamic_pan::DynamicPanParams;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let scene = DynamicPanParams::default();
    for spec in std::env::args().skip(1) {
        let v: Vec<f64> = spec.split(',').map(str::parse).collect::<Result<_, _>>()?;
        let [lambda, band_px, band_frames] = v[..] else {
            return Err(format!("`{spec}`: expected LAMBDA,BAND_PX,BAND_FRAMES").into());
        };
        let p = AugmentParams {
            lambda: lambda as f32,
            seam_band_px: band_px as usize,
            seam_band_frames: band_frames as usize,
            ..AugmentParams::default()
        };
        let b = dynamic_pan_metrics(&scene, &p)?;
        println!(
            "{spec}: temporal_seam_ratio {:.3} (boundary {:.2} / inside {:.2}), augment_dynamic_psnr_db {:.2}, flicker_index_fill {:.3}",
            b.temporal_seam_ratio,
            b.seam_change_boundary,
            b.seam_change_inside,
            b.augment_dynamic_psnr_db,
            b.flicker_index_fill
        );
    }
    Ok(())
}
