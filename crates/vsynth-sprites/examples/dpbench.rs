use vsynth_core::NoProgress;
use vsynth_sprites::matching::*;
fn main() {
    let a: Vec<usize> = std::env::args()
        .skip(1)
        .take(3)
        .map(|x| x.parse().unwrap())
        .collect();
    let pruned_only = std::env::args().nth(4).is_some();
    let (t, s, k) = (a[0], a[1], a[2]);
    let cp = CostParams::default();
    let sf = sequence_features(&vsynth_sprites::bench::puppet_performance(s, 1), &cp);
    let tf = sequence_features(&vsynth_sprites::bench::puppet_performance(t, 3), &cp);
    let mc = cost_matrix(&tf, &sf, &cp, 1.0);
    let sc = cost_matrix(&sf, &sf, &cp, 1.0);
    let p = dp::DpProblem {
        match_cost: &mc,
        source_cost: &sc,
        locks: &[],
        rules: None,
    };
    let t0 = std::time::Instant::now();
    let e = if pruned_only {
        dp::solve(
            &p,
            &DpParams {
                mode: DpMode::Pruned {
                    candidates: k,
                    states: std::env::var("STATES")
                        .ok()
                        .and_then(|v| v.parse().ok())
                        .unwrap_or(0),
                },
                ..DpParams::default()
            },
            &NoProgress,
        )
        .unwrap()
    } else {
        dp::solve(&p, &DpParams::default(), &NoProgress).unwrap()
    };
    let te = t0.elapsed().as_secs_f64();
    let t0 = std::time::Instant::now();
    let q = dp::solve(
        &p,
        &DpParams {
            mode: DpMode::Pruned {
                candidates: k,
                states: std::env::var("STATES")
                    .ok()
                    .and_then(|v| v.parse().ok())
                    .unwrap_or(0),
            },
            ..DpParams::default()
        },
        &NoProgress,
    )
    .unwrap();
    let tp = t0.elapsed().as_secs_f64();
    println!("exact {te:.3}s work {:.4} cost {:.3} | pruned {tp:.3}s work {:.5} cost {:.3} ratio {:.4} speedup {:.1}", e.work_fraction, e.total_cost, q.work_fraction, q.total_cost, q.total_cost / e.total_cost, te / tp);
}
