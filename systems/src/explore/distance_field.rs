//! Path costs for goal choice: the [`PathCost`] trait, and [`DistanceField`], a Dijkstra
//! distance transform from the robot over the traversable cells of a map.
//!
//! One distance transform gives the cost to every frontier at once, which is why goal choice
//! uses it rather than one A* search per frontier; A* is for the final path only.
//!
//! Distances are integers in tenths of a cell: a straight step costs 10, a diagonal step 14
//! (octile, 1% short of sqrt 2). With integer edge costs no larger than 14 the queue is a
//! circular bucket queue (Dial's algorithm): O(1) per push and pop, no heap.

use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
use rove_engine::math::{Real, Vec2};

/// The 8 neighbours of a cell: the 4 sides first, then the diagonals.
const NEIGHBOUR_OFFSETS: [(i64, i64); 8] = [
    (-1, 0),
    (1, 0),
    (0, -1),
    (0, 1),
    (-1, -1),
    (1, -1),
    (-1, 1),
    (1, 1),
];

/// Path costs from a start to many goals on a map.
pub trait PathCost {
    /// The path cost in metres from `start_m` to each of `goals_m` (world points) on `grid`, in
    /// the order of `goals_m`; `None` where a goal cannot be reached.
    fn cost_to_many(
        &mut self,
        grid: &OccupancyGrid,
        start_m: Vec2,
        goals_m: &[Vec2],
    ) -> Vec<Option<Real>>;
}

impl<F> PathCost for F
where
    F: FnMut(&OccupancyGrid, Vec2, &[Vec2]) -> Vec<Option<Real>>,
{
    fn cost_to_many(
        &mut self,
        grid: &OccupancyGrid,
        start_m: Vec2,
        goals_m: &[Vec2],
    ) -> Vec<Option<Real>> {
        self(grid, start_m, goals_m)
    }
}

/// Settings of the distance transform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DistanceFieldConfig {
    /// Free cells whose centre is closer than this to the centre of an occupied cell are not
    /// traversable, metres. Default 0.3 (about the Husky's inscribed radius, 0.285 m).
    pub inflation_m: Real,
    /// When the start cell is not traversable, the search starts from every traversable cell
    /// within this distance of it (each at its straight-line distance), metres. Default 0.6.
    pub start_search_m: Real,
    /// A goal counts as reached from any reached cell within this distance of it (at the
    /// straight-line distance more), metres. Default 0.3.
    pub goal_tolerance_m: Real,
}

impl Default for DistanceFieldConfig {
    fn default() -> Self {
        Self {
            inflation_m: 0.3,
            start_search_m: 0.6,
            goal_tolerance_m: 0.3,
        }
    }
}

/// Distance of a cell the search did not reach.
pub const UNREACHED: u32 = u32::MAX;
/// Cost of a straight step, tenths of a cell.
pub const STRAIGHT_COST: u32 = 10;
/// Cost of a diagonal step, tenths of a cell.
pub const DIAGONAL_COST: u32 = 14;

/// An 8-connected Dijkstra distance transform from a start point over the traversable cells of
/// a map (free and not within the inflation of an occupied cell; no corner cutting: a
/// diagonal step needs both side cells traversable). Buffers are kept between calls.
#[derive(Clone, Debug, Default)]
pub struct DistanceField {
    /// The settings.
    pub config: DistanceFieldConfig,
    geometry: Option<GridGeometry>,
    traversable: Vec<bool>,
    obstacle_distance: Vec<u32>,
    distance: Vec<u32>,
    buckets: Vec<Vec<u32>>,
    seeds: Vec<(u32, u32)>,
}

impl DistanceField {
    /// An empty field with the given settings.
    pub fn new(config: DistanceFieldConfig) -> Self {
        Self {
            config,
            ..Self::default()
        }
    }

    /// The geometry of the last computed map, if any.
    pub fn geometry(&self) -> Option<&GridGeometry> {
        self.geometry.as_ref()
    }

    /// Distances of the last computation, tenths of a cell, row-major; [`UNREACHED`] where the
    /// search did not reach.
    pub fn distances(&self) -> &[u32] {
        &self.distance
    }

    /// Whether a cell of the last computed map was traversable.
    pub fn is_traversable(&self, cell_index: usize) -> bool {
        self.traversable.get(cell_index).copied().unwrap_or(false)
    }

    /// Computes the distances from `start_m` over `grid`. Returns false when no traversable
    /// cell lies within [`DistanceFieldConfig::start_search_m`] of the start (then nothing is
    /// reached).
    pub fn compute(&mut self, grid: &OccupancyGrid, start_m: Vec2) -> bool {
        let g = grid.geometry;
        self.geometry = Some(g);
        self.update_traversable(grid);
        self.search_from(&g, start_m)
    }

    /// [`Self::compute`] over the map `prepared` was last computed on (`grid`), taking its
    /// traversable cells instead of deriving them again: the robots of a team share one map, so
    /// one obstacle transform serves them all. Falls back to [`Self::compute`] when `prepared`
    /// was computed on another geometry or with another inflation.
    pub fn compute_like(
        &mut self,
        prepared: &DistanceField,
        grid: &OccupancyGrid,
        start_m: Vec2,
    ) -> bool {
        let g = grid.geometry;
        if prepared.geometry != Some(g)
            || prepared.config.inflation_m != self.config.inflation_m
            || prepared.traversable.len() != g.len()
        {
            return self.compute(grid, start_m);
        }
        self.geometry = Some(g);
        self.traversable.clear();
        self.traversable.extend_from_slice(&prepared.traversable);
        self.search_from(&g, start_m)
    }

    /// The search over the traversable cells already marked: distances from `start_m`; false
    /// when no traversable cell is near enough to start from.
    fn search_from(&mut self, g: &GridGeometry, start_m: Vec2) -> bool {
        self.distance.clear();
        self.distance.resize(g.len(), UNREACHED);
        self.collect_seeds(g, start_m);
        if self.seeds.is_empty() {
            return false;
        }
        self.run_dial(g);
        true
    }

    /// Marks the traversable cells: free, and at least the inflation away from occupied cells.
    /// The obstacle distance is a two-pass 10/14 chamfer transform (exact on axes, within 1%
    /// elsewhere), O(cells).
    fn update_traversable(&mut self, grid: &OccupancyGrid) {
        let g = grid.geometry;
        let (w, h) = (g.width as usize, g.height as usize);
        self.traversable.clear();
        self.traversable
            .extend(grid.cells.iter().map(|c| *c == Occupancy::Free));
        let inflation_units = self.config.inflation_m / g.cell_m * STRAIGHT_COST as Real;
        if inflation_units <= 0.0 {
            return;
        }
        let d = &mut self.obstacle_distance;
        d.clear();
        d.extend(grid.cells.iter().map(|c| {
            if *c == Occupancy::Occupied {
                0
            } else {
                UNREACHED / 2
            }
        }));
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let mut best = d[i];
                if x > 0 {
                    best = best.min(d[i - 1] + STRAIGHT_COST);
                }
                if y > 0 {
                    best = best.min(d[i - w] + STRAIGHT_COST);
                    if x > 0 {
                        best = best.min(d[i - w - 1] + DIAGONAL_COST);
                    }
                    if x + 1 < w {
                        best = best.min(d[i - w + 1] + DIAGONAL_COST);
                    }
                }
                d[i] = best;
            }
        }
        for y in (0..h).rev() {
            for x in (0..w).rev() {
                let i = y * w + x;
                let mut best = d[i];
                if x + 1 < w {
                    best = best.min(d[i + 1] + STRAIGHT_COST);
                }
                if y + 1 < h {
                    best = best.min(d[i + w] + STRAIGHT_COST);
                    if x + 1 < w {
                        best = best.min(d[i + w + 1] + DIAGONAL_COST);
                    }
                    if x > 0 {
                        best = best.min(d[i + w - 1] + DIAGONAL_COST);
                    }
                }
                d[i] = best;
            }
        }
        for (t, dist) in self.traversable.iter_mut().zip(d.iter()) {
            if (*dist as Real) < inflation_units {
                *t = false;
            }
        }
    }

    fn collect_seeds(&mut self, g: &GridGeometry, start_m: Vec2) {
        self.seeds.clear();
        let start = g.world_to_grid(start_m);
        let (sx, sy) = (start.x.floor() as i64, start.y.floor() as i64);
        if g.contains(sx, sy) && self.traversable[g.index(sx as u32, sy as u32)] {
            self.seeds.push((g.index(sx as u32, sy as u32) as u32, 0));
            return;
        }
        let r = (self.config.start_search_m / g.cell_m).ceil() as i64;
        let max_d = self.config.start_search_m / g.cell_m;
        for y in sy - r..=sy + r {
            for x in sx - r..=sx + r {
                if !g.contains(x, y) {
                    continue;
                }
                let i = g.index(x as u32, y as u32);
                let d = ((x - sx) as Real).hypot((y - sy) as Real);
                if self.traversable[i] && d <= max_d {
                    self.seeds
                        .push((i as u32, (d * STRAIGHT_COST as Real).round() as u32));
                }
            }
        }
    }

    fn run_dial(&mut self, g: &GridGeometry) {
        let (w, h) = (g.width as usize, g.height as usize);
        let min_seed = self.seeds.iter().map(|s| s.1).min().unwrap_or(0);
        let max_seed = self.seeds.iter().map(|s| s.1).max().unwrap_or(0);
        // Every cost in the queue lies in [d, d + span): the seeds' spread plus one edge.
        let span = (max_seed - min_seed + DIAGONAL_COST + 1).next_power_of_two() as usize;
        if self.buckets.len() < span {
            self.buckets.resize_with(span, Vec::new);
        }
        let mask = self.buckets.len() - 1;
        for b in &mut self.buckets {
            b.clear();
        }
        let mut live = 0usize;
        for &(i, cost) in &self.seeds {
            if cost < self.distance[i as usize] {
                self.distance[i as usize] = cost;
                self.buckets[cost as usize & mask].push(i);
                live += 1;
            }
        }
        let trav = &self.traversable;
        let dist = &mut self.distance;
        let mut d = min_seed;
        while live > 0 {
            let slot = d as usize & mask;
            let mut bucket = std::mem::take(&mut self.buckets[slot]);
            for &cell in &bucket {
                live -= 1;
                let i = cell as usize;
                if dist[i] != d {
                    continue;
                }
                let (x, y) = (i % w, i / w);
                let left = x > 0 && trav[i - 1];
                let right = x + 1 < w && trav[i + 1];
                let down = y > 0 && trav[i - w];
                let up = y + 1 < h && trav[i + w];
                let mut relax = |j: usize, step: u32| {
                    let nd = d + step;
                    if nd < dist[j] {
                        dist[j] = nd;
                        self.buckets[nd as usize & mask].push(j as u32);
                        live += 1;
                    }
                };
                if left {
                    relax(i - 1, STRAIGHT_COST);
                }
                if right {
                    relax(i + 1, STRAIGHT_COST);
                }
                if down {
                    relax(i - w, STRAIGHT_COST);
                    if left && trav[i - w - 1] {
                        relax(i - w - 1, DIAGONAL_COST);
                    }
                    if right && trav[i - w + 1] {
                        relax(i - w + 1, DIAGONAL_COST);
                    }
                }
                if up {
                    relax(i + w, STRAIGHT_COST);
                    if left && trav[i + w - 1] {
                        relax(i + w - 1, DIAGONAL_COST);
                    }
                    if right && trav[i + w + 1] {
                        relax(i + w + 1, DIAGONAL_COST);
                    }
                }
            }
            bucket.clear();
            self.buckets[slot] = bucket;
            d += 1;
        }
    }

    /// The cost in metres to cell `(x, y)` of the last computed map; `None` if not reached.
    pub fn cost_m_at_cell(&self, x: u32, y: u32) -> Option<Real> {
        let g = self.geometry?;
        if !g.contains(x as i64, y as i64) {
            return None;
        }
        let d = self.distance[g.index(x, y)];
        (d != UNREACHED).then(|| d as Real / STRAIGHT_COST as Real * g.cell_m)
    }

    /// The best reached cell for a goal and its cost in tenths of a cell: the goal's own cell,
    /// or a reached cell within the goal tolerance, plus the straight-line distance to the goal.
    fn best_goal_cell(&self, goal_m: Vec2) -> Option<(usize, u32)> {
        let g = self.geometry?;
        let goal = g.world_to_grid(goal_m);
        let (gx, gy) = (goal.x.floor() as i64, goal.y.floor() as i64);
        let r = (self.config.goal_tolerance_m / g.cell_m).floor() as i64;
        let max_d = self.config.goal_tolerance_m / g.cell_m;
        // (cell, total, offset): least total, then the cell nearest the goal.
        let mut best: Option<(usize, u32, u32)> = None;
        for y in gy - r..=gy + r {
            for x in gx - r..=gx + r {
                if !g.contains(x, y) {
                    continue;
                }
                let i = g.index(x as u32, y as u32);
                if self.distance[i] == UNREACHED {
                    continue;
                }
                let off = ((x - gx) as Real).hypot((y - gy) as Real);
                if off > max_d {
                    continue;
                }
                let off_units = (off * STRAIGHT_COST as Real).round() as u32;
                let total = self.distance[i] + off_units;
                if best.is_none_or(|(_, b, b_off)| (total, off_units) < (b, b_off)) {
                    best = Some((i, total, off_units));
                }
            }
        }
        best.map(|(i, total, _)| (i, total))
    }

    /// The cost in metres to a world goal (see [`DistanceFieldConfig::goal_tolerance_m`]);
    /// `None` if the goal was not reached.
    pub fn cost_m_to(&self, goal_m: Vec2) -> Option<Real> {
        let g = self.geometry?;
        self.best_goal_cell(goal_m)
            .map(|(_, d)| d as Real / STRAIGHT_COST as Real * g.cell_m)
    }

    /// The shortest path (cell centres, start first) from the search start to a goal, by
    /// descending the distances; false (and `path` empty) when the goal was not reached. A
    /// fallback for when no planner is at hand; it hugs the inflation boundary like any
    /// grid-Dijkstra path.
    pub fn extract_path(&self, goal_m: Vec2, path: &mut Vec<Vec2>) -> bool {
        path.clear();
        let (Some(g), Some((mut i, _))) = (self.geometry, self.best_goal_cell(goal_m)) else {
            return false;
        };
        let w = g.width as i64;
        loop {
            let (x, y) = g.coords(i);
            path.push(g.cell_center(x, y));
            let d = self.distance[i];
            let mut next: Option<(usize, u32)> = None;
            for (dx, dy) in NEIGHBOUR_OFFSETS {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                if !g.contains(nx, ny) {
                    continue;
                }
                if dx != 0 && dy != 0 {
                    let side_a = (y as i64 * w + nx) as usize;
                    let side_b = (ny * w + x as i64) as usize;
                    if !self.traversable[side_a] || !self.traversable[side_b] {
                        continue;
                    }
                }
                let j = (ny * w + nx) as usize;
                let nd = self.distance[j];
                if nd < d && next.is_none_or(|(_, b)| nd < b) {
                    next = Some((j, nd));
                }
            }
            match next {
                Some((j, _)) => i = j,
                None => break,
            }
        }
        path.reverse();
        true
    }
}

impl PathCost for DistanceField {
    fn cost_to_many(
        &mut self,
        grid: &OccupancyGrid,
        start_m: Vec2,
        goals_m: &[Vec2],
    ) -> Vec<Option<Real>> {
        self.compute(grid, start_m);
        goals_m.iter().map(|goal| self.cost_m_to(*goal)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn open_grid(w: u32, h: u32) -> OccupancyGrid {
        OccupancyGrid::filled(GridGeometry::new(Vec2::ZERO, 0.1, w, h), Occupancy::Free)
    }

    #[test]
    fn straight_and_diagonal_costs_are_octile() {
        let grid = open_grid(50, 50);
        let mut field = DistanceField::new(DistanceFieldConfig {
            inflation_m: 0.0,
            ..Default::default()
        });
        assert!(field.compute(&grid, Vec2::new(0.05, 0.05)));
        let straight = field.cost_m_at_cell(30, 0).expect("reached");
        assert!(
            (straight - 3.0).abs() < 1e-4,
            "30 straight cells of 0.1 m: {straight}"
        );
        let diagonal = field.cost_m_at_cell(20, 20).expect("reached");
        assert!(
            (diagonal - 2.8).abs() < 1e-4,
            "20 diagonal steps at 1.4 cells: {diagonal}"
        );
    }

    #[test]
    fn walls_block_and_inflation_narrows() {
        // A wall at x = 20 with a gap of 3 cells at y = 10..13.
        let mut grid = open_grid(40, 30);
        for y in 0..30 {
            if !(10..13).contains(&y) {
                grid.set(20, y, Occupancy::Occupied);
            }
        }
        let start = Vec2::new(0.55, 1.15);
        let goal = Vec2::new(3.55, 1.15);
        let mut field = DistanceField::new(DistanceFieldConfig {
            inflation_m: 0.0,
            ..Default::default()
        });
        let costs = field.cost_to_many(&grid, start, &[goal]);
        let cost = costs[0].expect("through the gap");
        assert!(
            (cost - 3.0).abs() < 0.05,
            "straight through the gap: {cost}"
        );
        let mut path = Vec::new();
        assert!(field.extract_path(goal, &mut path));
        assert!(
            (path[0] - start).length() < 0.1 && (path[path.len() - 1] - goal).length() < 0.1,
            "{path:?}"
        );
        for p in &path {
            assert_eq!(
                grid.at_world(*p),
                Occupancy::Free,
                "the path stays in free space"
            );
        }
        // With 0.25 m of inflation the 3-cell gap closes (its middle cell is 0.2 m from the wall cells).
        let mut inflated = DistanceField::new(DistanceFieldConfig {
            inflation_m: 0.25,
            ..Default::default()
        });
        assert_eq!(
            inflated.cost_to_many(&grid, start, &[goal]),
            vec![None],
            "the gap is too narrow"
        );
    }

    #[test]
    fn start_inside_inflation_still_seeds() {
        let mut grid = open_grid(20, 20);
        for x in 0..20 {
            grid.set(x, 0, Occupancy::Occupied);
        }
        let mut field = DistanceField::new(DistanceFieldConfig::default());
        assert!(
            field.compute(&grid, Vec2::new(1.0, 0.15)),
            "seeded from nearby traversable cells"
        );
        assert!(field.cost_m_to(Vec2::new(1.0, 1.5)).is_some());
    }

    #[test]
    fn matches_a_plain_dijkstra_on_random_maps() {
        let mut rng = rove_engine::rng::RngStream::from_seed(7);
        for _ in 0..5 {
            let mut grid = open_grid(40, 35);
            for c in grid.cells.iter_mut() {
                if rng.uniform() < 0.25 {
                    *c = Occupancy::Occupied;
                }
            }
            let g = grid.geometry;
            let mut field = DistanceField::new(DistanceFieldConfig {
                inflation_m: 0.0,
                ..Default::default()
            });
            let start_cell = grid
                .cells
                .iter()
                .position(|c| *c == Occupancy::Free)
                .expect("some free cell");
            let (sx, sy) = g.coords(start_cell);
            field.compute(&grid, g.cell_center(sx, sy));
            // Reference: binary-heap Dijkstra with the same moves.
            let mut reference = vec![UNREACHED; g.len()];
            let mut heap = std::collections::BinaryHeap::new();
            reference[start_cell] = 0;
            heap.push(std::cmp::Reverse((0u32, start_cell)));
            let free = |x: i64, y: i64| g.contains(x, y) && grid.get(x, y) == Occupancy::Free;
            while let Some(std::cmp::Reverse((d, i))) = heap.pop() {
                if d > reference[i] {
                    continue;
                }
                let (x, y) = g.coords(i);
                let (x, y) = (x as i64, y as i64);
                for (dx, dy) in super::NEIGHBOUR_OFFSETS {
                    let diagonal = dx != 0 && dy != 0;
                    if !free(x + dx, y + dy) || (diagonal && (!free(x + dx, y) || !free(x, y + dy)))
                    {
                        continue;
                    }
                    let j = g.index((x + dx) as u32, (y + dy) as u32);
                    let nd = d + if diagonal {
                        DIAGONAL_COST
                    } else {
                        STRAIGHT_COST
                    };
                    if nd < reference[j] {
                        reference[j] = nd;
                        heap.push(std::cmp::Reverse((nd, j)));
                    }
                }
            }
            assert_eq!(
                field.distances(),
                &reference[..],
                "Dial's queue gives Dijkstra's distances"
            );
        }
    }
}
