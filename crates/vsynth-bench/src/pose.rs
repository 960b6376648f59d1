//! Pose-synthesis benchmark on the procedural wardrobe scene
//! (`vsynth_scenes::wardrobe`): quality of MRF fusion vs the averaging
//! baseline against the exact truth, ARAP handle error, and the time to
//! synthesise a 1-megapixel output from 4 inputs.

use image::RgbImage;
use std::time::Instant;
use vsynth_core::geometry::BinaryMask;
use vsynth_core::NoProgress;
use vsynth_pose::fusion::FusionMode;
use vsynth_pose::metrics::{psnr_masked, ssim_masked};
use vsynth_pose::segment::SpriteSource;
use vsynth_pose::PoseError;
use vsynth_pose::{synthesize_pose, PoseInput, PoseOutput, PoseParams};
use vsynth_scenes::wardrobe::{self, WardrobeScene};
use vsynth_skeleton::{human21, SkeletonFrame};

/// Bench metrics (dB, SSIM in 0–1, pixels, seconds).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PoseBench {
    /// Quality scene size.
    pub width: u32,
    pub height: u32,
    pub inputs: usize,
    /// MRF fusion vs truth inside the true silhouette.
    pub psnr_db: f64,
    pub ssim: f64,
    /// Averaging baseline vs truth inside the true silhouette.
    pub average_psnr_db: f64,
    pub average_ssim: f64,
    /// Both methods inside the overlap region (pixels fused from ≥ 2 candidates).
    pub overlap_psnr_db: f64,
    pub average_overlap_psnr_db: f64,
    /// `overlap_psnr_db − average_overlap_psnr_db` (goal ≥ 2 dB).
    pub overlap_gain_db: f64,
    pub overlap_pixels: usize,
    /// Mean ARAP handle error after deformation.
    pub arap_residual_px: f64,
    /// Seconds for one 1000×1000 synthesis from 4 inputs (goal ≤ 10 s); in
    /// `quick` mode a 200×200 run instead.
    pub synth_s_1mp: f64,
    pub synth_size: u32,
    pub fusion_nodes: usize,
    pub bp_iterations: usize,
}

fn inputs_of(scene: &WardrobeScene) -> Vec<PoseInput> {
    scene
        .inputs
        .iter()
        .map(|s| PoseInput {
            image: s.image.clone(),
            skeleton: Some(SkeletonFrame::from_points(&s.pose)),
            sprite: SpriteSource::Plate {
                plate: scene.background.clone(),
                threshold: 20.0,
            },
        })
        .collect()
}

fn run(scene: &WardrobeScene, params: &PoseParams) -> Result<(PoseOutput, RgbImage), PoseError> {
    let target = SkeletonFrame::from_points(&scene.target.pose);
    let out = synthesize_pose(
        &inputs_of(scene),
        &human21(),
        &target,
        Some(&scene.background),
        params,
        &NoProgress,
    )?;
    let img = out
        .composite
        .clone()
        .unwrap_or_else(|| scene.background.clone());
    Ok((out, img))
}

/// Run the bench with default parameters (`quick`: small sizes for tests).
pub fn bench_metrics(quick: bool) -> Result<PoseBench, PoseError> {
    bench_with(quick, &PoseParams::default())
}

/// Run the bench with the given parameters (the MRF run; the baseline only switches the fusion mode).
pub fn bench_with(quick: bool, params: &PoseParams) -> Result<PoseBench, PoseError> {
    let (w, h) = if quick { (160, 200) } else { (320, 400) };
    let scene = wardrobe::scene(w, h, 3);
    let truth_mask = BinaryMask {
        width: w as usize,
        height: h as usize,
        data: scene.target.mask.pixels().map(|p| p[0] > 127).collect(),
    };
    let params = params.clone();
    let (mrf, mrf_img) = run(&scene, &params)?;
    let avg_params = PoseParams {
        fusion: FusionMode::Average,
        ..params.clone()
    };
    let (_, avg_img) = run(&scene, &avg_params)?;
    let truth = &scene.target.image;
    let ov = BinaryMask {
        width: mrf.overlap.width,
        height: mrf.overlap.height,
        data: mrf
            .overlap
            .data
            .iter()
            .zip(&truth_mask.data)
            .map(|(a, b)| *a && *b)
            .collect(),
    };
    let overlap_psnr_db = psnr_masked(&mrf_img, truth, &ov);
    let average_overlap_psnr_db = psnr_masked(&avg_img, truth, &ov);
    // Timing: 1 MP from 4 inputs.
    let size = if quick { 200 } else { 1000 };
    let big = wardrobe::scene(size, size, 4);
    let t0 = Instant::now();
    let (_, _) = run(&big, &params)?;
    let synth_s_1mp = t0.elapsed().as_secs_f64();
    Ok(PoseBench {
        width: w,
        height: h,
        inputs: scene.inputs.len(),
        psnr_db: psnr_masked(&mrf_img, truth, &truth_mask),
        ssim: ssim_masked(&mrf_img, truth, &truth_mask),
        average_psnr_db: psnr_masked(&avg_img, truth, &truth_mask),
        average_ssim: ssim_masked(&avg_img, truth, &truth_mask),
        overlap_psnr_db,
        average_overlap_psnr_db,
        overlap_gain_db: overlap_psnr_db - average_overlap_psnr_db,
        overlap_pixels: ov.count(),
        arap_residual_px: mrf.stats.arap_residual_px,
        synth_s_1mp,
        synth_size: size,
        fusion_nodes: mrf.stats.fusion_nodes,
        bp_iterations: mrf.stats.bp_iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quick_bench_shows_fusion_beating_averaging_in_the_overlaps() {
        let b = bench_metrics(true).unwrap();
        eprintln!("{}", serde_json::to_string_pretty(&b).unwrap());
        assert!(b.overlap_pixels > 100);
        // Both methods land the figure on the truth (a misplaced part would be < 20 dB).
        assert!(
            b.average_psnr_db > 20.0 && b.overlap_psnr_db > 20.0,
            "{b:?}"
        );
        assert!((b.overlap_gain_db - (b.overlap_psnr_db - b.average_overlap_psnr_db)).abs() < 1e-9);
        // Fusion keeps one input's folds per region where averaging ghosts them.
        assert!(b.overlap_gain_db > 1.0, "{b:?}");
        assert!(b.psnr_db > 20.0, "{b:?}");
        assert!(b.arap_residual_px < 0.5, "{b:?}");
    }
}
