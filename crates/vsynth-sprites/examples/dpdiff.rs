//! Diagnostic: per 10th target frame, the exact and pruned source frames and the
//! match-cost rank of the exact one (`SEED`, `STATES`; needs `CACHE` from dpbench).
use vsynth_core::NoProgress;
use vsynth_sprites::matching::*;
fn main() {
    let seed: u32 = std::env::var("SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    let dir = std::path::PathBuf::from(std::env::var("CACHE").unwrap());
    let load = |w: &str, rows: usize, cols: usize| {
        let b = std::fs::read(dir.join(format!("{w}_T1000_S5000_seed{seed}.f32"))).unwrap();
        CostMatrix {
            rows,
            cols,
            data: b
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
        }
    };
    let (mc, sc) = (load("mc", 1000, 5000), load("sc", 5000, 5000));
    let p = dp::DpProblem {
        match_cost: &mc,
        source_cost: &sc,
        locks: &[],
        rules: None,
    };
    let e = dp::solve(&p, &DpParams::default(), &NoProgress).unwrap();
    let states = std::env::var("STATES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(500);
    let q = dp::solve(
        &p,
        &DpParams {
            mode: DpMode::Pruned {
                candidates: 150,
                states,
            },
            ..DpParams::default()
        },
        &NoProgress,
    )
    .unwrap();
    println!(
        "exact {:.3} pruned {:.3} ratio {:.4}",
        e.total_cost,
        q.total_cost,
        q.total_cost / e.total_cost
    );
    for i in (0..1000).step_by(10) {
        let rank = mc
            .row(i)
            .iter()
            .filter(|&&v| v < mc.get(i, e.chosen[i]))
            .count();
        println!(
            "{i:4} exact {:5} (rank {rank:5}) pruned {:5}",
            e.chosen[i], q.chosen[i]
        );
    }
}
