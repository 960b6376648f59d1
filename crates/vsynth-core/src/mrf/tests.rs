//! Tests of the BP solver against brute force and on toy problems.

use super::*;
use crate::NoProgress;

/// Tiny deterministic PRNG so tests need no extra dependency.
struct Lcg(u64);
impl Lcg {
    fn next_f32(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32) / ((1u64 << 24) as f32)
    }
}

fn brute_force(g: &Graph, p: &dyn Potentials) -> (Vec<usize>, f64) {
    let n = g.node_count();
    let mut labels = vec![0usize; n];
    let mut best = (labels.clone(), f64::INFINITY);
    loop {
        let e = energy(g, p, &labels).unwrap();
        if e < best.1 {
            best = (labels.clone(), e);
        }
        let mut i = 0;
        loop {
            if i == n {
                return best;
            }
            labels[i] += 1;
            if labels[i] < g.num_labels(i) {
                break;
            }
            labels[i] = 0;
            i += 1;
        }
    }
}

fn random_tables(g: &Graph, rng: &mut Lcg) -> TablePotentials {
    let unary = (0..g.node_count())
        .map(|n| (0..g.num_labels(n)).map(|_| 4.0 * rng.next_f32()).collect())
        .collect();
    let pair = g
        .edges()
        .iter()
        .map(|&(a, b)| {
            (0..g.num_labels(a) * g.num_labels(b))
                .map(|_| 4.0 * rng.next_f32())
                .collect()
        })
        .collect();
    TablePotentials::with_tables(g, unary, pair).unwrap()
}

fn exact_params(schedule: Schedule) -> BpParams {
    BpParams {
        max_iterations: 30,
        tolerance: 0.0,
        stable_iterations: 0,
        schedule,
        ..BpParams::default()
    }
}

#[test]
fn bp_finds_the_global_minimum_on_random_chains_and_trees_for_every_schedule() {
    let mut rng = Lcg(7);
    // A chain with varying label counts and a branching tree (edges out of order).
    let chain = Graph::new(vec![2, 3, 4, 2, 3, 2], (0..5).map(|i| (i, i + 1)).collect()).unwrap();
    let tree = Graph::new(
        vec![3, 2, 3, 2, 3, 2, 2],
        vec![(3, 0), (0, 1), (0, 2), (2, 4), (5, 2), (6, 1)],
    )
    .unwrap();
    for g in [&chain, &tree] {
        for _ in 0..5 {
            let p = random_tables(g, &mut rng);
            let (_, best_e) = brute_force(g, &p);
            for sched in [
                Schedule::Flooding,
                Schedule::Coloured,
                Schedule::Priority { confidence: 1.0 },
            ] {
                let sol = solve(g, &p, &exact_params(sched), &NoProgress).unwrap();
                assert!(
                    (sol.energy - best_e).abs() < 1e-4,
                    "{sched:?}: BP energy {} vs brute force {best_e}",
                    sol.energy
                );
                assert!((energy(g, &p, &sol.labels).unwrap() - sol.energy).abs() < 1e-6);
            }
        }
    }
}

#[test]
fn bp_with_damping_still_solves_a_chain_exactly() {
    let mut rng = Lcg(99);
    let g = Graph::grid_2d(7, 1, |x, _| 2 + x % 3).unwrap();
    let p = random_tables(&g, &mut rng);
    let (_, best_e) = brute_force(&g, &p);
    let params = BpParams {
        damping: 0.5,
        max_iterations: 100,
        ..exact_params(Schedule::Flooding)
    };
    let sol = solve(&g, &p, &params, &NoProgress).unwrap();
    assert!((sol.energy - best_e).abs() < 1e-4);
}

/// A binary image (a square) corrupted by noise, as unaries; Potts smoothing.
#[allow(clippy::type_complexity)]
fn denoise_problem(
    w: usize,
    h: usize,
) -> (
    Graph,
    TablePotentials<impl Fn(usize, usize, usize) -> f32 + Sync>,
    Vec<usize>,
) {
    let g = Graph::grid_2d(w, h, |_, _| 2).unwrap();
    let mut rng = Lcg(3);
    let mut truth = Vec::new();
    let unary = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let t = usize::from(x > w / 4 && x < 3 * w / 4 && y > h / 4 && y < 3 * h / 4);
            truth.push(t);
            // Observed value flips with probability 0.25.
            let obs = if rng.next_f32() < 0.25 { 1 - t } else { t };
            (0..2).map(|l| if l == obs { 0.0 } else { 1.0 }).collect()
        })
        .collect();
    let p = TablePotentials::with_fn(&g, unary, |_, a, b| if a == b { 0.0 } else { 0.6 }).unwrap();
    (g, p, truth)
}

#[test]
fn bp_denoises_a_grid_with_lower_energy_and_fewer_errors_than_the_unaries() {
    let (g, p, truth) = denoise_problem(24, 20);
    let unary_only: Vec<usize> = (0..g.node_count())
        .map(|n| usize::from(p.unary(n, 1) < p.unary(n, 0)))
        .collect();
    let e0 = energy(&g, &p, &unary_only).unwrap();
    let errors = |l: &[usize]| l.iter().zip(&truth).filter(|(a, b)| a != b).count();
    for sched in [Schedule::Coloured, Schedule::Flooding] {
        let sol = solve(
            &g,
            &p,
            &BpParams {
                schedule: sched,
                ..BpParams::default()
            },
            &NoProgress,
        )
        .unwrap();
        assert!(
            sol.energy < 0.8 * e0,
            "{sched:?}: {} vs unary-only {e0}",
            sol.energy
        );
        assert!(
            errors(&sol.labels) * 4 < errors(&unary_only),
            "{sched:?}: {} errors vs {}",
            errors(&sol.labels),
            errors(&unary_only)
        );
    }
}

#[test]
fn bp_on_a_3d_grid_smooths_along_time_too() {
    // 3×3×4 grid; node (1,1,2) alone prefers label 1, all neighbours prefer 0 strongly.
    let g = Graph::grid_3d(3, 3, 4, |_, _, _| 2).unwrap();
    assert_eq!(g.edge_count(), 24 + 24 + 27);
    let target = 1 + 3 * (1 + 3 * 2);
    let unary = (0..g.node_count())
        .map(|n| {
            if n == target {
                vec![1.0, 0.0]
            } else {
                vec![0.0, 3.0]
            }
        })
        .collect();
    let p = TablePotentials::with_fn(&g, unary, |_, a, b| if a == b { 0.0 } else { 0.5 }).unwrap();
    let sol = solve(&g, &p, &BpParams::default(), &NoProgress).unwrap();
    assert!(sol.labels.iter().all(|&l| l == 0));
    assert!(sol.converged);
}

#[test]
fn pruning_keeps_the_optimum_and_drops_labels_on_an_easy_problem() {
    // 6×5 grid, 8 labels, unary strongly favours label (x + y) % 3, weak truncated-linear smoothing.
    let g = Graph::grid_2d(6, 5, |_, _| 8).unwrap();
    let unary: Vec<Vec<f32>> = (0..30)
        .map(|i| {
            let want = (i % 6 + i / 6) % 3;
            (0..8)
                .map(|l| if l == want { 0.0 } else { 5.0 + l as f32 })
                .collect()
        })
        .collect();
    let smooth = |_: usize, a: usize, b: usize| 0.2 * (a as f32 - b as f32).abs().min(2.0);
    let p = TablePotentials::with_fn(&g, unary.clone(), smooth).unwrap();
    let plain = solve(&g, &p, &BpParams::default(), &NoProgress).unwrap();
    for mode in [PruneMode::Conservative, PruneMode::Aggressive] {
        let params = BpParams {
            pruning: Some(PruneParams {
                start_iteration: 1,
                threshold: 3.0,
                min_labels: 2,
                max_labels: 3,
                mode,
            }),
            ..BpParams::default()
        };
        let pruned = solve(&g, &p, &params, &NoProgress).unwrap();
        assert_eq!(pruned.labels, plain.labels, "{mode:?}");
        assert!((pruned.energy - plain.energy).abs() < 1e-6);
        assert!(
            pruned.active_labels.iter().all(|&n| (2..=3).contains(&n)),
            "{:?}",
            pruned.active_labels
        );
    }
    // The optimum is the unary argmin labelling here (smoothing is too weak to matter).
    let want: Vec<usize> = (0..30).map(|i| (i % 6 + i / 6) % 3).collect();
    assert_eq!(plain.labels, want);
}

#[test]
fn invalid_graphs_and_params_are_reported_by_name() {
    assert_eq!(
        Graph::new(vec![2, 0], vec![]).unwrap_err(),
        MrfError::NoLabels { node: 1 }
    );
    assert!(matches!(
        Graph::new(vec![2, 2], vec![(0, 2)]),
        Err(MrfError::InvalidEdge { edge: 0, b: 2, .. })
    ));
    assert!(matches!(
        Graph::new(vec![2], vec![(0, 0)]),
        Err(MrfError::InvalidEdge { .. })
    ));
    let g = Graph::grid_2d(2, 2, |_, _| 2).unwrap();
    let p = TablePotentials::with_fn(&g, vec![vec![0.0; 2]; 4], |_, _, _| 0.0).unwrap();
    let bad = BpParams {
        damping: 1.0,
        ..BpParams::default()
    };
    assert!(matches!(
        solve(&g, &p, &bad, &NoProgress),
        Err(MrfError::InvalidParam {
            field: "damping",
            ..
        })
    ));
    assert!(matches!(
        energy(&g, &p, &[0, 1, 2, 0]),
        Err(MrfError::InvalidLabel { node: 2, .. })
    ));
    let nan = TablePotentials::with_fn(&g, vec![vec![0.0, f32::NAN]; 4], |_, _, _| 0.0).unwrap();
    assert!(matches!(
        solve(&g, &nan, &BpParams::default(), &NoProgress),
        Err(MrfError::NanPotential { .. })
    ));
}

#[test]
fn infinite_costs_forbid_labels_without_producing_nan() {
    let g = Graph::grid_2d(4, 1, |_, _| 3).unwrap();
    let unary = vec![vec![0.0, f32::INFINITY, 1.0]; 4];
    let p = TablePotentials::with_fn(
        &g,
        unary,
        |_, a, b| if a == b { 0.0 } else { f32::INFINITY },
    )
    .unwrap();
    let sol = solve(&g, &p, &exact_params(Schedule::Coloured), &NoProgress).unwrap();
    assert_eq!(sol.labels, vec![0; 4]);
    assert_eq!(sol.energy, 0.0);
}

#[test]
fn a_canceled_solve_returns_canceled() {
    struct Cancel;
    impl crate::Progress for Cancel {
        fn report(&self, _: &str, _: f64, _: &str) {}
        fn is_canceled(&self) -> bool {
            true
        }
    }
    let g = Graph::grid_2d(3, 3, |_, _| 2).unwrap();
    let p = TablePotentials::with_fn(&g, vec![vec![0.0; 2]; 9], |_, _, _| 0.0).unwrap();
    assert_eq!(
        solve(&g, &p, &BpParams::default(), &Cancel).unwrap_err(),
        MrfError::Canceled
    );
}

#[test]
fn the_two_label_kernels_give_the_same_solution_as_the_general_ones() {
    let mut rng = Lcg(2012);
    let grid = Graph::grid_2d(13, 9, |_, _| 2).unwrap();
    // An irregular graph: random edges, some duplicated, some nodes isolated.
    let mut edges = Vec::new();
    for _ in 0..90 {
        let a = (rng.next_f32() * 60.0) as usize;
        let b = (rng.next_f32() * 60.0) as usize;
        if a != b {
            edges.push((a, b));
        }
    }
    edges.push(edges[0]);
    let irregular = Graph::new(vec![2; 62], edges).unwrap();
    let mut compared = 0;
    for g in [&grid, &irregular] {
        for case in 0..12 {
            let mut p = random_tables(g, &mut rng);
            if case % 3 == 0 {
                // Forbidden labels and Potts-like tables.
                p.unary[case % g.node_count()][1] = f32::INFINITY;
                for t in p.pairwise.iter_mut().flatten() {
                    t[0] = 0.0;
                    t[3] = 0.0;
                }
            }
            for schedule in [Schedule::Flooding, Schedule::Coloured] {
                let params = BpParams {
                    max_iterations: 5 + case,
                    damping: if case % 2 == 0 { 0.0 } else { 0.4 },
                    stable_iterations: case % 4,
                    schedule,
                    ..BpParams::default()
                };
                let fast = solve::solve_with(g, &p, &params, &NoProgress, true).unwrap();
                let general = solve::solve_with(g, &p, &params, &NoProgress, false).unwrap();
                assert_eq!(fast, general, "case {case}, {schedule:?}");
                assert_eq!(fast.energy.to_bits(), general.energy.to_bits());
                compared += 1;
            }
        }
    }
    assert_eq!(compared, 48);
}
