//! Search buffers reused across queries: generation-stamped node arrays and a radix-heap open
//! list with lazy deletion.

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
/// in either order, so a path is optimal to within about 1e-6 cells (far below the 1e-4
/// benchmark tolerance); its reported length is its exact cost.
const F_QUANTUM: f64 = (1u64 << 20) as f64;

/// A popped open-list entry.
#[derive(Clone, Copy, Debug)]
pub(crate) struct OpenEntry {
    key: u64,
    pub(crate) g: f64,
    pub(crate) node: u32,
}

/// The open list: a radix heap (Ahuja et al. 1990) on the quantized `f`, with lazy deletion
/// (stale entries are skipped when popped by comparing their `g` with the node table's).
///
/// A radix heap needs the keys to never drop below the last popped key; A* with a consistent
/// heuristic pops `f` in nondecreasing order, and a key a floating-point rounding puts one quantum
/// low is clamped up. Bucket `i` holds the keys whose highest bit differing from the last popped
/// key is bit `i - 1`; pushes are O(1) and each entry moves down at most 64 times. Entries with
/// equal keys pop last-in first-out, which breaks `f` ties towards the most recently reached,
/// deeper nodes and keeps A* from fanning out over equal-`f` plateaus.
#[derive(Clone, Debug)]
pub(crate) struct OpenList {
    buckets: [Vec<OpenEntry>; 65],
    last: u64,
    len: usize,
}

impl Default for OpenList {
    fn default() -> Self {
        Self {
            buckets: std::array::from_fn(|_| Vec::new()),
            last: 0,
            len: 0,
        }
    }
}

impl OpenList {
    /// Empties the list, keeping its capacity.
    #[inline]
    pub(crate) fn clear(&mut self) {
        for bucket in &mut self.buckets {
            bucket.clear();
        }
        self.last = 0;
        self.len = 0;
    }

    #[inline(always)]
    fn bucket_of(&self, key: u64) -> usize {
        if key == self.last {
            0
        } else {
            64 - (key ^ self.last).leading_zeros() as usize
        }
    }

    /// Adds an entry.
    #[inline(always)]
    pub(crate) fn push(&mut self, f: f64, g: f64, node: u32) {
        let key = ((f * F_QUANTUM) as u64).max(self.last);
        let b = self.bucket_of(key);
        self.buckets[b].push(OpenEntry { key, g, node });
        self.len += 1;
    }

    /// Pops the entry with the smallest key.
    #[inline(always)]
    fn pop(&mut self) -> Option<OpenEntry> {
        if self.len == 0 {
            return None;
        }
        if self.buckets[0].is_empty() {
            let i = self.buckets.iter().position(|b| !b.is_empty()).unwrap_or(0);
            let mut moving = std::mem::take(&mut self.buckets[i]);
            self.last = moving.iter().map(|e| e.key).min().unwrap_or(self.last);
            for entry in moving.drain(..) {
                let b = self.bucket_of(entry.key);
                self.buckets[b].push(entry);
            }
            self.buckets[i] = moving;
        }
        self.len -= 1;
        self.buckets[0].pop()
    }

    /// Pops the best entry that is still current in `nodes`.
    #[inline(always)]
    pub(crate) fn pop_current(&mut self, nodes: &NodeTable) -> Option<OpenEntry> {
        while let Some(entry) = self.pop() {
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
    fn open_list_pops_smallest_f_ties_last_in_first_and_skips_stale() {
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
