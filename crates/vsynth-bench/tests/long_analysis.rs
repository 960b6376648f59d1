//! The long-footage analysis bench on its small variant: a generated clip streamed through
//! the whole analysis.

#[test]
fn the_quick_long_analysis_models_every_vehicle_of_the_streamed_clip() {
    let m = vsynth_bench::traffic::bench::long_analysis_metrics(true).unwrap();
    assert_eq!(m["long_analysis_frames"], 1000.0);
    assert_eq!(m["long_analysis_vehicles"], 5.0);
    assert!(m["long_analysis_recon_psnr_db"] > 30.0, "{m:?}");
    assert!(m["long_analysis_compression_ratio"] < 1.0, "{m:?}");
    // Every frame is generated for the occlusion map, a few more for the median and the spans.
    assert!(m["long_analysis_frames_generated"] >= 1000.0, "{m:?}");
    assert!(m["long_analysis_s"] >= m["long_analysis_generate_s"]);
}
