//! Frontier detection: free cells next to unknown cells, grouped into 8-connected clusters.
//!
//! [`FrontierMap`] keeps a per-cell frontier flag and the sorted list of frontier cells between
//! updates. An update recomputes the flags only inside the changed cell rectangle (grown by the
//! one cell a flag depends on, plus a configurable margin) and then re-clusters the frontier
//! cells, which are few compared to the map. Cells outside the map count as not unknown, so the
//! map border makes no frontier (a robot cannot map beyond its map).

use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
use rove_engine::math::{Real, Vec2};

/// Settings of frontier detection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrontierConfig {
    /// Smallest frontier kept, metres of frontier: clusters of fewer than
    /// `ceil(min_size_m / cell_m)` cells are dropped. Default 0.3.
    pub min_size_m: Real,
    /// A free cell is a frontier cell when one of its 8 neighbours (true) or one of its 4
    /// edge neighbours (false) is unknown. Default false.
    pub unknown_8_adjacent: bool,
    /// Clearance from occupied cells wanted at a frontier's goal cell, metres; when no cell of
    /// the frontier has it, the goal is the cell closest to the centroid. Default 0.3.
    pub goal_clearance_m: Real,
    /// Extra cells recomputed around the changed region of an incremental update. The result
    /// is exact with 0; a margin covers callers whose changed region is approximate. Default 1.
    pub dirty_margin_cells: u32,
    /// At most this many cells nearest the centroid are tested for clearance. Default 64.
    pub max_goal_candidates: u32,
}

impl Default for FrontierConfig {
    fn default() -> Self {
        Self {
            min_size_m: 0.3,
            unknown_8_adjacent: false,
            goal_clearance_m: 0.3,
            dirty_margin_cells: 1,
            max_goal_candidates: 64,
        }
    }
}

/// A half-open rectangle of cells: `x_min <= x < x_max`, `y_min <= y < y_max`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct CellRect {
    /// First column.
    pub x_min: u32,
    /// First row.
    pub y_min: u32,
    /// One past the last column.
    pub x_max: u32,
    /// One past the last row.
    pub y_max: u32,
}

impl CellRect {
    /// A rectangle from its half-open bounds.
    pub fn new(x_min: u32, y_min: u32, x_max: u32, y_max: u32) -> Self {
        Self {
            x_min,
            y_min,
            x_max,
            y_max,
        }
    }

    /// The whole grid.
    pub fn full(geometry: &GridGeometry) -> Self {
        Self::new(0, 0, geometry.width, geometry.height)
    }

    /// The single cell `(x, y)`.
    pub fn cell(x: u32, y: u32) -> Self {
        Self::new(x, y, x + 1, y + 1)
    }

    /// True when it holds no cell.
    pub fn is_empty(&self) -> bool {
        self.x_min >= self.x_max || self.y_min >= self.y_max
    }

    /// True when it holds `(x, y)`.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x_min && x < self.x_max && y >= self.y_min && y < self.y_max
    }

    /// The smallest rectangle holding both (an empty one is ignored).
    pub fn union(&self, other: &CellRect) -> CellRect {
        if self.is_empty() {
            return *other;
        }
        if other.is_empty() {
            return *self;
        }
        CellRect::new(
            self.x_min.min(other.x_min),
            self.y_min.min(other.y_min),
            self.x_max.max(other.x_max),
            self.y_max.max(other.y_max),
        )
    }

    /// Grown by `margin` cells on every side and clipped to the grid.
    pub fn expanded_clamped(&self, margin: u32, geometry: &GridGeometry) -> CellRect {
        CellRect::new(
            self.x_min.saturating_sub(margin),
            self.y_min.saturating_sub(margin),
            self.x_max.saturating_add(margin).min(geometry.width),
            self.y_max.saturating_add(margin).min(geometry.height),
        )
    }
}

/// One frontier: an 8-connected cluster of frontier cells.
#[derive(Clone, Debug, PartialEq)]
pub struct Frontier {
    /// Number of cells.
    pub size_cells: u32,
    /// Mean of the cell centres, world metres.
    pub centroid_m: Vec2,
    /// The goal cell: the cell with clearance closest to the centroid (ties by cell index).
    pub goal_cell: (u32, u32),
    /// Centre of the goal cell, world metres.
    pub goal_m: Vec2,
    /// Whether the goal cell has [`FrontierConfig::goal_clearance_m`] of clearance.
    pub goal_has_clearance: bool,
    /// Bounding box of the cells.
    pub bounds: CellRect,
    /// Smallest cell index (the sort key of the frontiers).
    pub first_cell: u32,
    cells_start: u32,
    cells_end: u32,
}

impl Frontier {
    /// Length of the frontier, metres (cells times the cell side).
    pub fn length_m(&self, geometry: &GridGeometry) -> Real {
        self.size_cells as Real * geometry.cell_m
    }
}

/// The frontiers of one map, kept up to date incrementally. Buffers are reused between updates.
#[derive(Clone, Debug, Default)]
pub struct FrontierMap {
    /// The settings.
    pub config: FrontierConfig,
    geometry: Option<GridGeometry>,
    is_frontier: Vec<bool>,
    frontier_cells: Vec<u32>,
    visit_stamp: Vec<u32>,
    stamp: u32,
    frontiers: Vec<Frontier>,
    cluster_cells: Vec<u32>,
    cluster: Vec<u32>,
    stack: Vec<u32>,
    fresh: Vec<u32>,
    by_distance: Vec<(Real, u32)>,
}

impl FrontierMap {
    /// An empty frontier map with the given settings.
    pub fn new(config: FrontierConfig) -> Self {
        Self {
            config,
            ..Self::default()
        }
    }

    /// The frontiers, sorted by their smallest cell index.
    pub fn frontiers(&self) -> &[Frontier] {
        &self.frontiers
    }

    /// The cell indices of a frontier of this map, ascending.
    pub fn cells_of(&self, frontier: &Frontier) -> &[u32] {
        &self.cluster_cells[frontier.cells_start as usize..frontier.cells_end as usize]
    }

    /// Every frontier cell (also those of clusters too small to keep), ascending.
    pub fn frontier_cells(&self) -> &[u32] {
        &self.frontier_cells
    }

    /// The geometry of the map last seen.
    pub fn geometry(&self) -> Option<&GridGeometry> {
        self.geometry.as_ref()
    }

    /// Brings the frontiers up to date with `grid`. `changed` bounds the cells that changed
    /// since the last update; `None` (or a new geometry) recomputes everything.
    pub fn update(&mut self, grid: &OccupancyGrid, changed: Option<CellRect>) {
        match changed {
            Some(rect) if self.geometry == Some(grid.geometry) => self.update_region(grid, rect),
            _ => self.recompute_all(grid),
        }
    }

    /// Recomputes every frontier cell and the clusters from scratch.
    pub fn recompute_all(&mut self, grid: &OccupancyGrid) {
        let g = grid.geometry;
        self.geometry = Some(g);
        self.is_frontier.clear();
        self.is_frontier.resize(g.len(), false);
        self.visit_stamp.clear();
        self.visit_stamp.resize(g.len(), 0);
        self.stamp = 0;
        self.frontier_cells.clear();
        for y in 0..g.height {
            for x in 0..g.width {
                if is_frontier_cell(grid, x, y, self.config.unknown_8_adjacent) {
                    let i = g.index(x, y);
                    self.is_frontier[i] = true;
                    self.frontier_cells.push(i as u32);
                }
            }
        }
        self.cluster(grid);
    }

    fn update_region(&mut self, grid: &OccupancyGrid, changed: CellRect) {
        let g = grid.geometry;
        let rect = changed.expanded_clamped(1 + self.config.dirty_margin_cells, &g);
        if rect.is_empty() {
            return;
        }
        self.fresh.clear();
        for y in rect.y_min..rect.y_max {
            for x in rect.x_min..rect.x_max {
                let i = g.index(x, y);
                let f = is_frontier_cell(grid, x, y, self.config.unknown_8_adjacent);
                self.is_frontier[i] = f;
                if f {
                    self.fresh.push(i as u32);
                }
            }
        }
        self.frontier_cells.retain(|&i| {
            let (x, y) = g.coords(i as usize);
            !rect.contains(x, y)
        });
        self.frontier_cells.extend_from_slice(&self.fresh);
        self.frontier_cells.sort_unstable();
        self.cluster(grid);
    }

    /// Groups the frontier cells into 8-connected clusters, in ascending order of their first
    /// cell, and computes each cluster's statistics and goal.
    fn cluster(&mut self, grid: &OccupancyGrid) {
        let g = grid.geometry;
        let min_cells = ((self.config.min_size_m / g.cell_m).ceil() as usize).max(1);
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.visit_stamp.fill(0);
            self.stamp = 1;
        }
        let stamp = self.stamp;
        self.frontiers.clear();
        self.cluster_cells.clear();
        let (w, h) = (g.width as i64, g.height as i64);
        for k in 0..self.frontier_cells.len() {
            let seed = self.frontier_cells[k];
            if self.visit_stamp[seed as usize] == stamp {
                continue;
            }
            self.visit_stamp[seed as usize] = stamp;
            self.cluster.clear();
            self.stack.clear();
            self.stack.push(seed);
            while let Some(c) = self.stack.pop() {
                self.cluster.push(c);
                let (x, y) = ((c as i64) % w, (c as i64) / w);
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (nx, ny) = (x + dx, y + dy);
                        if (dx == 0 && dy == 0) || nx < 0 || ny < 0 || nx >= w || ny >= h {
                            continue;
                        }
                        let j = (ny * w + nx) as usize;
                        if self.is_frontier[j] && self.visit_stamp[j] != stamp {
                            self.visit_stamp[j] = stamp;
                            self.stack.push(j as u32);
                        }
                    }
                }
            }
            if self.cluster.len() < min_cells {
                continue;
            }
            self.cluster.sort_unstable();
            let frontier = self.describe_cluster(grid);
            self.frontiers.push(frontier);
        }
    }

    fn describe_cluster(&mut self, grid: &OccupancyGrid) -> Frontier {
        let g = grid.geometry;
        let mut sum = Vec2::ZERO;
        let mut bounds = CellRect::new(u32::MAX, u32::MAX, 0, 0);
        for &c in &self.cluster {
            let (x, y) = g.coords(c as usize);
            sum += g.cell_center(x, y);
            bounds = CellRect::new(
                bounds.x_min.min(x),
                bounds.y_min.min(y),
                bounds.x_max.max(x + 1),
                bounds.y_max.max(y + 1),
            );
        }
        let centroid_m = sum / self.cluster.len() as Real;
        self.by_distance.clear();
        self.by_distance.extend(self.cluster.iter().map(|&c| {
            let (x, y) = g.coords(c as usize);
            ((g.cell_center(x, y) - centroid_m).length_squared(), c)
        }));
        self.by_distance
            .sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let clearance_cells = (self.config.goal_clearance_m / g.cell_m).ceil() as i64;
        let goal = self
            .by_distance
            .iter()
            .take(self.config.max_goal_candidates as usize)
            .find(|(_, c)| has_clearance(grid, *c as usize, clearance_cells))
            .map(|(_, c)| (*c, true))
            .unwrap_or((self.by_distance[0].1, false));
        let goal_cell = g.coords(goal.0 as usize);
        let cells_start = self.cluster_cells.len() as u32;
        self.cluster_cells.extend_from_slice(&self.cluster);
        Frontier {
            size_cells: self.cluster.len() as u32,
            centroid_m,
            goal_cell,
            goal_m: g.cell_center(goal_cell.0, goal_cell.1),
            goal_has_clearance: goal.1,
            bounds,
            first_cell: self.cluster[0],
            cells_start,
            cells_end: self.cluster_cells.len() as u32,
        }
    }

    /// The index of the frontier with a cell centre nearest to `point_m` within `max_m`, and
    /// that distance; ties go to the lower index.
    pub fn nearest_frontier(&self, point_m: Vec2, max_m: Real) -> Option<(usize, Real)> {
        let g = self.geometry?;
        let p = g.world_to_grid(point_m);
        let reach = max_m / g.cell_m + 1.0;
        let mut best: Option<(usize, Real)> = None;
        for (k, f) in self.frontiers.iter().enumerate() {
            let b = f.bounds;
            if p.x + reach < b.x_min as Real
                || p.x - reach > b.x_max as Real
                || p.y + reach < b.y_min as Real
                || p.y - reach > b.y_max as Real
            {
                continue;
            }
            for &c in self.cells_of(f) {
                let (x, y) = g.coords(c as usize);
                let d = (g.cell_center(x, y) - point_m).length();
                if d <= max_m && best.is_none_or(|(_, bd)| d < bd) {
                    best = Some((k, d));
                }
            }
        }
        best
    }
}

/// True when `(x, y)` is free and has an unknown neighbour inside the grid.
#[inline]
pub fn is_frontier_cell(grid: &OccupancyGrid, x: u32, y: u32, unknown_8_adjacent: bool) -> bool {
    let g = &grid.geometry;
    if grid.cells[g.index(x, y)] != Occupancy::Free {
        return false;
    }
    let (x, y) = (x as i64, y as i64);
    let unknown = |nx: i64, ny: i64| {
        g.contains(nx, ny) && grid.cells[g.index(nx as u32, ny as u32)] == Occupancy::Unknown
    };
    if unknown(x - 1, y) || unknown(x + 1, y) || unknown(x, y - 1) || unknown(x, y + 1) {
        return true;
    }
    unknown_8_adjacent
        && (unknown(x - 1, y - 1)
            || unknown(x + 1, y - 1)
            || unknown(x - 1, y + 1)
            || unknown(x + 1, y + 1))
}

/// True when no occupied cell lies within `radius_cells` (Euclidean, in cells) of the cell.
fn has_clearance(grid: &OccupancyGrid, cell_index: usize, radius_cells: i64) -> bool {
    let g = &grid.geometry;
    let (x, y) = g.coords(cell_index);
    let (x, y) = (x as i64, y as i64);
    let r2 = radius_cells * radius_cells;
    for dy in -radius_cells..=radius_cells {
        for dx in -radius_cells..=radius_cells {
            if dx * dx + dy * dy <= r2 && grid.get(x + dx, y + dy) == Occupancy::Occupied {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use rove_engine::rng::RngStream;

    fn grid(w: u32, h: u32, fill: Occupancy) -> OccupancyGrid {
        OccupancyGrid::filled(GridGeometry::new(Vec2::new(-1.0, -1.0), 0.05, w, h), fill)
    }

    #[test]
    fn a_free_room_with_unknown_beyond_one_side() {
        let mut map = grid(60, 40, Occupancy::Unknown);
        for y in 5..35 {
            for x in 5..40 {
                map.set(x, y, Occupancy::Free);
            }
        }
        // Walls on three sides; the right side (x = 39) borders unknown.
        for y in 4..36 {
            map.set(4, y, Occupancy::Occupied);
        }
        for x in 4..40 {
            map.set(x, 4, Occupancy::Occupied);
            map.set(x, 35, Occupancy::Occupied);
        }
        let mut frontiers = FrontierMap::new(FrontierConfig::default());
        frontiers.update(&map, None);
        assert_eq!(
            frontiers.frontiers().len(),
            1,
            "one frontier: the open right side"
        );
        let f = &frontiers.frontiers()[0];
        assert_eq!(f.size_cells, 30, "rows 5..35 of column 39");
        assert_eq!(f.bounds, CellRect::new(39, 5, 40, 35));
        assert!(f.goal_has_clearance);
        assert_eq!(f.goal_cell.0, 39);
        assert!(
            (f.goal_m - f.centroid_m).length() < 0.06,
            "goal next to the centroid: {f:?}"
        );
        assert_eq!(
            frontiers
                .nearest_frontier(f.goal_m + Vec2::new(0.2, 0.0), 0.3)
                .map(|n| n.0),
            Some(0)
        );
    }

    #[test]
    fn small_clusters_are_dropped() {
        let mut map = grid(30, 30, Occupancy::Free);
        map.set(10, 10, Occupancy::Unknown); // four frontier cells around it, 0.2 m < 0.3 m
        let mut frontiers = FrontierMap::new(FrontierConfig::default());
        frontiers.update(&map, None);
        assert_eq!(frontiers.frontier_cells().len(), 4);
        assert!(
            frontiers.frontiers().is_empty(),
            "a 4-cell cluster is below 0.3 m of 0.05 m cells"
        );
        frontiers.config.unknown_8_adjacent = true;
        frontiers.update(&map, None);
        assert_eq!(
            frontiers.frontiers().len(),
            1,
            "with 8-adjacency the ring has 8 cells"
        );
        assert_eq!(frontiers.frontiers()[0].size_cells, 8);
    }

    #[test]
    fn incremental_equals_full_on_random_edits() {
        let mut rng = RngStream::from_seed(42);
        let mut map = grid(80, 60, Occupancy::Unknown);
        let mut incremental = FrontierMap::new(FrontierConfig {
            dirty_margin_cells: 0,
            ..Default::default()
        });
        incremental.update(&map, None);
        let mut full = FrontierMap::new(FrontierConfig::default());
        for step in 0..200 {
            // A random rectangle set to random cells: a stand-in for one scan's update.
            let x0 = (rng.uniform() * 80.0) as u32;
            let y0 = (rng.uniform() * 60.0) as u32;
            let x1 = (x0 + 1 + (rng.uniform() * 15.0) as u32).min(80);
            let y1 = (y0 + 1 + (rng.uniform() * 15.0) as u32).min(60);
            for y in y0..y1 {
                for x in x0..x1 {
                    let r = rng.uniform();
                    let v = if r < 0.7 {
                        Occupancy::Free
                    } else if r < 0.85 {
                        Occupancy::Occupied
                    } else {
                        Occupancy::Unknown
                    };
                    map.set(x as i64, y as i64, v);
                }
            }
            incremental.update(&map, Some(CellRect::new(x0, y0, x1, y1)));
            full.recompute_all(&map);
            assert_eq!(
                incremental.frontier_cells(),
                full.frontier_cells(),
                "frontier cells after edit {step}"
            );
            assert_eq!(
                incremental.frontiers(),
                full.frontiers(),
                "frontiers after edit {step}"
            );
        }
        assert!(!full.frontiers().is_empty(), "the test produced frontiers");
        let firsts: Vec<u32> = full.frontiers().iter().map(|f| f.first_cell).collect();
        assert!(
            firsts.windows(2).all(|w| w[0] < w[1]),
            "sorted by first cell"
        );
    }
}
