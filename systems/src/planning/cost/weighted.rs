//! The weighted search: [`CostPlanner`], A* on a [`CostGrid`] with fixed-point step costs and a
//! bucket queue (Jump Point Search when the cost weight is 0), taking and returning world
//! coordinates ([`WorldPath`], [`PathStats`]).

use super::cost_values::INSCRIBED;
use super::shortcut::shortcut_waypoints;
use super::{COST_SCALE, CostConfig, CostGrid, DIAGONAL_FLOOR};
use crate::planning::grid::Cell;
use crate::planning::nodes::NO_PARENT;
use crate::planning::{Endpoint, NoPathReason, PlanError, SearchStats};
use crate::planning::{GridPlanner, JumpPointSearch};
use rove_engine::grid::OccupancyGrid;
use rove_engine::math::{Real, Vec2};

/// What a world-coordinate query found, besides the points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathStats {
    /// Length of the returned polyline, metres.
    pub length_m: Real,
    /// The optimal weighted cost of the cell path, in cells (straight step 1 at zero cost).
    pub cost: f64,
    /// Cells of the optimal cell path, start and goal included.
    pub cells: u32,
    /// Nodes expanded.
    pub expanded: u32,
}

/// A planned path in world coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldPath {
    /// The polyline: the start point, waypoints at cell centres, the goal point (a query whose
    /// start and goal share a cell has the two points). Metres, world frame.
    pub points_in_world: Vec<Vec2>,
    /// Statistics.
    pub stats: PathStats,
}

/// Weighted A* on a [`CostGrid`] with world-coordinate queries and line-of-sight shortcutting.
/// Holds its search buffers (and a cost grid for [`CostPlanner::plan_on_occupancy`]) between
/// queries: a query allocates nothing once they have grown.
#[derive(Clone, Debug, Default)]
pub struct CostPlanner {
    nodes: CostNodes,
    open: BucketQueue,
    jps: JumpPointSearch,
    cells: Vec<Cell>,
    own_grid: Option<CostGrid>,
}

impl CostPlanner {
    /// A planner with empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Plans from `start_in_world` to `goal_in_world` (metres) and writes the polyline (see
    /// [`WorldPath::points_in_world`]) into `points_in_world` (cleared first).
    pub fn plan_into(
        &mut self,
        grid: &CostGrid,
        start_in_world: Vec2,
        goal_in_world: Vec2,
        points_in_world: &mut Vec<Vec2>,
    ) -> Result<PathStats, PlanError> {
        points_in_world.clear();
        let cell_of = |which: Endpoint, point: Vec2| {
            grid.geometry
                .cell_of(point)
                .filter(|_| point.is_finite())
                .ok_or(PlanError::OutsideMap {
                    which,
                    x_m: point.x,
                    y_m: point.y,
                })
        };
        let start = cell_of(Endpoint::Start, start_in_world)?;
        let goal = cell_of(Endpoint::Goal, goal_in_world)?;
        let mut cells = std::mem::take(&mut self.cells);
        let result = self.plan_cells_into(grid, start, goal, &mut cells);
        let outcome = result.map(|search| {
            let geometry = grid.geometry;
            points_in_world.push(start_in_world);
            let mut emit = |cell: Cell| points_in_world.push(geometry.cell_center(cell.0, cell.1));
            if grid.config.shortcut {
                shortcut_waypoints(grid, &cells, &mut emit);
            } else {
                cells
                    .iter()
                    .skip(1)
                    .take(cells.len().saturating_sub(2))
                    .for_each(|&c| emit(c));
            }
            points_in_world.push(goal_in_world);
            let length_m = points_in_world
                .windows(2)
                .map(|p| p[0].distance(p[1]))
                .sum();
            PathStats {
                length_m,
                cost: search.length,
                cells: cells.len() as u32,
                expanded: search.expanded,
            }
        });
        self.cells = cells;
        outcome
    }

    /// [`CostPlanner::plan_into`] returning a new [`WorldPath`].
    pub fn plan(
        &mut self,
        grid: &CostGrid,
        start_in_world: Vec2,
        goal_in_world: Vec2,
    ) -> Result<WorldPath, PlanError> {
        let mut points_in_world = Vec::new();
        let stats = self.plan_into(grid, start_in_world, goal_in_world, &mut points_in_world)?;
        Ok(WorldPath {
            points_in_world,
            stats,
        })
    }

    /// Builds (or rebuilds, reusing buffers) the planner's own cost grid from `map` and plans on
    /// it. Convenient for one-off queries; when the map changes less often than it is queried,
    /// build a [`CostGrid`] once and call [`CostPlanner::plan`] instead.
    pub fn plan_on_occupancy(
        &mut self,
        map: &OccupancyGrid,
        config: &CostConfig,
        start_in_world: Vec2,
        goal_in_world: Vec2,
    ) -> Result<WorldPath, PlanError> {
        let grid = match self.own_grid.take() {
            Some(mut grid) => {
                grid.rebuild(map, config);
                grid
            }
            None => CostGrid::build(map, config),
        };
        let result = self.plan(&grid, start_in_world, goal_in_world);
        self.own_grid = Some(grid);
        result
    }

    /// The optimal weighted cell path from `start` to `goal` (cells of the occupancy grid, row 0
    /// at the bottom), every cell inclusive, into `path`. `SearchStats::length` is the weighted
    /// cost in cells.
    pub fn plan_cells_into(
        &mut self,
        grid: &CostGrid,
        start: Cell,
        goal: Cell,
        path: &mut Vec<Cell>,
    ) -> Result<SearchStats, PlanError> {
        path.clear();
        let geometry = grid.geometry;
        for (which, cell) in [(Endpoint::Start, start), (Endpoint::Goal, goal)] {
            if cell.0 >= geometry.width || cell.1 >= geometry.height {
                return Err(PlanError::OutOfGrid {
                    which,
                    x: cell.0,
                    y: cell.1,
                    width: geometry.width,
                    height: geometry.height,
                });
            }
        }
        if !grid.is_passable(start.0 as i64, start.1 as i64) {
            return Err(PlanError::NoPath(NoPathReason::StartBlocked));
        }
        if !grid.is_passable(goal.0 as i64, goal.1 as i64) {
            return Err(PlanError::NoPath(NoPathReason::GoalBlocked));
        }
        if let Some(uniform) = &grid.uniform {
            return self.jps.plan_into(uniform, start, goal, path);
        }
        let stride = grid.stride;
        let costs = &grid.costs[..];
        let node_of = |c: Cell| (c.1 as usize + 1) * stride + c.0 as usize + 1;
        let (start_node, goal_node) = (node_of(start), node_of(goal));
        let (gx, gy) = (goal.0 as i64 + 1, goal.1 as i64 + 1);
        let heuristic = |x: i64, y: i64| -> u32 {
            let dx = x.abs_diff(gx) as u32;
            let dy = y.abs_diff(gy) as u32;
            let (lo, hi) = if dx < dy { (dx, dy) } else { (dy, dx) };
            hi * COST_SCALE + lo * (DIAGONAL_FLOOR - COST_SCALE)
        };
        self.nodes.begin(costs.len());
        self.open.reset(
            grid.max_step_fp as usize * 2 + 2,
            heuristic(start.0 as i64 + 1, start.1 as i64 + 1),
        );
        self.nodes.set(start_node as u32, 0, NO_PARENT);
        self.open.push(self.open.current, start_node as u32, 0);
        let s = stride as isize;
        // (offset, dx, dy) of the straight neighbours, then the diagonal ones with their sides.
        let straight = [(1isize, 1i64, 0i64), (-1, -1, 0), (s, 0, 1), (-s, 0, -1)];
        let diagonal = [
            (1isize, s, 1i64, 1i64),
            (-1, s, -1, 1),
            (1, -s, 1, -1),
            (-1, -s, -1, -1),
        ];
        let mut expanded = 0u32;
        while let Some((node32, g)) = self.open.pop() {
            if g > self.nodes.g(node32) {
                continue; // stale entry
            }
            let node = node32 as usize;
            if node == goal_node {
                reconstruct_cells(stride, &self.nodes, goal_node as u32, path);
                return Ok(SearchStats {
                    length: g as f64 / COST_SCALE as f64,
                    expanded,
                });
            }
            expanded += 1;
            let (x, y) = ((node % stride) as i64, (node / stride) as i64);
            for &(d, dx, dy) in &straight {
                let n = node.wrapping_add_signed(d);
                let c = costs[n];
                if c < INSCRIBED {
                    let g_next = g.saturating_add(grid.straight_fp[c as usize]);
                    self.relax(n as u32, g_next, node32, heuristic(x + dx, y + dy));
                }
            }
            for &(ox, oy, dx, dy) in &diagonal {
                let n = node.wrapping_add_signed(ox + oy);
                let c = costs[n];
                if c < INSCRIBED
                    && costs[node.wrapping_add_signed(ox)] < INSCRIBED
                    && costs[node.wrapping_add_signed(oy)] < INSCRIBED
                {
                    let g_next = g.saturating_add(grid.diagonal_fp[c as usize]);
                    self.relax(n as u32, g_next, node32, heuristic(x + dx, y + dy));
                }
            }
        }
        Err(PlanError::NoPath(NoPathReason::Unreachable))
    }

    #[inline(always)]
    fn relax(&mut self, n: u32, g: u32, parent: u32, h: u32) {
        if g < self.nodes.g(n) {
            self.nodes.set(n, g, parent);
            self.open.push(g as u64 + h as u64, n, g);
        }
    }
}

/// Per-node `g` (fixed point) and parent in one record, valid where `stamp == generation`.
#[derive(Clone, Copy, Debug, Default)]
struct NodeRecord {
    stamp: u32,
    g: u32,
    parent: u32,
}

#[derive(Clone, Debug, Default)]
struct CostNodes {
    records: Vec<NodeRecord>,
    generation: u32,
}

impl CostNodes {
    fn begin(&mut self, node_count: usize) {
        if self.records.len() != node_count {
            self.records.clear();
            self.records.resize(node_count, NodeRecord::default());
            self.generation = 0;
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.records.fill(NodeRecord::default());
            self.generation = 1;
        }
    }

    #[inline(always)]
    fn g(&self, node: u32) -> u32 {
        let r = &self.records[node as usize];
        if r.stamp == self.generation {
            r.g
        } else {
            u32::MAX
        }
    }

    #[inline(always)]
    fn set(&mut self, node: u32, g: u32, parent: u32) {
        self.records[node as usize] = NodeRecord {
            stamp: self.generation,
            g,
            parent,
        };
    }

    #[inline(always)]
    fn parent(&self, node: u32) -> u32 {
        self.records[node as usize].parent
    }
}

/// A bucket queue (Dial) on integer `f`: a ring of buckets covering `[current, current + span]`,
/// which holds every open `f` because the heuristic is consistent and steps are bounded, plus a
/// bitmap of non-empty buckets to skip empty ones 64 at a time. Buckets are LIFO, which breaks
/// ties towards the most recently reached (deeper) nodes.
#[derive(Clone, Debug, Default)]
struct BucketQueue {
    buckets: Vec<Vec<(u32, u32)>>,
    occupied: Vec<u64>,
    mask: usize,
    current: u64,
    len: usize,
}

impl BucketQueue {
    fn reset(&mut self, span: usize, first_f: u32) {
        let size = (span + 1).next_power_of_two().max(64);
        if self.buckets.len() != size {
            self.buckets = (0..size).map(|_| Vec::new()).collect();
            self.occupied = vec![0; size / 64];
        } else {
            for (w, word) in self.occupied.iter_mut().enumerate() {
                let mut bits = *word;
                while bits != 0 {
                    self.buckets[w * 64 + bits.trailing_zeros() as usize].clear();
                    bits &= bits - 1;
                }
                *word = 0;
            }
        }
        self.mask = size - 1;
        self.current = first_f as u64;
        self.len = 0;
    }

    #[inline(always)]
    fn push(&mut self, f: u64, node: u32, g: u32) {
        debug_assert!(
            f >= self.current && f - self.current <= self.mask as u64,
            "f outside the ring"
        );
        let b = f as usize & self.mask;
        self.buckets[b].push((node, g));
        self.occupied[b / 64] |= 1u64 << (b % 64);
        self.len += 1;
    }

    #[inline(always)]
    fn pop(&mut self) -> Option<(u32, u32)> {
        if self.len == 0 {
            return None;
        }
        loop {
            let b = self.current as usize & self.mask;
            if let Some(entry) = self.buckets[b].pop() {
                if self.buckets[b].is_empty() {
                    self.occupied[b / 64] &= !(1u64 << (b % 64));
                }
                self.len -= 1;
                return Some(entry);
            }
            // Skip to the next non-empty bucket (one exists: len > 0).
            let words = self.occupied.len();
            let mut w = b / 64;
            let mut bits = self.occupied[w] & (!0u64).checked_shl((b % 64) as u32 + 1).unwrap_or(0);
            let mut skipped = 0usize;
            while bits == 0 {
                w = (w + 1) % words;
                skipped += 1;
                bits = self.occupied[w];
            }
            let next = w * 64 + bits.trailing_zeros() as usize;
            let distance = if skipped == 0 || next > b {
                next - b
            } else {
                next + self.mask + 1 - b
            };
            self.current += distance as u64;
        }
    }
}

/// Writes the cells from the start to `goal_node` (all adjacent) into `path`.
fn reconstruct_cells(stride: usize, nodes: &CostNodes, goal_node: u32, path: &mut Vec<Cell>) {
    path.clear();
    let mut node = goal_node;
    while node != NO_PARENT {
        let n = node as usize;
        path.push(((n % stride) as u32 - 1, (n / stride) as u32 - 1));
        node = nodes.parent(node);
    }
    path.reverse();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::cost::InflationConfig;
    use crate::planning::cost::test_support::open_map;
    use crate::planning::test_support::SplitMix64;
    use rove_engine::grid::Occupancy;

    /// Brute-force weighted Dijkstra with the planner's rules, for optimality checks.
    fn dijkstra_cost(grid: &CostGrid, start: Cell, goal: Cell) -> Option<f64> {
        let g = grid.geometry();
        let (w, h) = (g.width as i64, g.height as i64);
        let n = (w * h) as usize;
        let mut dist = vec![f64::INFINITY; n];
        let mut done = vec![false; n];
        dist[(start.1 as i64 * w + start.0 as i64) as usize] = 0.0;
        loop {
            let (best, best_d) = (0..n)
                .filter(|&i| !done[i])
                .map(|i| (i, dist[i]))
                .min_by(|a, b| a.1.total_cmp(&b.1))?;
            if !best_d.is_finite() {
                return None;
            }
            done[best] = true;
            let (x, y) = (best as i64 % w, best as i64 / w);
            if (x as u32, y as u32) == goal {
                return Some(best_d);
            }
            for dy in -1..=1i64 {
                for dx in -1..=1i64 {
                    if (dx, dy) == (0, 0) || !grid.is_passable(x + dx, y + dy) {
                        continue;
                    }
                    let c = grid.cost(x + dx, y + dy) as usize;
                    let mut step = grid.straight_fp[c] as f64 / COST_SCALE as f64;
                    if dx != 0 && dy != 0 {
                        if !grid.is_passable(x + dx, y) || !grid.is_passable(x, y + dy) {
                            continue;
                        }
                        step = grid.diagonal_fp[c] as f64 / COST_SCALE as f64;
                    }
                    let j = ((y + dy) * w + x + dx) as usize;
                    dist[j] = dist[j].min(best_d + step);
                }
            }
        }
    }
    #[test]
    fn weighted_search_is_optimal_on_random_maps() {
        let mut planner = CostPlanner::new();
        let mut path = Vec::new();
        for seed in 0..40u64 {
            let mut rng = SplitMix64(seed + 77);
            let (w, h) = (8 + rng.below(16), 8 + rng.below(16));
            let mut map = open_map(w, h, 0.1);
            for _ in 0..rng.below(6) {
                map.set(
                    rng.below(w) as i64,
                    rng.below(h) as i64,
                    Occupancy::Occupied,
                );
            }
            let config = CostConfig {
                inflation: InflationConfig {
                    inscribed_radius_m: 0.1,
                    inflation_radius_m: 0.6,
                    cost_scaling_factor: 4.0,
                },
                ..CostConfig::default()
            };
            let grid = CostGrid::build(&map, &config);
            for _ in 0..5 {
                let start = (rng.below(w), rng.below(h));
                let goal = (rng.below(w), rng.below(h));
                let expected = if grid.is_passable(start.0 as i64, start.1 as i64)
                    && grid.is_passable(goal.0 as i64, goal.1 as i64)
                {
                    dijkstra_cost(&grid, start, goal)
                } else {
                    None
                };
                match planner.plan_cells_into(&grid, start, goal, &mut path) {
                    Ok(stats) => {
                        let d = expected.expect("planner found a path Dijkstra did not");
                        assert!(
                            (stats.length - d).abs() < 1e-9,
                            "seed {seed}: {} vs {d}",
                            stats.length
                        );
                        assert_eq!((path[0], *path.last().expect("non-empty")), (start, goal));
                    }
                    Err(err) => assert!(
                        expected.is_none(),
                        "seed {seed}: {err}, Dijkstra {expected:?}"
                    ),
                }
            }
        }
    }
    #[test]
    fn zero_cost_weight_runs_jps_and_stays_optimal() {
        let mut planner = CostPlanner::new();
        let mut path = Vec::new();
        for seed in 0..30u64 {
            let mut rng = SplitMix64(seed + 500);
            let (w, h) = (10 + rng.below(20), 10 + rng.below(20));
            let mut map = open_map(w, h, 0.1);
            for _ in 0..rng.below(10) {
                map.set(
                    rng.below(w) as i64,
                    rng.below(h) as i64,
                    Occupancy::Occupied,
                );
            }
            let config = CostConfig {
                cost_weight: 0.0,
                inflation: InflationConfig {
                    inscribed_radius_m: 0.1,
                    inflation_radius_m: 0.5,
                    cost_scaling_factor: 3.0,
                },
                ..CostConfig::default()
            };
            let grid = CostGrid::build(&map, &config);
            assert!(grid.uniform.is_some());
            for _ in 0..5 {
                let start = (rng.below(w), rng.below(h));
                let goal = (rng.below(w), rng.below(h));
                let ends_free = grid.is_passable(start.0 as i64, start.1 as i64)
                    && grid.is_passable(goal.0 as i64, goal.1 as i64);
                let expected = if ends_free {
                    dijkstra_cost(&grid, start, goal)
                } else {
                    None
                };
                match planner.plan_cells_into(&grid, start, goal, &mut path) {
                    // The reference's fixed-point diagonal (1.414) is slightly below sqrt(2).
                    Ok(stats) => {
                        let d = expected.expect("a path Dijkstra did not find");
                        assert!(
                            (stats.length - d).abs() < 1e-3 * d.max(1.0),
                            "seed {seed}: {} vs {d}",
                            stats.length
                        );
                    }
                    Err(err) => assert!(
                        expected.is_none(),
                        "seed {seed}: {err}, Dijkstra {expected:?}"
                    ),
                }
            }
        }
    }

    #[test]
    fn world_errors_are_typed() {
        let mut map = open_map(20, 20, 0.1);
        map.set(5, 5, Occupancy::Occupied);
        let grid = CostGrid::build(&map, &CostConfig::default());
        let mut planner = CostPlanner::new();
        let inside = Vec2::new(1.55, 1.55);
        assert!(matches!(
            planner.plan(&grid, Vec2::new(-0.1, 0.5), inside),
            Err(PlanError::OutsideMap {
                which: Endpoint::Start,
                ..
            })
        ));
        assert!(matches!(
            planner.plan(&grid, inside, Vec2::new(f32::NAN, 0.5)),
            Err(PlanError::OutsideMap {
                which: Endpoint::Goal,
                ..
            })
        ));
        assert_eq!(
            planner
                .plan(&grid, Vec2::new(0.55, 0.55), inside)
                .unwrap_err(),
            PlanError::NoPath(NoPathReason::StartBlocked)
        );
        assert_eq!(
            planner
                .plan(&grid, inside, Vec2::new(0.6, 0.5))
                .unwrap_err(),
            PlanError::NoPath(NoPathReason::GoalBlocked)
        );
        let same = planner
            .plan(&grid, inside, inside + Vec2::splat(0.01))
            .expect("same cell");
        assert_eq!(same.points_in_world.len(), 2);
    }
}
