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

/// An open-list entry: ordered by smallest `f`, ties broken towards larger `g` (deeper nodes),
/// which keeps A* from fanning out over equal-`f` plateaus.
#[derive(Clone, Copy, Debug)]
pub(crate) struct OpenEntry {
    pub(crate) f: f64,
    pub(crate) g: f64,
    pub(crate) node: u32,
}

impl PartialEq for OpenEntry {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for OpenEntry {}

impl PartialOrd for OpenEntry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for OpenEntry {
    #[inline]
    fn cmp(&self, other: &Self) -> Ordering {
        // BinaryHeap is a max-heap: the "greatest" entry has the smallest f, then the largest g.
        other
            .f
            .total_cmp(&self.f)
            .then(self.g.total_cmp(&other.g))
            .then(other.node.cmp(&self.node))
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
        self.heap.push(OpenEntry { f, g, node });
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
