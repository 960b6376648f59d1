//! Dynamic programming over source frames for each target frame (thesis
//! Table 3.1) with the repeat and fluctuation penalties of §3.3.2.
//!
//! For target `i` and source `j` we choose the predecessor `k` minimising
//! `Prev[k] + C(T_i,S_j) + C(S_j,S_k) + α·repeat(i,j,k) + β·fluctuation(i,j,k)`:
//!
//! * `repeat` is non-zero only for `k == j`: the length of the run of `j` on
//!   the best path into `(i−1, k)`, so freezes cost more the longer they last;
//! * `fluctuation` is 1 when the step `k → j` reverses the direction of the
//!   last non-zero step on the path into `(i−1, k)` (back-and-forth stutter).
//!
//! Both penalties depend on `k` only through `k == j`, `k < j` or `k > j` and
//! per-`k` state, so the minimum over `k` splits into the `k == j` case plus
//! two contiguous row scans of `Prev'[k] + C(S_j,S_k)` over a precomputed
//! `S×S` matrix. Rows are processed in parallel. The exact mode visits only
//! the blocks of 16 predecessors whose lower bound `min Prev' + min C` can
//! beat the best so far ([`super::scan::block_search`]: bounds compared eight
//! at a time into a bit mask, a block tested as two AVX2 vectors without a
//! horizontal reduction unless it improves); worst case O(T·S²). The pruned
//! mode scans only the top-K predecessors by `Prev` plus `j±3` and similar
//! frames, O(T·S·K), reading candidate rows contiguously. With a beam
//! (`states > 0`, symmetric costs) a row is solved by the `beam` module in
//! time proportional to its few hundred states instead of S: bit-set states,
//! 8 states per AVX2 block, best matches selected for 64 target rows at once.
//!
//! The solver is split along its seams: [`checks`] validates the problem,
//! [`rows`] applies rules and locks to the match-cost rows, [`state`] is the
//! one state every mode works on (`Prev`, runs, directions, back-links),
//! [`row`] builds a row from a mode's predecessor search, and the modes are
//! [`exact`], [`pruned`] and the pruned mode's beam ([`beam_rows`]).

mod beam_rows;
mod checks;
mod exact;
mod pruned;
mod row;
mod rows;
mod state;

use std::sync::atomic::{AtomicU64, Ordering};

use self::beam_rows::BeamRows;
use self::exact::Exact;
use self::pruned::{looks_symmetric, Pruned};
use self::row::{relax_row, RowInput};
use self::rows::Rows;
use self::state::DpState;
use super::cost::CostMatrix;
use crate::SpritesError;
use vsynth_core::Progress;

/// How the minimum over predecessors is searched.
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum DpMode {
    /// Every predecessor (exact).
    Exact,
    /// Only the `candidates` predecessors with the lowest `Prev`, plus `j±3`
    /// and the 4 source frames most similar to `j`. With `states > 0` (a beam)
    /// only the `states` source frames that match target `i` best, plus the
    /// successors `k..=k+3` of the candidates, are kept as states of row `i`.
    Pruned {
        candidates: usize,
        #[serde(default)]
        states: usize,
    },
}

/// Penalty weights of Table 3.1.
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DpParams {
    /// α: cost per step of an ongoing repetition (times the run length).
    pub repeat_weight: f32,
    /// β: cost of a step that reverses the direction of the previous jump.
    pub fluctuation_weight: f32,
    /// How the minimum over predecessors is searched (default `{"kind": "exact"}`).
    #[cfg_attr(feature = "schema", schema(default))]
    pub mode: DpMode,
}

impl Default for DpParams {
    fn default() -> Self {
        Self {
            repeat_weight: 0.05,
            fluctuation_weight: 0.5,
            mode: DpMode::Exact,
        }
    }
}

/// Per-target adjustments used by the refinement pass (§3.3.2.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRule {
    /// Allowed source range `[lo, hi)` for this target frame.
    pub lo: usize,
    pub hi: usize,
    /// Multiplier on the repeat penalty (< 1 softens it).
    pub repeat_scale: f32,
    /// Jumps up to this many frames are free of the jump penalty.
    pub free_jump: f32,
    /// Cost per frame of a jump beyond `free_jump` (0 = none).
    pub jump_weight: f32,
}

/// One DP problem: `match_cost` is `T×S` (`C(T_i,S_j)`), `source_cost` is `S×S`
/// (`C(S_j,S_k)`, already weighted).
pub struct DpProblem<'a> {
    pub match_cost: &'a CostMatrix,
    pub source_cost: &'a CostMatrix,
    /// Target frame → source frame pins.
    pub locks: &'a [(usize, usize)],
    /// Optional per-target rules (length T).
    pub rules: Option<&'a [StepRule]>,
}

/// The chosen frame order.
#[derive(Debug, Clone, PartialEq)]
pub struct DpResult {
    /// Source frame per target frame.
    pub chosen: Vec<usize>,
    /// Total DP cost of the path (including penalties).
    pub total_cost: f64,
    /// Predecessor evaluations performed, as a fraction of the naive `(T−1)·S²`.
    pub work_fraction: f64,
}

/// The predecessor search of the chosen mode.
enum Solver {
    Exact(Exact),
    /// The pruned mode, with a beam for symmetric costs and `states > 0`.
    Pruned(Pruned, Option<Box<BeamRows>>),
}

impl Solver {
    fn new(sc: &CostMatrix, mode: DpMode) -> Self {
        match mode {
            DpMode::Exact => Solver::Exact(Exact::new(sc)),
            DpMode::Pruned { candidates, states } => {
                // A symmetric C(S_j, S_k) (the case for eq. 3.3) lets the pruned
                // mode read candidate rows contiguously instead of gathering one
                // value per (j, k).
                let symmetric = looks_symmetric(sc);
                let beam_states = if states > 0 && states < sc.cols && symmetric {
                    states
                } else {
                    0
                };
                let pruned = Pruned::new(sc, candidates, symmetric, beam_states == 0);
                let beam = (beam_states > 0)
                    .then(|| Box::new(BeamRows::new(sc, pruned.knn(), beam_states, candidates)));
                Solver::Pruned(pruned, beam)
            }
        }
    }
}

/// Solve the DP of Table 3.1.
pub fn solve(
    problem: &DpProblem<'_>,
    params: &DpParams,
    progress: &dyn Progress,
) -> Result<DpResult, SpritesError> {
    let lock_of = checks::check(problem, params)?;
    let (mc, sc) = (problem.match_cost, problem.source_cost);
    let (t, s) = (mc.rows, mc.cols);
    let (alpha, beta) = (params.repeat_weight, params.fluctuation_weight);
    let rows = Rows::new(problem, lock_of);
    let mut state = DpState::new(rows.owned(0), t);
    let diag: Vec<f32> = (0..s).map(|j| sc.get(j, j)).collect();
    let mut solver = Solver::new(sc, params.mode);
    let work = AtomicU64::new(0);
    for i in 1..t {
        if i % 16 == 0 {
            crate::checkpoint(progress)?;
            progress.report("matching", i as f64 / t as f64, "dynamic programming");
        }
        let cost_i = rows.cost(i);
        let step = rows.step(i);
        let repeat = alpha * step.repeat_scale;
        if let Solver::Pruned(_, Some(beam)) = &mut solver {
            if step.jump.is_none() {
                // A beam row: work proportional to the beam, not to S.
                let evals = beam.row(i, t, &rows, sc, &mut state, &cost_i, repeat, beta)?;
                work.fetch_add(evals, Ordering::Relaxed);
                state.advance();
                continue;
            }
            beam.invalidate();
        }
        state.directional(beta);
        if let Solver::Exact(exact) = &mut solver {
            exact.prepare(&state.prev_up, &state.prev_dn);
        }
        let (plo, phi) = state.finite_range(i)?;
        let input = RowInput {
            i,
            cost: &cost_i,
            repeat,
            diag: &diag,
            plo,
            phi,
            jump: step.jump,
        };
        match &mut solver {
            Solver::Exact(exact) => relax_row(&*exact, sc, &mut state, &input, &work),
            Solver::Pruned(pruned, _) => {
                pruned.prepare(
                    sc,
                    &state.prev,
                    &row::PrevView {
                        prev_up: &state.prev_up,
                        prev_dn: &state.prev_dn,
                        plo,
                        phi,
                        jump: step.jump,
                    },
                );
                relax_row(&*pruned, sc, &mut state, &input, &work);
            }
        }
        state.advance();
    }
    let (chosen, bv) = state.backtrack(t)?;
    progress.report("matching", 1.0, "dynamic programming done");
    let naive = ((t - 1) as f64 * s as f64 * s as f64).max(1.0);
    Ok(DpResult {
        chosen,
        total_cost: bv as f64,
        work_fraction: if t > 1 {
            work.load(Ordering::Relaxed) as f64 / naive
        } else {
            0.0
        },
    })
}

/// Evaluate the DP objective of a given path (same penalties, no rules).
pub fn path_cost(problem: &DpProblem<'_>, params: &DpParams, chosen: &[usize]) -> f64 {
    let mut total = 0.0f64;
    let mut run = 1u32;
    let mut dir = 0i8;
    for (i, &j) in chosen.iter().enumerate() {
        total += problem.match_cost.get(i, j) as f64;
        if i == 0 {
            continue;
        }
        let k = chosen[i - 1];
        total += problem.source_cost.get(j, k) as f64;
        if k == j {
            total += (params.repeat_weight * run as f32) as f64;
            run += 1;
        } else {
            let d = if k < j { 1 } else { -1 };
            if dir != 0 && d != dir {
                total += params.fluctuation_weight as f64;
            }
            dir = d;
            run = 1;
        }
    }
    total
}

/// Longest run of one source frame and the number of direction reversals.
pub fn freeze_and_fluctuations(chosen: &[usize]) -> (usize, usize) {
    let mut max_run = if chosen.is_empty() { 0 } else { 1 };
    let mut run = 1;
    let mut flips = 0;
    let mut dir = 0i64;
    for w in chosen.windows(2) {
        if w[0] == w[1] {
            run += 1;
            max_run = max_run.max(run);
        } else {
            run = 1;
            let d = if w[1] > w[0] { 1 } else { -1 };
            if dir != 0 && d != dir {
                flips += 1;
            }
            dir = d;
        }
    }
    (max_run, flips)
}

#[cfg(test)]
mod tests {
    use super::*;
    use vsynth_core::NoProgress;

    /// A 1-D "pose" world: source frame j has pose src[j], target pose tgt[i].
    fn problem(src: &[f32], tgt: &[f32]) -> (CostMatrix, CostMatrix) {
        let mc = CostMatrix {
            rows: tgt.len(),
            cols: src.len(),
            data: tgt
                .iter()
                .flat_map(|t| src.iter().map(move |s| (t - s).powi(2)))
                .collect(),
        };
        let sc = CostMatrix {
            rows: src.len(),
            cols: src.len(),
            data: src
                .iter()
                .flat_map(|a| src.iter().map(move |b| 0.1 * (a - b).powi(2)))
                .collect(),
        };
        (mc, sc)
    }

    /// Brute force over all paths for tiny sizes, same objective.
    fn brute(p: &DpProblem<'_>, params: &DpParams) -> f64 {
        let (t, s) = (p.match_cost.rows, p.match_cost.cols);
        let mut best = f64::INFINITY;
        let mut path = vec![0usize; t];
        loop {
            best = best.min(path_cost(p, params, &path));
            let mut d = 0;
            loop {
                if d == t {
                    return best;
                }
                path[d] += 1;
                if path[d] < s {
                    break;
                }
                path[d] = 0;
                d += 1;
            }
        }
    }

    /// The recursion of [`solve`] in exact mode, written out naively: every
    /// predecessor of every state, O(T·S²).
    #[allow(clippy::needless_range_loop)]
    fn naive_exact(mc: &CostMatrix, sc: &CostMatrix, params: &DpParams) -> (f64, Vec<usize>) {
        let (t, s) = (mc.rows, mc.cols);
        let mut prev: Vec<f32> = mc.row(0).to_vec();
        let mut run = vec![1u32; s];
        let mut dir = vec![0i8; s];
        let mut link = vec![vec![0usize; s]; t];
        for i in 1..t {
            let mut next = vec![0f32; s];
            let mut nrun = vec![0u32; s];
            let mut ndir = vec![0i8; s];
            for j in 0..s {
                let mut best = prev[j] + sc.get(j, j) + params.repeat_weight * run[j] as f32;
                let mut bk = j;
                for k in 0..s {
                    let p = match k.cmp(&j) {
                        std::cmp::Ordering::Equal => continue,
                        std::cmp::Ordering::Less if dir[k] < 0 => {
                            prev[k] + params.fluctuation_weight
                        }
                        std::cmp::Ordering::Greater if dir[k] > 0 => {
                            prev[k] + params.fluctuation_weight
                        }
                        _ => prev[k],
                    };
                    let v = p + sc.get(j, k);
                    if v < best {
                        best = v;
                        bk = k;
                    }
                }
                next[j] = best + mc.get(i, j);
                link[i][j] = bk;
                (nrun[j], ndir[j]) = if bk == j {
                    (run[j] + 1, dir[j])
                } else {
                    (1, if bk < j { 1 } else { -1 })
                };
            }
            (prev, run, dir) = (next, nrun, ndir);
        }
        backtrack(&prev, &link)
    }

    /// Total cost and path of a naive DP from its last row and links: the
    /// first cheapest end state, then the links back to row 0.
    fn backtrack(prev: &[f32], link: &[Vec<usize>]) -> (f64, Vec<usize>) {
        let mut j = 0;
        for (k, &v) in prev.iter().enumerate() {
            if v < prev[j] {
                j = k;
            }
        }
        let total = prev[j] as f64;
        let mut chosen = vec![j; link.len()];
        for i in (1..link.len()).rev() {
            j = link[i][j];
            chosen[i - 1] = j;
        }
        (total, chosen)
    }

    #[test]
    fn exact_block_search_matches_a_naive_dp_on_several_hundred_frames() {
        // Sizes with a partial last block; a symmetric pose cost and an
        // asymmetric pseudo-random one (bounds are per row, not per pair).
        let mut h = 0x1234_5678u32;
        let mut rnd = move || {
            h ^= h << 13;
            h ^= h >> 17;
            h ^= h << 5;
            (h >> 8) as f32 / (1u32 << 24) as f32
        };
        for (s, t) in [(300usize, 40usize), (133, 25)] {
            let src: Vec<f32> = (0..s)
                .map(|j| (j as f32 * 0.05).sin() * 4.0 + 0.3 * rnd())
                .collect();
            let tgt: Vec<f32> = (0..t).map(|i| (i as f32 * 0.13).cos() * 4.0).collect();
            let (mc, sym) = problem(&src, &tgt);
            let asym = CostMatrix {
                rows: s,
                cols: s,
                data: (0..s * s).map(|_| 2.0 * rnd()).collect(),
            };
            for sc in [&sym, &asym] {
                let p = DpProblem {
                    match_cost: &mc,
                    source_cost: sc,
                    locks: &[],
                    rules: None,
                };
                for params in [
                    DpParams::default(),
                    DpParams {
                        repeat_weight: 0.0,
                        fluctuation_weight: 0.0,
                        mode: DpMode::Exact,
                    },
                ] {
                    let r = solve(&p, &params, &NoProgress).unwrap();
                    let (total, chosen) = naive_exact(&mc, sc, &params);
                    assert!(
                        (r.total_cost - total).abs() <= 1e-4 * total.abs().max(1.0),
                        "S={s}: dp {} vs naive {total}",
                        r.total_cost
                    );
                    assert_eq!(r.chosen, chosen, "S={s}");
                    assert!(r.work_fraction < 1.0);
                }
            }
        }
    }

    #[test]
    fn dp_recovers_a_known_reordering_of_the_source() {
        // Source plays a ramp up then down; the target asks for a ramp at half speed.
        let src: Vec<f32> = (0..40)
            .map(|j| {
                if j < 20 {
                    j as f32
                } else {
                    (39 - j) as f32 + 0.5
                }
            })
            .collect();
        let tgt: Vec<f32> = (0..30).map(|i| i as f32 * 0.6).collect();
        let (mc, sc) = problem(&src, &tgt);
        let p = DpProblem {
            match_cost: &mc,
            source_cost: &sc,
            locks: &[],
            rules: None,
        };
        let r = solve(&p, &DpParams::default(), &NoProgress).unwrap();
        for (i, &j) in r.chosen.iter().enumerate() {
            assert!(
                (src[j] - tgt[i]).abs() <= 1.0,
                "target {i}: source {j} ({})",
                src[j]
            );
        }
        let (_, flips) = freeze_and_fluctuations(&r.chosen);
        assert!(flips <= 1, "{:?}", r.chosen);
        assert!((r.total_cost - path_cost(&p, &DpParams::default(), &r.chosen)).abs() < 1e-3);
    }

    #[test]
    fn exact_dp_matches_brute_force_without_penalties_and_its_own_path_cost_with_them() {
        let src = [0.0, 2.0, 1.0, 3.0, 1.5];
        let tgt = [0.5, 1.0, 1.0, 1.0, 2.5];
        let (mc, sc) = problem(&src, &tgt);
        let p = DpProblem {
            match_cost: &mc,
            source_cost: &sc,
            locks: &[],
            rules: None,
        };
        for params in [
            DpParams::default(),
            DpParams {
                repeat_weight: 0.4,
                fluctuation_weight: 0.3,
                mode: DpMode::Exact,
            },
            DpParams {
                repeat_weight: 0.0,
                fluctuation_weight: 0.0,
                mode: DpMode::Exact,
            },
        ] {
            let r = solve(&p, &params, &NoProgress).unwrap();
            let b = brute(&p, &params);
            // The DP keeps one (run, direction) state per source frame, so with
            // penalties it is exact for its own recursion, not over all paths.
            assert!(r.total_cost >= b - 1e-4);
            assert!((r.total_cost - path_cost(&p, &params, &r.chosen)).abs() < 1e-4);
            if params.repeat_weight == 0.0 && params.fluctuation_weight == 0.0 {
                assert!(
                    (r.total_cost - b).abs() < 1e-4,
                    "dp {} vs brute {b}",
                    r.total_cost
                );
            } else {
                assert!(
                    r.total_cost <= b * 1.2 + 1e-3,
                    "dp {} vs brute {b}",
                    r.total_cost
                );
            }
        }
    }

    #[test]
    fn pruned_mode_handles_asymmetric_transition_costs() {
        let src: Vec<f32> = (0..50).map(|j| (j as f32 * 0.25).sin() * 4.0).collect();
        let tgt: Vec<f32> = (0..30).map(|i| (i as f32 * 0.3).cos() * 4.0).collect();
        let (mc, mut sc) = problem(&src, &tgt);
        // Make C(S_j, S_k) asymmetric: moving backwards costs extra.
        for j in 0..50 {
            for k in 0..50 {
                if k > j {
                    sc.data[j * 50 + k] += 0.05;
                }
            }
        }
        let p = DpProblem {
            match_cost: &mc,
            source_cost: &sc,
            locks: &[],
            rules: None,
        };
        let e = solve(&p, &DpParams::default(), &NoProgress).unwrap();
        let pr = solve(
            &p,
            &DpParams {
                mode: DpMode::Pruned {
                    candidates: 10,
                    states: 0,
                },
                ..DpParams::default()
            },
            &NoProgress,
        )
        .unwrap();
        assert!((pr.total_cost - path_cost(&p, &DpParams::default(), &pr.chosen)).abs() < 1e-3);
        assert!(
            pr.total_cost <= e.total_cost * 1.1 + 1e-3,
            "{} vs {}",
            pr.total_cost,
            e.total_cost
        );
    }

    #[test]
    fn beam_pruning_stays_within_one_percent_of_the_exact_cost_with_far_less_work() {
        let src: Vec<f32> = (0..400)
            .map(|j| (j as f32 * 0.07).sin() * 4.0 + (j as f32 * 0.31).cos())
            .collect();
        let tgt: Vec<f32> = (0..120).map(|i| (i as f32 * 0.11).sin() * 4.5).collect();
        let (mc, sc) = problem(&src, &tgt);
        let p = DpProblem {
            match_cost: &mc,
            source_cost: &sc,
            locks: &[],
            rules: None,
        };
        let e = solve(&p, &DpParams::default(), &NoProgress).unwrap();
        let params = DpParams {
            mode: DpMode::Pruned {
                candidates: 30,
                states: 60,
            },
            ..DpParams::default()
        };
        let b = solve(&p, &params, &NoProgress).unwrap();
        // The beam's reported cost is the true cost of the path it returns.
        assert!((b.total_cost - path_cost(&p, &params, &b.chosen)).abs() < 1e-2);
        assert!(b.total_cost >= e.total_cost - 1e-3);
        assert!(
            b.total_cost <= e.total_cost * 1.01 + 1e-3,
            "{} vs {}",
            b.total_cost,
            e.total_cost
        );
        assert!(
            b.work_fraction < e.work_fraction / 4.0,
            "{} vs {}",
            b.work_fraction,
            e.work_fraction
        );
    }

    /// The beam rows of the pruned mode written out naively, row at a time:
    /// the K best `Prev` as candidates (by increasing k), the `states` best
    /// matches plus the candidates' successors as states, then per state the
    /// repetition, the candidates, `j±3` and the 4 most similar frames.
    #[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
    fn naive_beam(
        mc: &CostMatrix,
        sc: &CostMatrix,
        params: &DpParams,
        k_cand: usize,
        states: usize,
        rules: Option<&[StepRule]>,
        locks: &[(usize, usize)],
    ) -> (f64, Vec<usize>) {
        let (t, s) = (mc.rows, mc.cols);
        let (alpha, beta) = (params.repeat_weight, params.fluctuation_weight);
        let row_for = |i: usize| -> Vec<f32> {
            let mut row = mc.row(i).to_vec();
            if let Some(r) = rules {
                for (j, v) in row.iter_mut().enumerate() {
                    if j < r[i].lo || j >= r[i].hi {
                        *v = f32::INFINITY;
                    }
                }
            }
            if let Some(&(_, si)) = locks.iter().find(|l| l.0 == i) {
                for (j, v) in row.iter_mut().enumerate() {
                    if j != si {
                        *v = f32::INFINITY;
                    }
                }
            }
            row
        };
        let knn: Vec<Vec<usize>> = (0..s)
            .map(|j| {
                let mut o: Vec<usize> = (0..s).filter(|&k| k != j).collect();
                o.sort_by(|&a, &b| sc.get(j, a).total_cmp(&sc.get(j, b)).then(a.cmp(&b)));
                o.truncate(4);
                o
            })
            .collect();
        let mut prev = row_for(0);
        let mut run = vec![1u32; s];
        let mut dir = vec![0i8; s];
        let mut link = vec![vec![0usize; s]; t];
        for i in 1..t {
            let cost = row_for(i);
            let rep = rules.map_or(1.0, |r| r[i].repeat_scale);
            let mut cand: Vec<usize> = (0..s).filter(|&k| prev[k].is_finite()).collect();
            cand.sort_by(|&a, &b| prev[a].total_cmp(&prev[b]).then(a.cmp(&b)));
            cand.truncate(k_cand);
            cand.sort_unstable();
            let mut best_m: Vec<usize> = (0..s).filter(|&j| cost[j].is_finite()).collect();
            best_m.sort_by(|&a, &b| cost[a].total_cmp(&cost[b]).then(a.cmp(&b)));
            best_m.truncate(states);
            let mut active = vec![false; s];
            for &j in &best_m {
                active[j] = true;
            }
            for &k in &cand {
                for j in k..(k + 4).min(s) {
                    active[j] = true;
                }
            }
            let pu = |k: usize| prev[k] + if dir[k] < 0 { beta } else { 0.0 };
            let pd = |k: usize| prev[k] + if dir[k] > 0 { beta } else { 0.0 };
            let mut next = vec![f32::INFINITY; s];
            let mut nrun = vec![1u32; s];
            let mut ndir = vec![0i8; s];
            for j in 0..s {
                link[i][j] = j;
                if !active[j] || !cost[j].is_finite() {
                    continue;
                }
                let mut best = prev[j] + sc.get(j, j) + alpha * rep * run[j] as f32;
                let mut bk = j;
                let near = (j.saturating_sub(3)..(j + 4).min(s)).filter(|&k| k != j);
                let tries = cand
                    .iter()
                    .copied()
                    .filter(|&k| k != j)
                    .chain(near)
                    .chain(knn[j].iter().copied());
                for k in tries {
                    let p = if k < j { pu(k) } else { pd(k) };
                    let v = p + sc.get(j, k);
                    if v < best {
                        best = v;
                        bk = k;
                    }
                }
                next[j] = best + cost[j];
                link[i][j] = bk;
                (nrun[j], ndir[j]) = if bk == j {
                    (run[j].saturating_add(1), dir[j])
                } else {
                    (1, if bk < j { 1 } else { -1 })
                };
            }
            (prev, run, dir) = (next, nrun, ndir);
        }
        backtrack(&prev, &link)
    }

    #[test]
    fn beam_rows_match_a_naive_beam_with_partial_blocks_rules_and_locks() {
        for (s, t, k, states) in [
            (403usize, 60usize, 25usize, 40usize),
            (133, 30, 7, 20),
            (70, 20, 200, 9),
        ] {
            let src: Vec<f32> = (0..s)
                .map(|j| (j as f32 * 0.07).sin() * 4.0 + (j as f32 * 0.31).cos())
                .collect();
            let tgt: Vec<f32> = (0..t).map(|i| (i as f32 * 0.11).sin() * 4.5).collect();
            let (mc, sc) = problem(&src, &tgt);
            let rules: Vec<StepRule> = (0..t)
                .map(|i| StepRule {
                    lo: if i % 7 < 3 { 0 } else { s / 5 },
                    hi: if i % 5 == 0 { s } else { s - s / 4 },
                    repeat_scale: if i % 3 == 0 { 0.5 } else { 1.0 },
                    free_jump: 0.0,
                    jump_weight: 0.0,
                })
                .collect();
            let locks = [(t / 2, s / 3), (t / 2 + 1, s / 3 + 2)];
            let params = DpParams {
                mode: DpMode::Pruned {
                    candidates: k,
                    states,
                },
                ..DpParams::default()
            };
            for (rl, lk) in [(None, &[][..]), (Some(&rules[..]), &locks[..])] {
                let p = DpProblem {
                    match_cost: &mc,
                    source_cost: &sc,
                    locks: lk,
                    rules: rl,
                };
                let r = solve(&p, &params, &NoProgress).unwrap();
                let (total, chosen) = naive_beam(&mc, &sc, &params, k, states, rl, lk);
                assert_eq!(r.total_cost, total, "S={s} rules={}", rl.is_some());
                assert_eq!(r.chosen, chosen, "S={s} rules={}", rl.is_some());
            }
        }
    }

    #[test]
    fn penalties_remove_freezes_and_stutter() {
        // A target that holds still while the source offers near-identical frames.
        let src: Vec<f32> = (0..30).map(|j| (j % 10) as f32 * 0.05).collect();
        let tgt = vec![0.2f32; 25];
        let (mc, sc) = problem(&src, &tgt);
        let p = DpProblem {
            match_cost: &mc,
            source_cost: &sc,
            locks: &[],
            rules: None,
        };
        let none = solve(
            &p,
            &DpParams {
                repeat_weight: 0.0,
                fluctuation_weight: 0.0,
                mode: DpMode::Exact,
            },
            &NoProgress,
        )
        .unwrap();
        let with = solve(
            &p,
            &DpParams {
                repeat_weight: 0.5,
                fluctuation_weight: 0.5,
                mode: DpMode::Exact,
            },
            &NoProgress,
        )
        .unwrap();
        let (f0, _) = freeze_and_fluctuations(&none.chosen);
        let (f1, _) = freeze_and_fluctuations(&with.chosen);
        assert!(f0 >= 20, "{:?}", none.chosen);
        assert!(f1 <= 3, "{:?}", with.chosen);
    }

    #[test]
    fn locks_pin_target_frames_and_pruned_mode_stays_close() {
        let src: Vec<f32> = (0..60).map(|j| (j as f32 * 0.3).sin() * 5.0).collect();
        let tgt: Vec<f32> = (0..40).map(|i| (i as f32 * 0.2).sin() * 5.0).collect();
        let (mc, sc) = problem(&src, &tgt);
        let locks = [(10usize, 33usize), (11, 7)];
        let p = DpProblem {
            match_cost: &mc,
            source_cost: &sc,
            locks: &locks,
            rules: None,
        };
        let r = solve(&p, &DpParams::default(), &NoProgress).unwrap();
        assert_eq!((r.chosen[10], r.chosen[11]), (33, 7));
        let free = DpProblem { locks: &[], ..p };
        let e = solve(&free, &DpParams::default(), &NoProgress).unwrap();
        let pr = solve(
            &free,
            &DpParams {
                mode: DpMode::Pruned {
                    candidates: 8,
                    states: 0,
                },
                ..DpParams::default()
            },
            &NoProgress,
        )
        .unwrap();
        assert!(pr.total_cost >= e.total_cost - 1e-4);
        assert!(
            pr.total_cost <= e.total_cost * 1.05 + 1e-3,
            "{} vs {}",
            pr.total_cost,
            e.total_cost
        );
        assert!(solve(
            &DpProblem {
                locks: &[(99, 0)],
                ..free
            },
            &DpParams::default(),
            &NoProgress
        )
        .is_err());
    }
}
