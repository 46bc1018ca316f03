//! Search buffers reused across queries: generation-stamped node arrays and a binary-heap open
//! list with lazy deletion.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Parent value of the start node.
pub(crate) const NO_PARENT: u32 = u32::MAX;

/// Per-node `g` and parent, valid only where `stamp == generation`: starting a query bumps the
/// generation instead of clearing the arrays.
#[derive(Clone, Debug, Default)]
pub(crate) struct NodeTable {
    stamp: Vec<u32>,
    g: Vec<f64>,
    parent: Vec<u32>,
    generation: u32,
}

impl NodeTable {
    /// Prepares for a query on `node_count` nodes: O(1) unless the size changed or the
    /// generation counter wraps.
    pub(crate) fn begin(&mut self, node_count: usize) {
        if self.stamp.len() != node_count {
            self.stamp.clear();
            self.stamp.resize(node_count, 0);
            self.g.resize(node_count, f64::INFINITY);
            self.parent.resize(node_count, NO_PARENT);
            self.generation = 0;
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.stamp.fill(0);
            self.generation = 1;
        }
    }

    /// The best known cost to `node`, infinite when not reached in this query.
    #[inline(always)]
    pub(crate) fn g(&self, node: u32) -> f64 {
        let i = node as usize;
        if self.stamp[i] == self.generation {
            self.g[i]
        } else {
            f64::INFINITY
        }
    }

    /// Records a better cost and parent for `node`.
    #[inline(always)]
    pub(crate) fn set(&mut self, node: u32, g: f64, parent: u32) {
        let i = node as usize;
        self.stamp[i] = self.generation;
        self.g[i] = g;
        self.parent[i] = parent;
    }

    /// The parent of a reached node.
    #[inline(always)]
    pub(crate) fn parent(&self, node: u32) -> u32 {
        self.parent[node as usize]
    }
}

/// Quantum of `f` in the open list's key: 2^-20 cells. Entries whose `f` differ by less may pop
/// in either order, so a returned path is optimal to within about 1e-6 cells per expansion
/// order swap (far below the 1e-4 benchmark tolerance); its reported length is its exact cost.
const F_QUANTUM_BITS: u32 = 20;
/// Bits of the tie-break field (the remaining heuristic, in 1/256 cells, saturating).
const TIE_BITS: u32 = 23;

/// An open-list entry, ordered by one integer key: quantized `f` in the high bits, then the
/// quantized remaining heuristic `h = f - g` (smaller first: deeper nodes win ties, which keeps
/// A* from fanning out over equal-`f` plateaus). One `u64` compare per heap step.
#[derive(Clone, Copy, Debug)]
pub(crate) struct OpenEntry {
    key: u64,
    pub(crate) g: f64,
    pub(crate) node: u32,
}

impl OpenEntry {
    #[inline(always)]
    fn new(f: f64, g: f64, node: u32) -> Self {
        let f_q = (f * (1u64 << F_QUANTUM_BITS) as f64) as u64;
        let h_q = (((f - g).max(0.0) * 256.0) as u64).min((1u64 << TIE_BITS) - 1);
        Self {
            key: (f_q << TIE_BITS) | h_q,
            g,
            node,
        }
    }
}

impl PartialEq for OpenEntry {
    fn eq(&self, other: &Self) -> bool {
        self.key == other.key
    }
}

impl Eq for OpenEntry {}

impl PartialOrd for OpenEntry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for OpenEntry {
    #[inline(always)]
    fn cmp(&self, other: &Self) -> Ordering {
        // BinaryHeap is a max-heap: the "greatest" entry has the smallest key.
        other.key.cmp(&self.key)
    }
}

/// The open list: a binary heap with lazy deletion (stale entries are skipped when popped, by
/// comparing their `g` with the node table's).
#[derive(Clone, Debug, Default)]
pub(crate) struct OpenList {
    heap: BinaryHeap<OpenEntry>,
}

impl OpenList {
    /// Empties the list, keeping its capacity.
    #[inline]
    pub(crate) fn clear(&mut self) {
        self.heap.clear();
    }

    /// Adds an entry.
    #[inline(always)]
    pub(crate) fn push(&mut self, f: f64, g: f64, node: u32) {
        self.heap.push(OpenEntry::new(f, g, node));
    }

    /// Pops the best entry that is still current in `nodes`.
    #[inline(always)]
    pub(crate) fn pop_current(&mut self, nodes: &NodeTable) -> Option<OpenEntry> {
        while let Some(entry) = self.heap.pop() {
            if entry.g <= nodes.g(entry.node) {
                return Some(entry);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generations_hide_old_values() {
        let mut nodes = NodeTable::default();
        nodes.begin(4);
        nodes.set(2, 1.5, 0);
        assert_eq!(nodes.g(2), 1.5);
        nodes.begin(4);
        assert_eq!(nodes.g(2), f64::INFINITY, "a new query forgets the old one");
    }

    #[test]
    fn open_list_pops_smallest_f_then_largest_g_and_skips_stale() {
        let mut nodes = NodeTable::default();
        nodes.begin(4);
        let mut open = OpenList::default();
        for (node, f, g) in [
            (0u32, 3.0, 1.0),
            (1, 2.0, 0.5),
            (2, 2.0, 1.5),
            (3, 1.0, 9.0),
        ] {
            nodes.set(node, g, NO_PARENT);
            open.push(f, g, node);
        }
        nodes.set(3, 0.5, NO_PARENT); // node 3's entry (g 9) is now stale
        let order: Vec<u32> =
            std::iter::from_fn(|| open.pop_current(&nodes).map(|e| e.node)).collect();
        assert_eq!(order, [2, 1, 0]);
    }
}
