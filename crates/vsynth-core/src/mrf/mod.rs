//! Markov random fields solved by min-sum loopy belief propagation (shared by
//! thesis §3.4.2, eqs. 3.4–3.8, pose fusion, and §4.3.3.2 / §4.3.5 background MRFs).
//!
//! An MRF here is a [`Graph`] — nodes with their own number of labels and an
//! undirected edge list ([`Graph::grid_2d`] builds 4-neighbour lattices,
//! [`Graph::grid_3d`] 6-neighbour (x, y, t) lattices) — plus [`Potentials`]
//! giving `unary(node, label)` and `pairwise(edge, label_a, label_b)`. The
//! energy `E(l) = Σ unary + Σ pairwise` ([`energy`]) is minimised by [`solve`]:
//!
//! - min-sum messages `m_a→b(l_b) = min_l_a [U_a(l_a) + P_e(l_a, l_b) + Σ_{c≠b} m_c→a(l_a)]`,
//!   normalised to min 0 each update, optionally damped ([`BpParams::damping`]);
//! - schedules ([`Schedule`]): synchronous flooding (parallel), coloured in-place
//!   sweeps (red-black on grids, parallel within a colour; the default), and the
//!   sequential priority schedule of Komodakis & Tziritas (most confident node first);
//! - stopping when the largest message change is below `tolerance`, or the decoded
//!   labels stay unchanged for `stable_iterations`, or after `max_iterations`;
//! - dynamic label pruning ([`PruneParams`], Komodakis & Tziritas 2006, thesis
//!   §4.3.3.4): labels whose belief exceeds the node's minimum by more than a
//!   threshold are dropped, keeping at least `min_labels`; conservative (once) or
//!   aggressive (every iteration, capped to `max_labels`).
//!
//! The result is the lowest-energy labelling decoded over all iterations, so the
//! returned energy never exceeds that of the unary-only labelling.
//!
//! ```
//! use vsynth_core::mrf::{solve, BpParams, Graph, TablePotentials};
//! // 3×1 chain, 2 labels, Potts smoothing: the middle node follows its neighbours.
//! let g = Graph::grid_2d(3, 1, |_, _| 2).unwrap();
//! let unary = vec![vec![0.0, 5.0], vec![1.0, 0.0], vec![0.0, 5.0]];
//! let pot = TablePotentials::with_fn(&g, unary, |_, a, b| if a == b { 0.0 } else { 2.0 }).unwrap();
//! let sol = solve(&g, &pot, &BpParams::default(), &vsynth_core::NoProgress).unwrap();
//! assert_eq!(sol.labels, vec![0, 0, 0]);
//! ```
//!
//! Two-label Potts problems (binary masks) have lean kernels of their own,
//! [`solve_binary_potts`] on a [`BinaryPotts`] problem: the result of
//! [`solve`] under the coloured schedule (up to rounding), for a fraction of
//! the cost.
//!
//! Message cost is `O(L_a · L_b)` per edge and direction with `pairwise` called
//! lazily, so callers with expensive pairwise costs should precompute them
//! (e.g. into [`TablePotentials::with_tables`]). Infinite costs mean "forbidden"
//! and are clamped to 1e9 internally; NaN costs are an error.

mod binary_potts;
mod error;
mod graph;
mod layout;
mod params;
mod potentials;
mod solve;
#[cfg(test)]
mod tests;

pub use binary_potts::{solve_binary_potts, BinaryPotts};
pub use error::MrfError;
pub use graph::Graph;
pub use params::{BpParams, BpSolution, PruneMode, PruneParams, Schedule};
pub use potentials::{energy, Potentials, TablePotentials};
pub use solve::solve;
