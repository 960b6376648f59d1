//! The MRF graph: nodes with a per-node label count and an undirected edge list,
//! plus builders for 4-neighbour 2D grids and 6-neighbour 3D grids.

use super::MrfError;

/// An undirected graph whose nodes each carry `num_labels(node)` candidate labels.
///
/// Edges are stored in the order given; edge `e = (a, b)` is what
/// [`super::Potentials::pairwise`] receives as `edge`, with `label_a` the label
/// of `a` and `label_b` the label of `b`.
#[derive(Debug, Clone)]
pub struct Graph {
    num_labels: Vec<usize>,
    edges: Vec<(usize, usize)>,
    /// `adj[adj_start[n]..adj_start[n + 1]]` are node `n`'s incident edge slots.
    pub(crate) adj_start: Vec<usize>,
    /// Per slot: (edge index, neighbour, true when the node is the edge's first endpoint).
    pub(crate) adj: Vec<(usize, usize, bool)>,
}

impl Graph {
    /// Build a graph from per-node label counts and an undirected edge list.
    ///
    /// Errors: a node with zero labels, an edge naming a missing node or a self-loop.
    /// Duplicate edges are allowed (their costs add up).
    pub fn new(num_labels: Vec<usize>, edges: Vec<(usize, usize)>) -> Result<Self, MrfError> {
        if let Some(node) = num_labels.iter().position(|&l| l == 0) {
            return Err(MrfError::NoLabels { node });
        }
        let n = num_labels.len();
        let mut degree = vec![0usize; n];
        for (e, &(a, b)) in edges.iter().enumerate() {
            if a >= n || b >= n || a == b {
                return Err(MrfError::InvalidEdge {
                    edge: e,
                    a,
                    b,
                    nodes: n,
                });
            }
            degree[a] += 1;
            degree[b] += 1;
        }
        let mut adj_start = Vec::with_capacity(n + 1);
        adj_start.push(0);
        for d in &degree {
            let last = adj_start.last().copied().unwrap_or(0);
            adj_start.push(last + d);
        }
        let mut fill = adj_start.clone();
        let mut adj = vec![(0usize, 0usize, false); 2 * edges.len()];
        for (e, &(a, b)) in edges.iter().enumerate() {
            adj[fill[a]] = (e, b, true);
            fill[a] += 1;
            adj[fill[b]] = (e, a, false);
            fill[b] += 1;
        }
        Ok(Self {
            num_labels,
            edges,
            adj_start,
            adj,
        })
    }

    /// A `width × height` 4-neighbour grid; node index `x + width * y`.
    ///
    /// Edge order: for each node in raster order, its right edge then its down edge
    /// (each edge's first endpoint is the left / upper node).
    pub fn grid_2d(
        width: usize,
        height: usize,
        labels: impl Fn(usize, usize) -> usize,
    ) -> Result<Self, MrfError> {
        if width == 0 || height == 0 {
            return Err(MrfError::param(
                "grid size",
                "width and height >= 1",
                format!("{width}x{height}"),
            ));
        }
        let mut nl = Vec::with_capacity(width * height);
        let mut edges = Vec::with_capacity(2 * width * height);
        for y in 0..height {
            for x in 0..width {
                nl.push(labels(x, y));
                let i = x + width * y;
                if x + 1 < width {
                    edges.push((i, i + 1));
                }
                if y + 1 < height {
                    edges.push((i, i + width));
                }
            }
        }
        Self::new(nl, edges)
    }

    /// A `width × height × depth` 6-neighbour grid (e.g. x, y, t); node index
    /// `x + width * (y + height * t)`. Edges per node in index order: +x, +y, +t.
    pub fn grid_3d(
        width: usize,
        height: usize,
        depth: usize,
        labels: impl Fn(usize, usize, usize) -> usize,
    ) -> Result<Self, MrfError> {
        if width == 0 || height == 0 || depth == 0 {
            return Err(MrfError::param(
                "grid size",
                "width, height and depth >= 1",
                format!("{width}x{height}x{depth}"),
            ));
        }
        let plane = width * height;
        let mut nl = Vec::with_capacity(plane * depth);
        let mut edges = Vec::with_capacity(3 * plane * depth);
        for t in 0..depth {
            for y in 0..height {
                for x in 0..width {
                    nl.push(labels(x, y, t));
                    let i = x + width * (y + height * t);
                    if x + 1 < width {
                        edges.push((i, i + 1));
                    }
                    if y + 1 < height {
                        edges.push((i, i + width));
                    }
                    if t + 1 < depth {
                        edges.push((i, i + plane));
                    }
                }
            }
        }
        Self::new(nl, edges)
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.num_labels.len()
    }

    /// Number of undirected edges.
    pub fn edge_count(&self) -> usize {
        self.edges.len()
    }

    /// Number of labels of `node` (panics if `node` is out of range, like slice indexing).
    pub fn num_labels(&self, node: usize) -> usize {
        self.num_labels[node]
    }

    /// Label counts of all nodes.
    pub fn label_counts(&self) -> &[usize] {
        &self.num_labels
    }

    /// The undirected edges `(a, b)` in edge-index order.
    pub fn edges(&self) -> &[(usize, usize)] {
        &self.edges
    }

    /// `(edge index, neighbour)` for every edge incident to `node`.
    pub fn neighbours(&self, node: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.adj[self.adj_start[node]..self.adj_start[node + 1]]
            .iter()
            .map(|&(e, nb, _)| (e, nb))
    }

    /// Greedy colouring in node-index order so that no edge joins two nodes of the
    /// same colour. On the grid builders this is the red-black checkerboard.
    pub(crate) fn greedy_colouring(&self) -> Vec<usize> {
        let n = self.node_count();
        let mut colour = vec![usize::MAX; n];
        let mut used: Vec<bool> = Vec::new();
        for a in 0..n {
            used.clear();
            for &(_, nb, _) in &self.adj[self.adj_start[a]..self.adj_start[a + 1]] {
                let c = colour[nb];
                if c != usize::MAX {
                    if used.len() <= c {
                        used.resize(c + 1, false);
                    }
                    used[c] = true;
                }
            }
            colour[a] = used.iter().position(|&u| !u).unwrap_or(used.len());
        }
        colour
    }
}
