//! Exact vs pruned DP timing: `dpbench T S candidates [pruned-only]` (env `STATES` = beam states).
//! `DP=exact`, `DP=pruned` or `DP=none` runs only that solve (for instruction counts:
//! subtract a `DP=none` run under callgrind).
use vsynth_core::NoProgress;
use vsynth_sprites::matching::*;
/// CPU seconds (user + system) of this process so far (Linux).
fn cpu() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let rest = stat.rsplit_once(')').map_or("", |r| r.1);
    let f: Vec<f64> = rest
        .split_whitespace()
        .map(|x| x.parse().unwrap_or(0.0))
        .collect();
    (f.get(11).unwrap_or(&0.0) + f.get(12).unwrap_or(&0.0)) / 100.0
}
fn main() {
    let a: Vec<usize> = std::env::args()
        .skip(1)
        .take(3)
        .map(|x| x.parse().unwrap())
        .collect();
    let pruned_only = std::env::args().nth(4).is_some();
    let only = std::env::var("DP").ok();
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
    let pruned = DpParams {
        mode: DpMode::Pruned {
            candidates: k,
            states: std::env::var("STATES")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(0),
        },
        ..DpParams::default()
    };
    match only.as_deref() {
        Some("none") => return,
        Some("exact") => {
            let c0 = cpu();
            let t0 = std::time::Instant::now();
            let e = dp::solve(&p, &DpParams::default(), &NoProgress).unwrap();
            println!(
                "exact {:.3}s cpu {:.2}s work {:.4} cost {:.3}",
                t0.elapsed().as_secs_f64(),
                cpu() - c0,
                e.work_fraction,
                e.total_cost
            );
            return;
        }
        Some("pruned") => {
            let c0 = cpu();
            let t0 = std::time::Instant::now();
            let q = dp::solve(&p, &pruned, &NoProgress).unwrap();
            println!(
                "pruned {:.3}s cpu {:.2}s work {:.5} cost {:.3}",
                t0.elapsed().as_secs_f64(),
                cpu() - c0,
                q.work_fraction,
                q.total_cost
            );
            return;
        }
        _ => {}
    }
    let t0 = std::time::Instant::now();
    let e = if pruned_only {
        dp::solve(&p, &pruned, &NoProgress).unwrap()
    } else {
        dp::solve(&p, &DpParams::default(), &NoProgress).unwrap()
    };
    let te = t0.elapsed().as_secs_f64();
    let t0 = std::time::Instant::now();
    let q = dp::solve(&p, &pruned, &NoProgress).unwrap();
    let tp = t0.elapsed().as_secs_f64();
    println!("exact {te:.3}s work {:.4} cost {:.3} | pruned {tp:.3}s work {:.5} cost {:.3} ratio {:.4} speedup {:.1}", e.work_fraction, e.total_cost, q.work_fraction, q.total_cost, q.total_cost / e.total_cost, te / tp);
}
