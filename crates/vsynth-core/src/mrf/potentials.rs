//! The MRF energy: the [`Potentials`] trait, a table-backed implementation and
//! [`energy`] of a labelling.

use super::{Graph, MrfError};

/// Costs of an MRF: `E(l) = Σ_n unary(n, l_n) + Σ_(a,b)=e pairwise(e, l_a, l_b)`.
///
/// Labels are per-node indices `0..graph.num_labels(node)`. `pairwise` receives
/// the edge index and the labels of the edge's two endpoints in edge order
/// (`label_a` for `edges()[edge].0`). Costs may be `f32::INFINITY` (forbidden)
/// but never NaN. The solver evaluates `unary` once per (node, label) and
/// `pairwise` lazily inside every message update, so expensive pairwise costs
/// (e.g. patch SSD) should be precomputed by the implementor; on graphs with
/// two labels at every node (without pruning or the priority schedule) it
/// tabulates `pairwise` once per edge instead. Both must be pure functions.
pub trait Potentials: Sync {
    /// Cost of giving `node` the label `label`.
    fn unary(&self, node: usize, label: usize) -> f32;
    /// Cost of edge `edge` when its first endpoint has `label_a` and its second `label_b`.
    fn pairwise(&self, edge: usize, label_a: usize, label_b: usize) -> f32;
}

/// Potentials from explicit tables: `unary[node][label]` and one dense row-major
/// `pairwise[edge][label_a * num_labels(b) + label_b]` table per edge, or one
/// shared pairwise function for all edges.
pub struct TablePotentials<F = fn(usize, usize, usize) -> f32> {
    /// Unary cost per node and label.
    pub unary: Vec<Vec<f32>>,
    /// Dense per-edge tables; when `None`, `pairwise_fn` is used.
    pub pairwise: Option<Vec<Vec<f32>>>,
    /// Labels of each edge's second endpoint (row stride of the dense tables).
    pub stride: Vec<usize>,
    /// Pairwise function `(edge, label_a, label_b)` used when `pairwise` is `None`.
    pub pairwise_fn: F,
}

impl<F: Fn(usize, usize, usize) -> f32 + Sync> TablePotentials<F> {
    /// Unary tables plus one pairwise function shared by all edges (e.g. Potts).
    pub fn with_fn(graph: &Graph, unary: Vec<Vec<f32>>, f: F) -> Result<Self, MrfError> {
        check_unary(graph, &unary)?;
        Ok(Self {
            unary,
            pairwise: None,
            stride: graph
                .edges()
                .iter()
                .map(|&(_, b)| graph.num_labels(b))
                .collect(),
            pairwise_fn: f,
        })
    }
}

impl TablePotentials {
    /// Unary tables plus dense per-edge pairwise tables (`L_a × L_b`, row-major).
    pub fn with_tables(
        graph: &Graph,
        unary: Vec<Vec<f32>>,
        pairwise: Vec<Vec<f32>>,
    ) -> Result<Self, MrfError> {
        check_unary(graph, &unary)?;
        if pairwise.len() != graph.edge_count() {
            return Err(MrfError::param(
                "pairwise",
                format!("{} tables (one per edge)", graph.edge_count()),
                pairwise.len(),
            ));
        }
        for (e, (&(a, b), t)) in graph.edges().iter().zip(&pairwise).enumerate() {
            let want = graph.num_labels(a) * graph.num_labels(b);
            if t.len() != want {
                return Err(MrfError::param(
                    "pairwise",
                    format!("table of edge {e} with {want} entries"),
                    t.len(),
                ));
            }
        }
        Ok(Self {
            unary,
            pairwise: Some(pairwise),
            stride: graph
                .edges()
                .iter()
                .map(|&(_, b)| graph.num_labels(b))
                .collect(),
            pairwise_fn: |_, _, _| 0.0,
        })
    }
}

fn check_unary(graph: &Graph, unary: &[Vec<f32>]) -> Result<(), MrfError> {
    if unary.len() != graph.node_count() {
        return Err(MrfError::param(
            "unary",
            format!("{} rows (one per node)", graph.node_count()),
            unary.len(),
        ));
    }
    for (n, row) in unary.iter().enumerate() {
        if row.len() != graph.num_labels(n) {
            return Err(MrfError::param(
                "unary",
                format!("row {n} with {} labels", graph.num_labels(n)),
                row.len(),
            ));
        }
    }
    Ok(())
}

impl<F: Fn(usize, usize, usize) -> f32 + Sync> Potentials for TablePotentials<F> {
    fn unary(&self, node: usize, label: usize) -> f32 {
        self.unary[node][label]
    }
    fn pairwise(&self, edge: usize, label_a: usize, label_b: usize) -> f32 {
        match &self.pairwise {
            Some(t) => t[edge][label_a * self.stride[edge] + label_b],
            None => (self.pairwise_fn)(edge, label_a, label_b),
        }
    }
}

/// Total energy of `labels` (one label index per node) under `potentials`.
pub fn energy<P: Potentials + ?Sized>(
    graph: &Graph,
    potentials: &P,
    labels: &[usize],
) -> Result<f64, MrfError> {
    if labels.len() != graph.node_count() {
        return Err(MrfError::LabelCount {
            expected: graph.node_count(),
            got: labels.len(),
        });
    }
    for (node, &l) in labels.iter().enumerate() {
        if l >= graph.num_labels(node) {
            return Err(MrfError::InvalidLabel {
                node,
                expected: graph.num_labels(node),
                got: l,
            });
        }
    }
    Ok(energy_unchecked(graph, potentials, labels))
}

/// [`energy`] without validation (labels already known to fit the graph).
pub(crate) fn energy_unchecked<P: Potentials + ?Sized>(
    graph: &Graph,
    potentials: &P,
    labels: &[usize],
) -> f64 {
    let mut e = 0.0f64;
    for (node, &l) in labels.iter().enumerate() {
        e += potentials.unary(node, l) as f64;
    }
    for (i, &(a, b)) in graph.edges().iter().enumerate() {
        e += potentials.pairwise(i, labels[a], labels[b]) as f64;
    }
    e
}
