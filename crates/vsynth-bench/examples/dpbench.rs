//! Exact vs pruned DP timing: `dpbench T S candidates [pruned-only]` (env `STATES` = beam states).
//! `DP=exact`, `DP=pruned` or `DP=none` runs only that solve (for instruction counts:
//! subtract a `DP=none` run under callgrind). `SEED=n` shifts the source/target
//! performances (default source 1, target 3 as in `vsynth bench sprites`);
//! `CACHE=dir` stores the cost matrices there and reloads them on later runs;
//! `REVERSE=1` reverses the target (the same objective on reversed paths;
//! a backward beam). `REPS=n` runs n back-to-back exact/pruned pairs and prints per-pair ratios
//! and their median. Without `DP` or `REPS`, `DIFF=1` also prints, per 10th target frame, the exact and pruned source
//! frames and the match-cost rank of the exact one.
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
    let seed: u32 = std::env::var("SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    let (mut mc, sc) = matrices(t, s, seed);
    if std::env::var("REVERSE").is_ok() {
        // Target frames in reverse order (the same objective on reversed paths).
        let rows: Vec<f32> = (0..t).rev().flat_map(|i| mc.row(i).to_vec()).collect();
        mc.data = rows;
    }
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
    if let Some(reps) = std::env::var("REPS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        let mut ratios = Vec::new();
        let (mut tes, mut tps) = (Vec::new(), Vec::new());
        for r in 0..reps {
            let t0 = std::time::Instant::now();
            let e = dp::solve(&p, &DpParams::default(), &NoProgress).unwrap();
            let te = t0.elapsed().as_secs_f64();
            let t0 = std::time::Instant::now();
            let q = dp::solve(&p, &pruned, &NoProgress).unwrap();
            let tp = t0.elapsed().as_secs_f64();
            println!(
                "pair {r}: exact {te:.3}s pruned {tp:.4}s speedup {:.1} cost ratio {:.5}",
                te / tp,
                q.total_cost / e.total_cost
            );
            ratios.push(te / tp);
            tes.push(te);
            tps.push(tp);
        }
        let med = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        println!(
            "median of {reps}: exact {:.3}s pruned {:.4}s paired speedup {:.1}",
            med(&mut tes),
            med(&mut tps),
            med(&mut ratios)
        );
        return;
    }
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
    if std::env::var("DIFF").is_ok() {
        // Per 10th target frame: the exact and pruned source frames and the
        // match-cost rank of the exact one (how far outside the candidates it lies).
        let mc = p.match_cost;
        for i in (0..t).step_by(10) {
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
}

/// The bench's cost matrices (source seed 1 + seed, target seed 3 + seed),
/// cached as raw little-endian f32 under `$CACHE` when set.
fn matrices(t: usize, s: usize, seed: u32) -> (CostMatrix, CostMatrix) {
    let cache = std::env::var("CACHE").ok().map(std::path::PathBuf::from);
    let name = |w: &str| format!("{w}_T{t}_S{s}_seed{seed}.f32");
    let load = |path: &std::path::Path, rows: usize, cols: usize| -> Option<CostMatrix> {
        let b = std::fs::read(path).ok()?;
        (b.len() == rows * cols * 4).then(|| CostMatrix {
            rows,
            cols,
            data: b
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
        })
    };
    if let Some(dir) = &cache {
        if let (Some(mc), Some(sc)) = (
            load(&dir.join(name("mc")), t, s),
            load(&dir.join(name("sc")), s, s),
        ) {
            return (mc, sc);
        }
    }
    let cp = CostParams::default();
    let sf = sequence_features(&vsynth_bench::sprites::puppet_performance(s, 1 + seed), &cp);
    let tf = sequence_features(&vsynth_bench::sprites::puppet_performance(t, 3 + seed), &cp);
    let mc = cost_matrix(&tf, &sf, &cp, 1.0);
    let sc = cost_matrix(&sf, &sf, &cp, 1.0);
    if let Some(dir) = &cache {
        let _ = std::fs::create_dir_all(dir);
        for (w, m) in [("mc", &mc), ("sc", &sc)] {
            let bytes: Vec<u8> = m.data.iter().flat_map(|v| v.to_le_bytes()).collect();
            let _ = std::fs::write(dir.join(name(w)), bytes);
        }
    }
    (mc, sc)
}
