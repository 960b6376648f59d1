//! Match a puppet target performance against a puppet source and write the plot PNG.
use vsynth_bench::sprites::puppet_performance;
use vsynth_core::NoProgress;
use vsynth_sprites::matching::{match_skeletons, plot, MatchParams};
fn main() {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "/tmp/match_plot.png".into());
    let source = puppet_performance(1200, 0);
    let target = puppet_performance(400, 2);
    let r = match_skeletons(&source, &target, &MatchParams::default(), &NoProgress).unwrap();
    let img = plot::plot_matching(&r, source.len(), &plot::PlotParams::default()).unwrap();
    std::fs::write(&out, plot::encode_png(&img).unwrap()).unwrap();
    println!(
        "blocks: target {} source {}, freeze {}, fluctuations {} -> {out}",
        r.target_blocks.len(),
        r.source_blocks.len(),
        r.max_freeze_frames,
        r.fluctuations
    );
}
