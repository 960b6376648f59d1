//! Two-label Potts MRFs (binary masks: the clean-up of the thesis §4.3.4
//! segmentation) solved by the coloured min-sum BP of [`super::solve`] with
//! lean kernels:
//!
//! - one message per directed edge, stored as the difference `m(1) − m(0)`
//!   (a message normalised to min 0 has one entry 0, so the difference holds
//!   both); a node's belief difference is its unary's plus its incoming
//!   messages', and the message it sends over an edge of weight `w ≥ 0` is
//!   that difference without the receiver's message, clamped to `±w`;
//! - nodes coloured greedily in the order the caller numbers them (row-major
//!   pixels give the red-black checkerboard), colour after colour in place;
//! - a node sends again only when one of its incoming messages changed (it
//!   would send the same messages), and only nodes whose incoming messages
//!   changed are decoded again;
//! - the energy of a new labelling is summed in full only when an estimate
//!   updated by the relabelled nodes is too close to the best one's to
//!   decide which is lower.
//!
//! The stopping tests and the result are those of [`super::solve`] (the
//! lowest-energy labelling decoded over all iterations, stopping on
//! `tolerance`, `stable_iterations` or `max_iterations`); the messages are
//! the same up to rounding, so on trees both find the global minimum and on
//! loopy graphs the energies agree or this one is lower (the tests compare
//! them on random graphs). It is sequential: callers solving many small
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
            // Adding 0.0 for an uncut edge leaves the sum as it is.
            let cut = label(a as usize) != label(b as usize);
            e += if cut { w as f64 } else { 0.0 };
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
/// (other settings are an [`MrfError::InvalidParam`]). The result is that
/// of [`super::solve`] on the same problem up to rounding (see the module
/// docs). Checks for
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
    let mut best_labels = labels.clone();
    // Energies are compared as `solve` compares them (summed in the order of
    // `energy`), but summed in full only when needed: an estimate updated by
    // the relabelled nodes' terms is off by far less than `margin` (the
    // rounding of sums of at most n + e + (relabelled terms) terms, each at
    // most `scale`), so an estimate beyond the best one's by more than
    // `margin` decides alone; closer ones are summed in full. Without finite
    // costs, always in full.
    let scale = problem
        .unary
        .iter()
        .map(|u| u[0].abs().max(u[1].abs()) as f64)
        .chain(problem.weights.iter().map(|w| w.abs() as f64))
        .sum::<f64>();
    let estimable = scale.is_finite() && scale < BIG as f64;
    let margin = 1e-9 * (scale + 1.0);
    let first = problem.energy_of(|a| labels[a]);
    let (mut estimate, mut best_estimate) = (first, first);
    let mut best_exact = Some(first);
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
            bp.flags[a] &= !MOVED;
            let l = bp.decode(a);
            if l != labels[a] {
                if estimable {
                    estimate += bp.relabel_delta(problem, &labels, a, l);
                }
                labels[a] = l;
                relabelled = true;
            }
        }
        bp.touched.clear();
        if relabelled {
            let better = if estimable && estimate > best_estimate + margin {
                false
            } else if estimable && estimate < best_estimate - margin {
                true
            } else {
                let e = problem.energy_of(|a| labels[a]);
                estimate = e;
                let best = *best_exact.get_or_insert_with(|| problem.energy_of(|a| best_labels[a]));
                e < best
            };
            if better {
                best_estimate = estimate;
                best_exact = None;
                best_labels.clone_from(&labels);
            }
        }
        stable = if relabelled { 0 } else { stable + 1 };
        progress.report(
            "mrf",
            iterations as f64 / params.max_iterations as f64,
            &format!("BP iteration {iterations}, energy {best_estimate:.3}"),
        );
        if change < params.tolerance
            || (params.stable_iterations > 0 && stable >= params.stable_iterations)
        {
            converged = true;
            break;
        }
    }
    let best_energy = best_exact.unwrap_or_else(|| problem.energy_of(|a| best_labels[a]));
    Ok(BpSolution {
        labels: best_labels.into_iter().map(usize::from).collect(),
        energy: best_energy,
        iterations,
        converged,
        active_labels: vec![2; problem.unary.len()],
    })
}

/// Flag of a node queued to send (an incoming message changed since it last sent).
const QUEUED: u8 = 1;
/// Flag of a node whose incoming messages changed in this iteration (listed in `touched`).
const MOVED: u8 = 2;

/// One adjacency slot of a node: the neighbour, the neighbour's slot for
/// the same edge (where this node's message to it lives) and the Potts
/// weight clamped to [`BIG`].
#[derive(Clone, Copy, Default)]
struct Slot {
    nbr: u32,
    rev: u32,
    weight: f32,
}

/// The message state: adjacency in the order [`super::Graph::new`] builds it
/// (so beliefs add the messages in the same order), one `m(1) − m(0)` per
/// adjacency slot holding the message the slot's neighbour sends its node,
/// and per colour the nodes queued to send.
struct Kernel {
    n: usize,
    /// Per node: `U(1) − U(0)` of the unary costs clamped to [`BIG`].
    unary: Vec<f32>,
    /// `slots[start[a]..start[a + 1]]` are node `a`'s adjacency slots.
    start: Vec<u32>,
    slots: Vec<Slot>,
    /// Per slot: the incoming message as `m(1) − m(0)`.
    msg: Vec<f32>,
    /// Per node: its colour (greedy, in node order, as `Graph::greedy_colouring`).
    colour: Vec<u32>,
    /// Per colour: the nodes queued to send (their order within a colour
    /// does not matter: nodes of one colour share no edge).
    queue: Vec<Vec<u32>>,
    /// Per node: [`QUEUED`] and [`MOVED`].
    flags: Vec<u8>,
    touched: Vec<u32>,
    /// Every weight is >= 0 (the usual Potts case, with a shorter message update).
    nonneg: bool,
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
        let mut fill: Vec<u32> = start[..n].to_vec();
        let mut slots = vec![Slot::default(); 2 * p.edges.len()];
        for (&(a, b), &w) in p.edges.iter().zip(&p.weights) {
            let (sa, sb) = (fill[a as usize], fill[b as usize]);
            fill[a as usize] += 1;
            fill[b as usize] += 1;
            let weight = w.min(BIG);
            slots[sa as usize] = Slot {
                nbr: b,
                rev: sb,
                weight,
            };
            slots[sb as usize] = Slot {
                nbr: a,
                rev: sa,
                weight,
            };
        }
        // Greedy colouring in node order (the smallest colour no coloured
        // neighbour has), as `Graph::greedy_colouring`.
        let mut colour = vec![u32::MAX; n];
        let mut queue: Vec<Vec<u32>> = Vec::new();
        let mut used: Vec<bool> = Vec::new();
        for a in 0..n {
            let mut small = 0u64;
            used.clear();
            for s in &slots[start[a] as usize..start[a + 1] as usize] {
                let c = colour[s.nbr as usize];
                if c < 64 {
                    small |= 1 << c;
                } else if c != u32::MAX {
                    let c = c as usize;
                    if used.len() <= c {
                        used.resize(c + 1, false);
                    }
                    used[c] = true;
                }
            }
            let c = if small != u64::MAX {
                small.trailing_ones() as usize
            } else {
                (64..)
                    .find(|&c| !used.get(c).copied().unwrap_or(false))
                    .unwrap_or(64)
            };
            colour[a] = c as u32;
            if queue.len() <= c {
                queue.resize_with(c + 1, Vec::new);
            }
            queue[c].push(a as u32);
        }
        Self {
            n,
            unary: p
                .unary
                .iter()
                .map(|u| u[1].min(BIG) - u[0].min(BIG))
                .collect(),
            start,
            slots,
            msg: vec![0.0; 2 * p.edges.len()],
            colour,
            queue,
            flags: vec![QUEUED; n],
            touched: Vec::new(),
            nonneg: p.weights.iter().all(|&w| w >= 0.0),
        }
    }

    /// Belief difference `h(1) − h(0)`: the unary's plus the incoming messages'.
    #[inline]
    fn belief(unary: f32, msgs: &[f32]) -> f32 {
        msgs.iter().fold(unary, |h, &d| h + d)
    }

    /// Label of the minimum belief of node `a` (0 on ties).
    fn decode(&self, a: usize) -> u8 {
        let msgs = &self.msg[self.start[a] as usize..self.start[a + 1] as usize];
        u8::from(Self::belief(self.unary[a], msgs) < 0.0)
    }

    /// Change of the energy (raw costs) when node `a` goes from `labels[a]` to `l`.
    fn relabel_delta(&self, p: &BinaryPotts, labels: &[u8], a: usize, l: u8) -> f64 {
        let was = labels[a];
        let u = p.unary[a];
        let mut d = u[usize::from(l)] as f64 - u[usize::from(was)] as f64;
        let range = self.start[a] as usize..self.start[a + 1] as usize;
        for s in &self.slots[range] {
            let other = labels[s.nbr as usize];
            let cut = |x: u8| if x != other { s.weight as f64 } else { 0.0 };
            d += cut(l) - cut(was);
        }
        d
    }

    /// One coloured sweep over the queued nodes; returns the largest change
    /// of a message entry (the nodes not queued would send what they sent).
    fn sweep(&mut self) -> f32 {
        let mut change = 0f32;
        for c in 0..self.queue.len() {
            let nodes = std::mem::take(&mut self.queue[c]);
            for &a in &nodes {
                self.flags[a as usize] &= !QUEUED;
                let c = if self.nonneg {
                    self.send::<true>(a as usize)
                } else {
                    self.send::<false>(a as usize)
                };
                change = max(change, c);
            }
            // Keep the allocation: nodes of this colour queued from now on go to it.
            let mut nodes = nodes;
            nodes.clear();
            nodes.append(&mut self.queue[c]);
            self.queue[c] = nodes;
        }
        change
    }

    /// Recompute the messages node `a` sends (the two-label `send` of
    /// [`super::solve`] on Potts costs), queueing the receivers whose
    /// message changed.
    fn send<const NONNEG: bool>(&mut self, a: usize) -> f32 {
        let (s0, s1) = (self.start[a] as usize, self.start[a + 1] as usize);
        let Kernel {
            unary,
            slots,
            msg,
            colour,
            queue,
            flags,
            touched,
            ..
        } = self;
        let h = Self::belief(unary[a], &msg[s0..s1]);
        let mut change = 0f32;
        for (
            k,
            &Slot {
                nbr,
                rev,
                weight: w,
            },
        ) in (s0..s1).zip(&slots[s0..s1])
        {
            // The cavity difference (without what the neighbour said) and the
            // min-sum message `min_l0 [cavity(l0) + w·[l0 ≠ l1]]`, as m(1) − m(0):
            // the cavity difference clamped to ±w when w >= 0.
            let x = h - msg[k];
            let d = if NONNEG {
                max(-w, min(x, w))
            } else {
                min(w, x) - min(0.0, x + w)
            };
            let old = &mut msg[rev as usize];
            // The largest change of a message entry (m(0), m(1)) normalised to min 0.
            change = max(
                change,
                max((pos(-d) - pos(-*old)).abs(), (pos(d) - pos(*old)).abs()),
            );
            if d != *old {
                *old = d;
                let b = nbr as usize;
                let f = flags[b];
                if f & QUEUED == 0 {
                    queue[colour[b] as usize].push(nbr);
                }
                if f & MOVED == 0 {
                    touched.push(nbr);
                }
                flags[b] = f | QUEUED | MOVED;
            }
        }
        change
    }
}

/// `min` of two costs that are never NaN (one compare and select; equal to
/// `f32::min` up to the sign of a zero, which no sum or comparison sees).
#[inline(always)]
fn min(a: f32, b: f32) -> f32 {
    if b < a {
        b
    } else {
        a
    }
}

/// `max` of two values that are never NaN (see [`min`]).
#[inline(always)]
fn max(a: f32, b: f32) -> f32 {
    if b > a {
        b
    } else {
        a
    }
}

/// The entry of a message difference that is not 0: `m(1) = pos(d)`, `m(0) = pos(−d)`.
#[inline(always)]
fn pos(d: f32) -> f32 {
    max(d, 0.0)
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
    fn the_potts_kernels_reach_the_general_solvers_energy_or_lower_on_loopy_graphs() {
        let mut rng = SplitMix64::new(2026);
        let (mut compared, mut same) = (0, 0);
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
            if case % 7 == 3 {
                // Some negative (attractive-to-differ) weights.
                for w in p.weights.iter_mut().step_by(3) {
                    *w -= 1.5;
                }
            }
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
            // The same messages up to rounding: equal or lower energy.
            assert!(
                fast.energy <= slow.energy + 1e-9 * (1.0 + slow.energy.abs()),
                "case {case}: {} vs {}",
                fast.energy,
                slow.energy
            );
            assert_eq!(fast.energy, p.energy(&fast.labels).unwrap());
            same += usize::from(fast.labels == slow.labels);
            // Never above the labelling of the unaries alone.
            let alone: Vec<usize> = p.unary.iter().map(|u| usize::from(u[1] < u[0])).collect();
            assert!(fast.energy <= p.energy(&alone).unwrap(), "case {case}");
            compared += 1;
        }
        assert_eq!(compared, 24);
        assert!(
            same >= 12,
            "{same} of 24 labellings equal to the general solver's"
        );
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
