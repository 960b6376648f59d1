//! The whole chapter-4 pipeline after registration, for the service adapter:
//! mosaic → static background → segmentation → augmented video.

use super::{augment, AugmentParams, AugmentResult};
use crate::background::{
    build_mosaic_from_source, estimate_background, BackgroundParams, MosaicParams,
};
use crate::error::PanoramaError;
use crate::segment::{segment, SegmentParams};
use nalgebra::Matrix3;
use vsynth_core::geometry::BinaryMask;
use vsynth_core::progress::{Progress, SubProgress};
use vsynth_core::video::FrameSource;
use vsynth_core::Frame;

/// Parameters of every stage.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PipelineParams {
    pub mosaic: MosaicParams,
    pub background: BackgroundParams,
    pub segment: SegmentParams,
    pub augment: AugmentParams,
}

/// What the pipeline produces.
#[derive(Debug, Clone)]
pub struct PipelineOutput {
    /// Static panorama (mosaic plane; reference pixel = mosaic pixel + `origin`).
    pub background: Frame,
    /// Mosaic pixels seen by some frame.
    pub coverage: BinaryMask,
    /// Reference-frame coordinates of mosaic pixel (0, 0).
    pub origin: (f64, f64),
    /// Foreground masks in original frame coordinates (`None` = unregistered).
    pub foreground: Vec<Option<BinaryMask>>,
    /// Fraction of lattice nodes classified dynamic (eq. 4.23).
    pub dynamic_fraction: f64,
    /// Augmented frames through the virtual camera.
    pub augmented: AugmentResult,
}

/// Run background, segmentation and augmentation on registered frames
/// (`homographies[i]` maps frame `i` to the reference frame).
pub fn run_pipeline(
    source: &mut dyn FrameSource,
    homographies: &[Option<Matrix3<f64>>],
    params: &PipelineParams,
    progress: &dyn Progress,
) -> Result<PipelineOutput, PanoramaError> {
    let count = source.info().frame_count as usize;
    if homographies.len() != count {
        return Err(PanoramaError::invalid(
            "homographies",
            format!("one per frame ({count})"),
            homographies.len(),
        ));
    }
    let m = build_mosaic_from_source(
        source,
        homographies,
        &params.mosaic,
        &SubProgress::new(progress, 0.0, 0.15),
    )?;
    let bg = estimate_background(
        &m,
        &params.background,
        &SubProgress::new(progress, 0.15, 0.5),
    )?;
    let seg = segment(
        &m,
        &bg.image,
        &bg.lattice,
        &params.segment,
        &SubProgress::new(progress, 0.5, 0.6),
    )?;
    let augmented = augment(
        &m,
        &bg,
        &seg,
        &params.augment,
        &SubProgress::new(progress, 0.6, 1.0),
    )?;
    let foreground = (0..m.frames.len()).map(|i| seg.frame_mask(&m, i)).collect();
    let dynamic_fraction = seg.dynamic_nodes.iter().filter(|d| **d).count() as f64
        / seg.dynamic_nodes.len().max(1) as f64;
    Ok(PipelineOutput {
        background: bg.image,
        coverage: bg.coverage,
        origin: m.origin,
        foreground,
        dynamic_fraction,
        augmented,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::background::tests::lingering_scene;
    use vsynth_core::video::MemorySource;
    use vsynth_core::NoProgress;

    #[test]
    fn pipeline_runs_end_to_end_and_rejects_a_single_frame() {
        let (frames, hs, world, _) = lingering_scene(12);
        let mut src = MemorySource::new(frames.clone(), 25.0).unwrap();
        let params = PipelineParams {
            background: crate::background::tests::small_params(),
            ..PipelineParams::default()
        };
        let out = run_pipeline(&mut src, &hs, &params, &NoProgress).unwrap();
        assert_eq!(out.background.dimensions(), world.dimensions());
        assert_eq!(out.foreground.len(), 12);
        assert_eq!(out.augmented.frames.len(), 12);
        let mut one = MemorySource::new(frames[..1].to_vec(), 25.0).unwrap();
        let e = run_pipeline(&mut one, &hs[..1], &params, &NoProgress).unwrap_err();
        assert!(
            matches!(
                e,
                PanoramaError::TooFewFrames {
                    expected: 2,
                    got: 1
                }
            ),
            "{e}"
        );
    }
}
