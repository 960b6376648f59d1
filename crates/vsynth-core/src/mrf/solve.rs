//! Min-sum loopy belief propagation (the solver of thesis §3.4.2 and §4.3.3.2,
//! with the label pruning and priority scheduling of §4.3.3.4 after Komodakis &
//! Tziritas): normalised messages, optional damping, flooding / coloured
//! (red-black) / priority schedules, convergence tests and dynamic label pruning.

use super::layout::Layout;
use super::params::{BpParams, BpSolution, PruneMode, PruneParams, Schedule};
use super::potentials::energy_unchecked;
use super::{Graph, MrfError, Potentials};
use crate::progress::{checkpoint, Progress};
use rayon::prelude::*;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Costs are clamped to this so that "forbidden" (infinite) costs never produce
/// `inf - inf = NaN` inside messages.
pub(crate) const BIG: f32 = 1e9;

/// Nodes per parallel work item (small enough to balance, large enough to amortise).
const CHUNK: usize = 64;

/// Minimise the MRF energy of `potentials` on `graph` by min-sum loopy BP.
///
/// Exact on trees (chains, stars) once messages have crossed the tree; on loopy
/// graphs a strong local minimum. Returns the lowest-energy labelling decoded
/// over all iterations. Reports progress as stage `"mrf"` and checks for
/// cancellation once per iteration (and per colour).
pub fn solve<P: Potentials + ?Sized>(
    graph: &Graph,
    potentials: &P,
    params: &BpParams,
    progress: &dyn Progress,
) -> Result<BpSolution, MrfError> {
    let binary = params.pruning.is_none()
        && !matches!(params.schedule, Schedule::Priority { .. })
        && graph.label_counts().iter().all(|&l| l == 2);
    solve_with(graph, potentials, params, progress, binary)
}

/// [`solve`], with the two-label kernels ([`Binary`]) when `binary` (every
/// node has two labels, no pruning, a parallel schedule) or the general ones;
/// both give the same result (the tests compare them).
pub(crate) fn solve_with<P: Potentials + ?Sized>(
    graph: &Graph,
    potentials: &P,
    params: &BpParams,
    progress: &dyn Progress,
    binary: bool,
) -> Result<BpSolution, MrfError> {
    validate(params)?;
    let n = graph.node_count();
    // Unary table, evaluated once (in parallel: unaries are often patch costs).
    let mut uoff = Vec::with_capacity(n + 1);
    uoff.push(0usize);
    for a in 0..n {
        uoff.push(uoff[a] + graph.num_labels(a));
    }
    let unary: Vec<f32> = (0..n)
        .into_par_iter()
        .flat_map_iter(|a| (0..graph.num_labels(a)).map(move |l| potentials.unary(a, l)))
        .collect();
    if let Some(i) = unary.iter().position(|u| u.is_nan()) {
        let node = uoff.partition_point(|&o| o <= i) - 1;
        return Err(MrfError::NanPotential {
            what: format!("unary(node {node}, label {})", i - uoff[node]),
        });
    }
    let binary = binary.then(|| Binary::new(graph, potentials, &unary));
    let unary: Vec<f32> = unary.into_iter().map(|u| u.min(BIG)).collect();
    let layout = Layout::new(graph);
    let mut ctx = Ctx {
        graph,
        pot: potentials,
        unary: &unary,
        uoff: &uoff,
        layout: &layout,
        // The two-label kernels never prune and need no label lists.
        active: match binary {
            Some(_) => Vec::new(),
            None => (0..n).map(|a| (0..graph.num_labels(a)).collect()).collect(),
        },
        damping: params.damping,
        binary,
    };
    let mut msgs = vec![0f32; layout.total];
    let mut spare = match params.schedule {
        Schedule::Flooding => vec![0f32; layout.total],
        _ => Vec::new(),
    };

    let mut best_labels = ctx.decode(&msgs);
    let mut best_energy = ctx.energy(&best_labels);
    let mut last_labels = best_labels.clone();
    let mut stable = 0usize;
    let mut converged = false;
    let mut iterations = 0usize;
    let mut pruned_once = false;
    for it in 0..params.max_iterations {
        checkpoint(progress).map_err(|_| MrfError::Canceled)?;
        let change = match params.schedule {
            Schedule::Flooding => {
                let c = ctx.flooding(&msgs, &mut spare);
                std::mem::swap(&mut msgs, &mut spare);
                c
            }
            Schedule::Coloured => ctx.coloured(&mut msgs, progress)?,
            Schedule::Priority { confidence } => ctx.priority(&mut msgs, confidence),
        };
        iterations = it + 1;
        let labels = ctx.decode(&msgs);
        let e = ctx.energy(&labels);
        if e.is_nan() {
            return Err(MrfError::NanPotential {
                what: "pairwise (energy of a labelling is NaN)".into(),
            });
        }
        if e < best_energy {
            best_energy = e;
            best_labels.clone_from(&labels);
        }
        stable = if labels == last_labels { stable + 1 } else { 0 };
        last_labels = labels;
        let mut pruned_now = false;
        if let Some(pp) = &params.pruning {
            let due =
                it >= pp.start_iteration && (pp.mode == PruneMode::Aggressive || !pruned_once);
            if due {
                pruned_now = ctx.prune(&msgs, pp, &best_labels);
                pruned_once = true;
            }
        }
        progress.report(
            "mrf",
            iterations as f64 / params.max_iterations as f64,
            &format!("BP iteration {iterations}, energy {best_energy:.3}"),
        );
        if pruned_now {
            stable = 0; // the problem just changed; do not call it converged yet
            continue;
        }
        if change < params.tolerance
            || (params.stable_iterations > 0 && stable >= params.stable_iterations)
        {
            converged = true;
            break;
        }
    }
    Ok(BpSolution {
        labels: best_labels,
        energy: best_energy,
        iterations,
        converged,
        active_labels: match ctx.binary {
            Some(_) => graph.label_counts().to_vec(),
            None => ctx.active.iter().map(Vec::len).collect(),
        },
    })
}

pub(crate) fn validate(p: &BpParams) -> Result<(), MrfError> {
    if p.max_iterations == 0 {
        return Err(MrfError::param("max_iterations", ">= 1", p.max_iterations));
    }
    if p.tolerance.is_nan() || p.tolerance < 0.0 {
        return Err(MrfError::param("tolerance", ">= 0", p.tolerance));
    }
    if !(0.0..1.0).contains(&p.damping) {
        return Err(MrfError::param("damping", "in [0, 1)", p.damping));
    }
    if let Schedule::Priority { confidence } = p.schedule {
        if confidence.is_nan() || confidence < 0.0 {
            return Err(MrfError::param("schedule.confidence", ">= 0", confidence));
        }
    }
    if let Some(pp) = &p.pruning {
        if pp.threshold.is_nan() || pp.threshold <= 0.0 {
            return Err(MrfError::param("pruning.threshold", "> 0", pp.threshold));
        }
        if pp.min_labels == 0 {
            return Err(MrfError::param("pruning.min_labels", ">= 1", pp.min_labels));
        }
        if pp.max_labels < pp.min_labels {
            return Err(MrfError::param(
                "pruning.max_labels",
                format!(">= min_labels ({})", pp.min_labels),
                pp.max_labels,
            ));
        }
    }
    Ok(())
}

struct Ctx<'a, P: ?Sized> {
    graph: &'a Graph,
    pot: &'a P,
    unary: &'a [f32],
    uoff: &'a [usize],
    layout: &'a Layout,
    /// Active (unpruned) label indices per node (empty with `binary`).
    active: Vec<Vec<usize>>,
    damping: f32,
    /// The two-label kernels, when they apply.
    binary: Option<Binary>,
}

/// Two labels at every node, no pruning: the same message updates as
/// [`Ctx::send`] and [`Ctx::decode`] on fixed-size pairs, with the pairwise
/// costs of every edge tabulated once (instead of called inside every
/// message update) — the same operations in the same order, so the same
/// floats. Binary segmentations (foreground/background clean-ups) are the
/// users.
struct Binary {
    /// Per node, the unary costs as the potentials give them (for energies).
    unary: Vec<[f32; 2]>,
    /// Per edge, `pairwise(e, l_a, l_b)` at `2·l_a + l_b`, as given.
    pair: Vec<[f32; 4]>,
}

impl Binary {
    fn new<P: Potentials + ?Sized>(graph: &Graph, pot: &P, unary: &[f32]) -> Self {
        Self {
            unary: unary.chunks_exact(2).map(|u| [u[0], u[1]]).collect(),
            pair: (0..graph.edge_count())
                .map(|e| {
                    [
                        pot.pairwise(e, 0, 0),
                        pot.pairwise(e, 0, 1),
                        pot.pairwise(e, 1, 0),
                        pot.pairwise(e, 1, 1),
                    ]
                })
                .collect(),
        }
    }

    /// `energy_unchecked` from the tables (same terms, same order).
    fn energy(&self, graph: &Graph, labels: &[usize]) -> f64 {
        let mut e = 0.0f64;
        for (u, &l) in self.unary.iter().zip(labels) {
            e += u[l] as f64;
        }
        for (p, &(a, b)) in self.pair.iter().zip(graph.edges()) {
            e += p[2 * labels[a] + labels[b]] as f64;
        }
        e
    }
}

impl<P: Potentials + ?Sized> Ctx<'_, P> {
    /// Energy of a labelling (label indices, no pruning in the binary case).
    fn energy(&self, labels: &[usize]) -> f64 {
        match &self.binary {
            Some(b) => b.energy(self.graph, labels),
            None => energy_unchecked(self.graph, self.pot, labels),
        }
    }

    /// [`Ctx::belief`] of a two-label node.
    fn belief2<'b>(&self, a: usize, incoming: impl Fn(usize, usize) -> &'b [f32]) -> [f32; 2] {
        let u = &self.unary[self.uoff[a]..self.uoff[a + 1]];
        let mut h = [u[0], u[1]];
        for slot in self.graph.adj_start[a]..self.graph.adj_start[a + 1] {
            let m = incoming(self.layout.in_off[slot], 2);
            h[0] += m[0];
            h[1] += m[1];
        }
        h
    }

    /// [`Ctx::send`] of a two-label node (every neighbour has two labels).
    fn send2<'b>(
        &self,
        b2: &Binary,
        a: usize,
        incoming: impl Fn(usize, usize) -> &'b [f32] + Copy,
        out: &mut [f32],
        out_start: usize,
    ) -> f32 {
        let h = self.belief2(a, incoming);
        let d = self.damping;
        let mut change = 0f32;
        for slot in self.graph.adj_start[a]..self.graph.adj_start[a + 1] {
            let (e, _, first) = self.graph.adj[slot];
            let back = incoming(self.layout.in_off[slot], 2);
            let excl = [(h[0] - back[0]).min(BIG), (h[1] - back[1]).min(BIG)];
            let t = &b2.pair[e];
            let mut m = [0f32; 2];
            let mut mmin = f32::INFINITY;
            for (l_b, mv) in m.iter_mut().enumerate() {
                let mut best = f32::INFINITY;
                for (l_a, &x) in excl.iter().enumerate() {
                    let p = if first {
                        t[2 * l_a + l_b]
                    } else {
                        t[2 * l_b + l_a]
                    };
                    let v = x + p.min(BIG);
                    if v < best {
                        best = v;
                    }
                }
                *mv = best;
                mmin = mmin.min(best);
            }
            let norm = if mmin.is_finite() { mmin } else { 0.0 };
            let start = self.layout.out_off[slot] - out_start;
            let msg = &mut out[start..start + 2];
            for (&v, old) in m.iter().zip(msg.iter_mut()) {
                let v = (v - norm).min(BIG);
                let nv = if d > 0.0 { (1.0 - d) * v + d * *old } else { v };
                change = change.max((nv - *old).abs());
                *old = nv;
            }
        }
        change
    }

    /// The sending kernel of node `a`: two-label or general.
    fn send_any<'b>(
        &self,
        a: usize,
        incoming: impl Fn(usize, usize) -> &'b [f32] + Copy,
        out: &mut [f32],
        out_start: usize,
        s: &mut Scratch,
    ) -> f32 {
        match &self.binary {
            Some(b2) => self.send2(b2, a, incoming, out, out_start),
            None => self.send(a, incoming, out, out_start, s),
        }
    }

    /// Belief of node `a` over its active labels: unary plus all incoming messages.
    fn belief<'b>(&self, a: usize, incoming: impl Fn(usize, usize) -> &'b [f32], h: &mut Vec<f32>) {
        let act = &self.active[a];
        let u = &self.unary[self.uoff[a]..self.uoff[a + 1]];
        h.clear();
        h.extend(act.iter().map(|&l| u[l]));
        let la = self.graph.num_labels(a);
        for slot in self.graph.adj_start[a]..self.graph.adj_start[a + 1] {
            let m = incoming(self.layout.in_off[slot], la);
            for (hv, &l) in h.iter_mut().zip(act) {
                *hv += m[l];
            }
        }
    }

    /// Recompute all messages node `a` sends, in place in `out` (its block, which
    /// starts at buffer offset `out_start` and holds the old messages for damping).
    /// Returns the largest change of a message entry.
    fn send<'b>(
        &self,
        a: usize,
        incoming: impl Fn(usize, usize) -> &'b [f32] + Copy,
        out: &mut [f32],
        out_start: usize,
        s: &mut Scratch,
    ) -> f32 {
        self.belief(a, incoming, &mut s.h);
        let act = &self.active[a];
        let la = self.graph.num_labels(a);
        let d = self.damping;
        let mut change = 0f32;
        for slot in self.graph.adj_start[a]..self.graph.adj_start[a + 1] {
            let (e, b, first) = self.graph.adj[slot];
            let back = incoming(self.layout.in_off[slot], la);
            // Belief without what b told a (the min-sum "cavity" term).
            s.excl.clear();
            s.excl
                .extend(s.h.iter().zip(act).map(|(&hv, &l)| (hv - back[l]).min(BIG)));
            let act_b = &self.active[b];
            s.m.clear();
            let mut mmin = f32::INFINITY;
            for &l_b in act_b {
                let mut best = f32::INFINITY;
                for (&x, &l_a) in s.excl.iter().zip(act) {
                    let p = if first {
                        self.pot.pairwise(e, l_a, l_b)
                    } else {
                        self.pot.pairwise(e, l_b, l_a)
                    };
                    let v = x + p.min(BIG);
                    if v < best {
                        best = v;
                    }
                }
                s.m.push(best);
                mmin = mmin.min(best);
            }
            // Normalise (min = 0) so messages stay bounded, then damp against the old one.
            let norm = if mmin.is_finite() { mmin } else { 0.0 };
            let start = self.layout.out_off[slot] - out_start;
            let msg = &mut out[start..start + self.graph.num_labels(b)];
            for (&v, &l_b) in s.m.iter().zip(act_b) {
                let v = (v - norm).min(BIG);
                let old = msg[l_b];
                let nv = if d > 0.0 { (1.0 - d) * v + d * old } else { v };
                change = change.max((nv - old).abs());
                msg[l_b] = nv;
            }
        }
        change
    }

    /// Active-label index of the minimum belief of every node.
    fn decode(&self, msgs: &[f32]) -> Vec<usize> {
        if self.binary.is_some() {
            return (0..self.graph.node_count())
                .into_par_iter()
                .with_min_len(CHUNK)
                .map(|a| {
                    let h = self.belief2(a, |o, l| &msgs[o..o + l]);
                    usize::from(h[1] < h[0])
                })
                .collect();
        }
        (0..self.graph.node_count())
            .into_par_iter()
            .map_init(Vec::new, |h, a| {
                self.belief(a, |o, l| &msgs[o..o + l], h);
                self.active[a][argmin(h)]
            })
            .collect()
    }

    /// One synchronous sweep: every node sends from `old` into `new`.
    fn flooding(&self, old: &[f32], new: &mut [f32]) -> f32 {
        new.copy_from_slice(old);
        let chunks = self.layout.chunks(&self.layout.order, new, 0, CHUNK);
        chunks
            .into_par_iter()
            .map_init(Scratch::default, |s, (nodes, buf, buf_start)| {
                let mut c = 0f32;
                for &a in nodes {
                    c = c.max(self.send_any(a, |o, l| &old[o..o + l], buf, buf_start, s));
                }
                c
            })
            .reduce(|| 0.0, f32::max)
    }

    /// One sweep colour by colour, each colour in place and in parallel.
    fn coloured(&self, msgs: &mut [f32], progress: &dyn Progress) -> Result<f32, MrfError> {
        let mut change = 0f32;
        for range in &self.layout.colour_ranges {
            checkpoint(progress).map_err(|_| MrfError::Canceled)?;
            let nodes = &self.layout.order[range.clone()];
            let (Some(&first), Some(&last)) = (nodes.first(), nodes.last()) else {
                continue;
            };
            let (s0, s1) = (self.layout.block[first].0, self.layout.block[last].1);
            let (before, rest) = msgs.split_at_mut(s0);
            let (mid, after) = rest.split_at_mut(s1 - s0);
            let (before, after) = (&*before, &*after);
            // Incoming messages of this colour come from other colours (proper
            // colouring), i.e. from outside [s0, s1).
            let incoming = move |o: usize, l: usize| -> &[f32] {
                if o < s0 {
                    &before[o..o + l]
                } else {
                    &after[o - s1..o - s1 + l]
                }
            };
            let c = self
                .layout
                .chunks(nodes, mid, s0, CHUNK)
                .into_par_iter()
                .map_init(Scratch::default, |s, (nodes, buf, buf_start)| {
                    let mut c = 0f32;
                    for &a in nodes {
                        c = c.max(self.send_any(a, incoming, buf, buf_start, s));
                    }
                    c
                })
                .reduce(|| 0.0, f32::max);
            change = change.max(c);
        }
        Ok(change)
    }

    /// Number of active labels whose belief is within `confidence` of the minimum
    /// (lower = more confident = higher priority).
    fn plausible(&self, a: usize, msgs: &[f32], confidence: f32, h: &mut Vec<f32>) -> usize {
        self.belief(a, |o, l| &msgs[o..o + l], h);
        let m = h.iter().copied().fold(f32::INFINITY, f32::min);
        h.iter().filter(|&&v| v <= m + confidence).count()
    }

    /// Sequential priority sweep (Komodakis & Tziritas): forward in order of
    /// confidence with priorities updated as messages arrive, then backward.
    fn priority(&self, msgs: &mut [f32], confidence: f32) -> f32 {
        let n = self.graph.node_count();
        let mut s = Scratch::default();
        let mut h = Vec::new();
        let mut prio: Vec<usize> = (0..n)
            .map(|a| self.plausible(a, msgs, confidence, &mut h))
            .collect();
        let mut heap: BinaryHeap<Reverse<(usize, usize)>> =
            (0..n).map(|a| Reverse((prio[a], a))).collect();
        let mut visited = vec![false; n];
        let mut visit_order = Vec::with_capacity(n);
        let mut change = 0f32;
        let mut tmp = Vec::new();
        while let Some(Reverse((p, a))) = heap.pop() {
            if visited[a] || p != prio[a] {
                continue; // stale heap entry
            }
            visited[a] = true;
            visit_order.push(a);
            change = change.max(self.send_sequential(a, msgs, &mut tmp, &mut s));
            for slot in self.graph.adj_start[a]..self.graph.adj_start[a + 1] {
                let b = self.graph.adj[slot].1;
                if !visited[b] {
                    let q = self.plausible(b, msgs, confidence, &mut h);
                    if q != prio[b] {
                        prio[b] = q;
                        heap.push(Reverse((q, b)));
                    }
                }
            }
        }
        for &a in visit_order.iter().rev() {
            change = change.max(self.send_sequential(a, msgs, &mut tmp, &mut s));
        }
        change
    }

    /// `send` on a single buffer: the node's block is copied out, updated, copied back.
    fn send_sequential(
        &self,
        a: usize,
        msgs: &mut [f32],
        tmp: &mut Vec<f32>,
        s: &mut Scratch,
    ) -> f32 {
        let (b0, b1) = self.layout.block[a];
        tmp.clear();
        tmp.extend_from_slice(&msgs[b0..b1]);
        let view: &[f32] = msgs;
        let c = self.send(a, |o, l| &view[o..o + l], tmp, b0, s);
        msgs[b0..b1].copy_from_slice(tmp);
        c
    }

    /// Drop labels whose belief exceeds the node minimum by more than the
    /// threshold (keeping `min_labels`, capping to `max_labels` when aggressive,
    /// and never dropping the node's label in `keep`). Returns true if any label went.
    fn prune(&mut self, msgs: &[f32], pp: &PruneParams, keep: &[usize]) -> bool {
        let new_active: Vec<Option<Vec<usize>>> = (0..self.graph.node_count())
            .into_par_iter()
            .map_init(Vec::new, |h, a| {
                self.belief(a, |o, l| &msgs[o..o + l], h);
                let act = &self.active[a];
                if act.len() <= pp.min_labels {
                    return None;
                }
                let mut idx: Vec<usize> = (0..act.len()).collect();
                idx.sort_by(|&i, &j| h[i].total_cmp(&h[j]));
                let m = h[idx[0]];
                let cap = match pp.mode {
                    PruneMode::Aggressive => pp.max_labels,
                    PruneMode::Conservative => usize::MAX,
                };
                let mut kept: Vec<usize> = idx
                    .iter()
                    .enumerate()
                    .filter(|&(rank, &i)| {
                        rank < pp.min_labels || (rank < cap && h[i] <= m + pp.threshold)
                    })
                    .map(|(_, &i)| act[i])
                    .collect();
                if !kept.contains(&keep[a]) && act.contains(&keep[a]) {
                    kept.push(keep[a]);
                }
                if kept.len() == act.len() {
                    return None;
                }
                kept.sort_unstable();
                Some(kept)
            })
            .collect();
        let mut any = false;
        for (a, na) in new_active.into_iter().enumerate() {
            if let Some(na) = na {
                self.active[a] = na;
                any = true;
            }
        }
        any
    }
}

/// Per-thread scratch vectors of [`Ctx::send`].
#[derive(Default)]
struct Scratch {
    h: Vec<f32>,
    excl: Vec<f32>,
    m: Vec<f32>,
}

fn argmin(v: &[f32]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x < v[best] {
            best = i;
        }
    }
    best
}
