//! Message storage for BP: one flat `f32` buffer holding, per node, the block of
//! messages it sends, with blocks ordered colour by colour so that each colour's
//! blocks are one contiguous slice (this is what lets a colour update in place
//! and in parallel without `unsafe`).

use super::Graph;
use std::ops::Range;

pub(crate) struct Layout {
    /// Nodes in storage order (colour by colour, index order within a colour).
    pub order: Vec<usize>,
    /// Ranges of `order` holding one colour each.
    pub colour_ranges: Vec<Range<usize>>,
    /// Per adjacency slot: offset of the message node → neighbour (length `L_neighbour`).
    pub out_off: Vec<usize>,
    /// Per adjacency slot: offset of the message neighbour → node (length `L_node`).
    pub in_off: Vec<usize>,
    /// Per node: its outgoing block `[start, end)` in the buffer.
    pub block: Vec<(usize, usize)>,
    /// Buffer length.
    pub total: usize,
}

impl Layout {
    pub fn new(graph: &Graph) -> Self {
        let n = graph.node_count();
        let colour = graph.greedy_colouring();
        let colours = colour.iter().copied().max().map_or(0, |c| c + 1);
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&a| (colour[a], a));
        let mut colour_ranges = Vec::with_capacity(colours);
        let mut start = 0;
        for c in 0..colours {
            let end = start + colour.iter().filter(|&&x| x == c).count();
            colour_ranges.push(start..end);
            start = end;
        }
        let mut out_off = vec![0usize; graph.adj.len()];
        let mut block = vec![(0usize, 0usize); n];
        let mut off = 0usize;
        for &a in &order {
            let s = off;
            let slots = graph.adj_start[a]..graph.adj_start[a + 1];
            for (o, &(_, nb, _)) in out_off[slots.clone()].iter_mut().zip(&graph.adj[slots]) {
                *o = off;
                off += graph.num_labels(nb);
            }
            block[a] = (s, off);
        }
        // The reverse of slot (a → b over edge e) is b's slot for the same edge and direction.
        let mut edge_slots = vec![[usize::MAX; 2]; graph.edge_count()];
        for (slot, &(e, _, first)) in graph.adj.iter().enumerate() {
            edge_slots[e][usize::from(!first)] = slot;
        }
        let mut in_off = vec![0usize; graph.adj.len()];
        for s in edge_slots {
            in_off[s[0]] = out_off[s[1]];
            in_off[s[1]] = out_off[s[0]];
        }
        Self {
            order,
            colour_ranges,
            out_off,
            in_off,
            block,
            total: off,
        }
    }

    /// Split `buf` (the buffer range `[buf_start, ..)` holding the blocks of
    /// `nodes`, consecutive in storage order) into chunks of about `per_chunk`
    /// nodes: (nodes, their blocks, offset of the chunk in the full buffer).
    pub fn chunks<'a, 'n>(
        &self,
        nodes: &'n [usize],
        mut buf: &'a mut [f32],
        mut buf_start: usize,
        per_chunk: usize,
    ) -> Vec<(&'n [usize], &'a mut [f32], usize)> {
        let mut out = Vec::with_capacity(nodes.len() / per_chunk.max(1) + 1);
        for group in nodes.chunks(per_chunk.max(1)) {
            let end = group.last().map_or(buf_start, |&a| self.block[a].1);
            let (head, tail) = std::mem::take(&mut buf).split_at_mut(end - buf_start);
            out.push((group, head, buf_start));
            buf = tail;
            buf_start = end;
        }
        out
    }
}
