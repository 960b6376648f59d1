//! Two-label Potts MRFs (binary masks: the clean-up of the thesis §4.3.4
//! segmentation) solved by the coloured BP schedule of [`super::solve`] with
//! lean kernels: one message per directed edge stored as the difference
//! `m(1) − m(0)`, nodes coloured greedily in the order the caller numbers them,
//! a node re-sending only when one of its incoming messages changed, and the
//! energy evaluated only on iterations whose decoded labelling changed.
//!
//! [`solve_binary_potts`] returns exactly what [`super::solve`] returns on the
//! same problem as a [`super::Graph`] with two labels per node and Potts
//! potentials under [`Schedule::Coloured`] without damping or pruning: the
//! same labels, energy, iteration count and convergence flag (the messages
//! are normalised to min 0, so one of their two entries is 0 and the
//! difference holds both; every update does the same float operations in
//! the same order, and a node whose inputs did not change would send the
//! messages it sent before). It is sequential: callers solving many small
//! problems (one per frame) parallelise over the problems.

use super::params::{BpParams, BpSolution, Schedule};
use super::solve::{validate, BIG};
use super::MrfError;
use crate::progress::{checkpoint, Progress};

/// A two-label MRF with Potts pairwise costs:
/// `E(l) = Σ_n unary[n][l_n] + Σ_e weights[e]·[l_a ≠ l_b]` over `edges[e] = (a, b)`.
///
/// Costs may be `+∞` (forbidden) but neither NaN nor `−∞`. Nodes are
/// `0..unary.len()`; their numbering is the order of the greedy colouring
/// (row-major numbering on a pixel lattice gives the red-black checkerboard).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BinaryPotts {
    /// Per node, the cost of label 0 and of label 1.
    pub unary: Vec<[f32; 2]>,
    /// Undirected edges `(a, b)` between distinct nodes (duplicates add up).
    pub edges: Vec<(u32, u32)>,
    /// Per edge, the cost paid when its two nodes take different labels.
    pub weights: Vec<f32>,
}

impl BinaryPotts {
    /// Energy of `labels` (one label, 0 or 1, per node), summed as
    /// [`super::energy`] sums it (nodes, then edges, in index order).
    pub fn energy(&self, labels: &[usize]) -> Result<f64, MrfError> {
        if labels.len() != self.unary.len() {
            return Err(MrfError::LabelCount {
                expected: self.unary.len(),
                got: labels.len(),
            });
        }
        if let Some(node) = labels.iter().position(|&l| l > 1) {
            return Err(MrfError::InvalidLabel {
                node,
                expected: 2,
                got: labels[node],
            });
        }
        self.check()?;
        Ok(self.energy_of(|n| labels[n] as u8))
    }

    fn energy_of(&self, label: impl Fn(usize) -> u8) -> f64 {
        let mut e = 0.0f64;
        for (n, u) in self.unary.iter().enumerate() {
            e += u[usize::from(label(n))] as f64;
        }
        for (&(a, b), &w) in self.edges.iter().zip(&self.weights) {
            if label(a as usize) != label(b as usize) {
                e += w as f64;
            }
        }
        e
    }

    /// The problem is well formed: one weight per edge, edges between
    /// distinct existing nodes, no NaN or `−∞` cost.
    fn check(&self) -> Result<(), MrfError> {
        let n = self.unary.len();
        if self.weights.len() != self.edges.len() {
            return Err(MrfError::param(
                "weights",
                format!("{} weights (one per edge)", self.edges.len()),
                self.weights.len(),
            ));
        }
        for (e, &(a, b)) in self.edges.iter().enumerate() {
            let (a, b) = (a as usize, b as usize);
            if a >= n || b >= n || a == b {
                return Err(MrfError::InvalidEdge {
                    edge: e,
                    a,
                    b,
                    nodes: n,
                });
            }
        }
        let bad = |v: f32| v.is_nan() || v == f32::NEG_INFINITY;
        for (node, u) in self.unary.iter().enumerate() {
            if let Some(label) = u.iter().position(|&v| bad(v)) {
                return Err(MrfError::NanPotential {
                    what: format!("unary(node {node}, label {label}) = {}", u[label]),
                });
            }
        }
        if let Some(e) = self.weights.iter().position(|&v| bad(v)) {
            return Err(MrfError::NanPotential {
                what: format!("pairwise(edge {e}) = {}", self.weights[e]),
            });
        }
        Ok(())
    }
}

/// Minimise the energy of a [`BinaryPotts`] problem by min-sum loopy BP.
///
/// `params` as for [`super::solve`], restricted to what the two-label
/// kernels implement: [`Schedule::Coloured`], `damping` 0 and no pruning
/// (other settings are an [`MrfError::InvalidParam`]). The result equals
/// [`super::solve`]'s on the same problem (see the module docs). Checks for
/// cancellation and reports progress (stage `"mrf"`) once per iteration.
pub fn solve_binary_potts(
    problem: &BinaryPotts,
    params: &BpParams,
    progress: &dyn Progress,
) -> Result<BpSolution, MrfError> {
    validate(params)?;
    if params.schedule != Schedule::Coloured {
        return Err(MrfError::param(
            "schedule",
            "coloured (the two-label Potts kernels)",
            format!("{:?}", params.schedule),
        ));
    }
    if params.damping != 0.0 {
        return Err(MrfError::param(
            "damping",
            "0 (the two-label Potts kernels)",
            params.damping,
        ));
    }
    if params.pruning.is_some() {
        return Err(MrfError::param(
            "pruning",
            "none (the two-label Potts kernels)",
            "some",
        ));
    }
    problem.check()?;
    let mut bp = Kernel::new(problem);
    let mut labels: Vec<u8> = (0..bp.n).map(|a| bp.decode(a)).collect();
    let mut best_energy = problem.energy_of(|a| labels[a]);
    let mut best_labels = labels.clone();
    let mut stable = 0usize;
    let mut converged = false;
    let mut iterations = 0usize;
    for it in 0..params.max_iterations {
        checkpoint(progress).map_err(|_| MrfError::Canceled)?;
        let change = bp.sweep();
        iterations = it + 1;
        let mut relabelled = false;
        for &a in &bp.touched {
            let a = a as usize;
            bp.moved[a] = false;
            let l = bp.decode(a);
            if l != labels[a] {
                labels[a] = l;
                relabelled = true;
            }
        }
        bp.touched.clear();
        if relabelled {
            let e = problem.energy_of(|a| labels[a]);
            if e < best_energy {
                best_energy = e;
                best_labels.clone_from(&labels);
            }
        }
        stable = if relabelled { 0 } else { stable + 1 };
        progress.report(
            "mrf",
            iterations as f64 / params.max_iterations as f64,
            &format!("BP iteration {iterations}, energy {best_energy:.3}"),
        );
        if change < params.tolerance
            || (params.stable_iterations > 0 && stable >= params.stable_iterations)
        {
            converged = true;
            break;
        }
    }
    Ok(BpSolution {
        labels: best_labels.into_iter().map(usize::from).collect(),
        energy: best_energy,
        iterations,
        converged,
        active_labels: vec![2; problem.unary.len()],
    })
}

/// The message state: adjacency in the order [`super::Graph::new`] builds it
/// (so beliefs add the messages in the same order), one `m(1) − m(0)` per
/// adjacency slot holding the message the slot's neighbour sends its node.
struct Kernel {
    n: usize,
    /// Unary costs clamped to [`BIG`] (what messages and decoding use).
    unary: Vec<[f32; 2]>,
    /// `slots[start[a]..start[a + 1]]` are node `a`'s adjacency slots.
    start: Vec<u32>,
    /// Per slot: the neighbour.
    nbr: Vec<u32>,
    /// Per slot: the neighbour's slot for the same edge (where this node's message to it lives).
    rev: Vec<u32>,
    /// Per slot: the Potts weight clamped to [`BIG`].
    weight: Vec<f32>,
    /// Per slot: the incoming message as `m(1) − m(0)`.
    msg: Vec<f32>,
    /// Nodes colour by colour; `order[colour_start[c]..colour_start[c + 1]]` is colour `c`.
    order: Vec<u32>,
    colour_start: Vec<u32>,
    /// Per node: an incoming message changed since the node last sent.
    dirty: Vec<bool>,
    /// Per node: an incoming message changed during this iteration (listed in `touched`).
    moved: Vec<bool>,
    touched: Vec<u32>,
}

impl Kernel {
    fn new(p: &BinaryPotts) -> Self {
        let n = p.unary.len();
        let mut start = vec![0u32; n + 1];
        for &(a, b) in &p.edges {
            start[a as usize + 1] += 1;
            start[b as usize + 1] += 1;
        }
        for a in 0..n {
            start[a + 1] += start[a];
        }
        let slots = 2 * p.edges.len();
        let mut fill: Vec<u32> = start[..n].to_vec();
        let (mut nbr, mut rev, mut weight) =
            (vec![0u32; slots], vec![0u32; slots], vec![0f32; slots]);
        for (&(a, b), &w) in p.edges.iter().zip(&p.weights) {
            let (sa, sb) = (fill[a as usize], fill[b as usize]);
            fill[a as usize] += 1;
            fill[b as usize] += 1;
            let (sa, sb) = (sa as usize, sb as usize);
            nbr[sa] = b;
            nbr[sb] = a;
            rev[sa] = sb as u32;
            rev[sb] = sa as u32;
            weight[sa] = w.min(BIG);
            weight[sb] = w.min(BIG);
        }
        // Greedy colouring in node order, as `Graph::greedy_colouring`.
        let mut colour = vec![u32::MAX; n];
        let mut used: Vec<bool> = Vec::new();
        let mut colours = 0usize;
        for a in 0..n {
            used.clear();
            for &b in &nbr[start[a] as usize..start[a + 1] as usize] {
                let c = colour[b as usize];
                if c != u32::MAX {
                    let c = c as usize;
                    if used.len() <= c {
                        used.resize(c + 1, false);
                    }
                    used[c] = true;
                }
            }
            let c = used.iter().position(|&u| !u).unwrap_or(used.len());
            colour[a] = c as u32;
            colours = colours.max(c + 1);
        }
        let mut colour_start = vec![0u32; colours + 1];
        for &c in &colour {
            colour_start[c as usize + 1] += 1;
        }
        for c in 0..colours {
            colour_start[c + 1] += colour_start[c];
        }
        let mut at: Vec<u32> = colour_start[..colours].to_vec();
        let mut order = vec![0u32; n];
        for (a, &c) in colour.iter().enumerate() {
            order[at[c as usize] as usize] = a as u32;
            at[c as usize] += 1;
        }
        Self {
            n,
            unary: p
                .unary
                .iter()
                .map(|u| [u[0].min(BIG), u[1].min(BIG)])
                .collect(),
            start,
            nbr,
            rev,
            weight,
            msg: vec![0.0; slots],
            order,
            colour_start,
            dirty: vec![true; n],
            moved: vec![false; n],
            touched: Vec::new(),
        }
    }

    /// Belief `(h(0), h(1))` of node `a`: unary plus incoming messages.
    #[inline]
    fn belief(&self, a: usize) -> (f32, f32) {
        let (mut h0, mut h1) = (self.unary[a][0], self.unary[a][1]);
        for &d in &self.msg[self.start[a] as usize..self.start[a + 1] as usize] {
            h0 += (-d).max(0.0);
            h1 += d.max(0.0);
        }
        (h0, h1)
    }

    /// Label of the minimum belief (0 on ties).
    fn decode(&self, a: usize) -> u8 {
        let (h0, h1) = self.belief(a);
        u8::from(h1 < h0)
    }

    /// One coloured sweep; returns the largest change of a message entry.
    fn sweep(&mut self) -> f32 {
        let mut change = 0f32;
        for c in 0..self.colour_start.len() - 1 {
            let (s, e) = (
                self.colour_start[c] as usize,
                self.colour_start[c + 1] as usize,
            );
            for i in s..e {
                let a = self.order[i] as usize;
                if self.dirty[a] {
                    self.dirty[a] = false;
                    change = change.max(self.send(a));
                }
            }
        }
        change
    }

    /// Recompute the messages node `a` sends (the two-label `send` of
    /// [`super::solve`] on Potts costs), marking receivers whose message changed.
    fn send(&mut self, a: usize) -> f32 {
        let (h0, h1) = self.belief(a);
        let mut change = 0f32;
        for slot in self.start[a] as usize..self.start[a + 1] as usize {
            let back = self.msg[slot];
            let e0 = (h0 - (-back).max(0.0)).min(BIG);
            let e1 = (h1 - back.max(0.0)).min(BIG);
            let w = self.weight[slot];
            let m0 = e0.min(e1 + w);
            let m1 = (e0 + w).min(e1);
            let mmin = m0.min(m1);
            let norm = if mmin.is_finite() { mmin } else { 0.0 };
            let (n0, n1) = ((m0 - norm).min(BIG), (m1 - norm).min(BIG));
            let out = self.rev[slot] as usize;
            let old = self.msg[out];
            change = change
                .max((n0 - (-old).max(0.0)).abs())
                .max((n1 - old.max(0.0)).abs());
            let d = n1 - n0;
            if d != old {
                self.msg[out] = d;
                let b = self.nbr[slot] as usize;
                self.dirty[b] = true;
                if !self.moved[b] {
                    self.moved[b] = true;
                    self.touched.push(b as u32);
                }
            }
        }
        change
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mrf::{solve, Graph, TablePotentials};
    use crate::rng::SplitMix64;
    use crate::NoProgress;

    fn random_problem(rng: &mut SplitMix64, n: usize, edges: Vec<(u32, u32)>) -> BinaryPotts {
        let mut u = || (4.0 * rng.unit()) as f32;
        let unary = (0..n).map(|_| [u(), u()]).collect();
        let weights = edges.iter().map(|_| (2.0 * rng.unit()) as f32).collect();
        BinaryPotts {
            unary,
            edges,
            weights,
        }
    }

    fn general(p: &BinaryPotts, params: &BpParams) -> BpSolution {
        let edges: Vec<(usize, usize)> = p
            .edges
            .iter()
            .map(|&(a, b)| (a as usize, b as usize))
            .collect();
        let g = Graph::new(vec![2; p.unary.len()], edges).unwrap();
        let unary = p.unary.iter().map(|u| u.to_vec()).collect();
        let w = p.weights.clone();
        let pot =
            TablePotentials::with_fn(&g, unary, move |e, a, b| if a == b { 0.0 } else { w[e] })
                .unwrap();
        solve(&g, &pot, params, &NoProgress).unwrap()
    }

    /// A random tree on `n` nodes (each node joins an earlier one).
    fn tree(rng: &mut SplitMix64, n: usize) -> Vec<(u32, u32)> {
        (1..n)
            .map(|b| ((rng.unit() * b as f64) as u32, b as u32))
            .collect()
    }

    /// A `w × h` lattice with random holes, numbered row-major.
    fn holey_grid(rng: &mut SplitMix64, w: usize, h: usize) -> (usize, Vec<(u32, u32)>) {
        let keep: Vec<bool> = (0..w * h).map(|_| rng.unit() < 0.8).collect();
        let mut id = vec![u32::MAX; w * h];
        let mut n = 0u32;
        for (j, &k) in keep.iter().enumerate() {
            if k {
                id[j] = n;
                n += 1;
            }
        }
        let mut edges = Vec::new();
        for j in 0..w * h {
            if !keep[j] {
                continue;
            }
            if j % w + 1 < w && keep[j + 1] {
                edges.push((id[j], id[j + 1]));
            }
            if j + w < w * h && keep[j + w] {
                edges.push((id[j], id[j + w]));
            }
        }
        (n as usize, edges)
    }

    #[test]
    fn the_potts_kernels_find_the_global_minimum_on_trees_as_the_general_solver_does() {
        let mut rng = SplitMix64::new(7);
        let params = BpParams {
            max_iterations: 40,
            tolerance: 0.0,
            stable_iterations: 0,
            ..BpParams::default()
        };
        for case in 0..20 {
            let n = 2 + case % 9;
            let edges = tree(&mut rng, n);
            let p = random_problem(&mut rng, n, edges);
            let fast = solve_binary_potts(&p, &params, &NoProgress).unwrap();
            assert_eq!(fast, general(&p, &params), "case {case}");
            // Brute force over the 2^n labellings.
            let best = (0..1usize << n)
                .map(|bits| {
                    let l: Vec<usize> = (0..n).map(|i| (bits >> i) & 1).collect();
                    p.energy(&l).unwrap()
                })
                .fold(f64::INFINITY, f64::min);
            assert!(
                (fast.energy - best).abs() < 1e-5,
                "case {case}: {} vs {best}",
                fast.energy
            );
        }
    }

    #[test]
    fn the_potts_kernels_give_the_general_solvers_labels_energy_and_iterations_on_loopy_graphs() {
        let mut rng = SplitMix64::new(2026);
        let mut compared = 0;
        for case in 0..24 {
            let (n, mut edges) = if case % 2 == 0 {
                holey_grid(&mut rng, 9 + case, 7 + case / 2)
            } else {
                let n = 40 + case;
                let mut e = Vec::new();
                for _ in 0..3 * n {
                    let a = (rng.unit() * n as f64) as u32;
                    let b = (rng.unit() * n as f64) as u32;
                    if a != b {
                        e.push((a, b));
                    }
                }
                (n, e)
            };
            if case % 5 == 0 && !edges.is_empty() {
                edges.push(edges[0]); // a duplicated edge
            }
            let mut p = random_problem(&mut rng, n, edges);
            if case % 3 == 0 {
                p.unary[case % n][1] = f32::INFINITY;
                if let Some(w) = p.weights.first_mut() {
                    *w = f32::INFINITY;
                }
            }
            let params = BpParams {
                max_iterations: 3 + case,
                stable_iterations: case % 5,
                tolerance: if case % 4 == 0 { 0.0 } else { 1e-4 },
                ..BpParams::default()
            };
            let fast = solve_binary_potts(&p, &params, &NoProgress).unwrap();
            let slow = general(&p, &params);
            assert_eq!(fast, slow, "case {case}");
            assert_eq!(fast.energy.to_bits(), slow.energy.to_bits(), "case {case}");
            // Never above the labelling of the unaries alone.
            let alone: Vec<usize> = p.unary.iter().map(|u| usize::from(u[1] < u[0])).collect();
            assert!(fast.energy <= p.energy(&alone).unwrap(), "case {case}");
            compared += 1;
        }
        assert_eq!(compared, 24);
    }

    #[test]
    fn bad_problems_and_settings_the_kernels_do_not_implement_are_errors() {
        let ok = BinaryPotts {
            unary: vec![[0.0, 1.0]; 3],
            edges: vec![(0, 1), (1, 2)],
            weights: vec![1.0, 1.0],
        };
        let p = BpParams::default();
        assert!(solve_binary_potts(&ok, &p, &NoProgress).is_ok());
        let bad_edge = BinaryPotts {
            edges: vec![(0, 1), (2, 2)],
            ..ok.clone()
        };
        assert!(matches!(
            solve_binary_potts(&bad_edge, &p, &NoProgress),
            Err(MrfError::InvalidEdge { edge: 1, .. })
        ));
        let nan = BinaryPotts {
            weights: vec![1.0, f32::NAN],
            ..ok.clone()
        };
        assert!(matches!(
            solve_binary_potts(&nan, &p, &NoProgress),
            Err(MrfError::NanPotential { .. })
        ));
        let short = BinaryPotts {
            weights: vec![1.0],
            ..ok.clone()
        };
        assert!(matches!(
            solve_binary_potts(&short, &p, &NoProgress),
            Err(MrfError::InvalidParam {
                field: "weights",
                ..
            })
        ));
        for (params, field) in [
            (BpParams { damping: 0.5, ..p }, "damping"),
            (
                BpParams {
                    schedule: Schedule::Flooding,
                    ..p
                },
                "schedule",
            ),
            (
                BpParams {
                    pruning: Some(Default::default()),
                    ..p
                },
                "pruning",
            ),
            (
                BpParams {
                    max_iterations: 0,
                    ..p
                },
                "max_iterations",
            ),
        ] {
            assert!(
                matches!(solve_binary_potts(&ok, &params, &NoProgress), Err(MrfError::InvalidParam { field: f, .. }) if f == field),
                "{field}"
            );
        }
        assert!(matches!(
            ok.energy(&[0, 2, 0]),
            Err(MrfError::InvalidLabel { node: 1, .. })
        ));
        assert_eq!(ok.energy(&[0, 1, 1]).unwrap(), 0.0 + 1.0 + 1.0 + 1.0);
    }
}
