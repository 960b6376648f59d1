//! Analysis with a user-edited occlusion map (thesis §2.3.1.2): the user
//! corrects the map of a first analysis (paints occluders static, removes
//! false ones) and the analysis runs again with the corrected map in place of
//! the computed one.

use image::GrayImage;
use vsynth_core::video::FrameSource;
use vsynth_core::Progress;

use super::AnalyzeParams;
use crate::annotation::VehicleAnnotation;
use crate::occlusion::OcclusionMap;
use crate::scene::Scene;
use crate::TrafficError;

/// Analyse `source` as [`super::analyze`] does, with the occlusion map read
/// from `occlusion` (same size as the video; pixels ≥ 128 are fluctuating,
/// the others static occluders) instead of computed.
///
/// The scene is the one a first analysis followed by
/// [`Scene::set_occlusion_map`] and a second analysis with that map gives
/// (the stored map round-trips exactly), without the first analysis.
pub fn analyze_with_occlusion_image(
    source: &mut dyn FrameSource,
    vehicles: &[VehicleAnnotation],
    occlusion: &GrayImage,
    params: &AnalyzeParams,
    progress: &dyn Progress,
) -> Result<Scene, TrafficError> {
    super::analyze_over_median(
        source,
        Some(OcclusionMap::from_image(occlusion)),
        vehicles,
        params,
        progress,
    )
}

#[cfg(test)]
mod tests {
    use super::super::analyze_with_background;
    use super::super::test_clip::{clip, CLIP_H, CLIP_W};
    use super::*;
    use vsynth_core::background::temporal_median;
    use vsynth_core::{Classify, ErrorKind, NoProgress};

    /// The analysis before this function existed: a probe analysis whose
    /// stored map is replaced by the edited one, then a second analysis.
    fn two_pass(
        source: &mut dyn FrameSource,
        vehicles: &[VehicleAnnotation],
        occlusion: &GrayImage,
        params: &AnalyzeParams,
    ) -> Scene {
        let bg = temporal_median(source, &params.background, &NoProgress).expect("median");
        let mut probe = analyze_with_background(source, &bg, None, vehicles, params, &NoProgress)
            .expect("probe");
        probe.set_occlusion_map(occlusion).expect("same size");
        let occ = probe.occlusion_map().expect("decodes");
        analyze_with_background(source, &bg, Some(occ), vehicles, params, &NoProgress)
            .expect("second pass")
    }

    #[test]
    fn an_edited_map_gives_the_scene_of_the_two_pass_analysis() {
        let (mut src, vehicles) = clip();
        // An edit: a static block painted over part of the road, grey levels
        // either side of the 128 threshold elsewhere.
        let edited = GrayImage::from_fn(CLIP_W, CLIP_H, |x, y| {
            image::Luma([if (20..30).contains(&x) && y < 10 {
                0
            } else if x % 2 == 0 {
                200
            } else {
                130
            }])
        });
        let params = AnalyzeParams::default();
        let one = analyze_with_occlusion_image(&mut src, &vehicles, &edited, &params, &NoProgress)
            .expect("analysis");
        let two = two_pass(&mut src, &vehicles, &edited, &params);
        assert_eq!(one.occlusion_png, two.occlusion_png);
        assert_eq!(one.background_png, two.background_png);
        assert_eq!(one.vehicles, two.vehicles);
        assert_eq!(one.road, two.road);
        let occ = one.occlusion_map().expect("decodes");
        assert!(!occ.is_fluctuating(25, 5) && occ.is_fluctuating(25, 20));
    }

    #[test]
    fn an_edited_map_of_another_size_names_the_occlusion_map() {
        let (mut src, vehicles) = clip();
        let small = GrayImage::new(CLIP_W - 1, CLIP_H);
        let e = analyze_with_occlusion_image(
            &mut src,
            &vehicles,
            &small,
            &AnalyzeParams::default(),
            &NoProgress,
        )
        .expect_err("size");
        assert_eq!(e.kind(), ErrorKind::field("occlusion_map"));
    }
}
