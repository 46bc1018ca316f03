//! Planning for robots on SLAM-style maps: a cost grid with the obstacles inflated by the robot's
//! footprint, and a weighted A* on it that takes and returns world coordinates.
//!
//! Costs follow Nav2's inflation layer: an obstacle cell is [`cost_values::LETHAL`], a cell whose
//! centre lies within the inscribed radius of an obstacle cell's centre is
//! [`cost_values::INSCRIBED`] (the robot would collide), and farther out the cost decays as
//! `252 * exp(-k * (d - r_inscribed))` until the inflation radius, beyond which it is 0. Both
//! lethal values are impassable.
//!
//! A step into a cell of cost `c` costs `step_length * (1 + cost_weight * c / 252)`, with
//! `step_length` 1 or sqrt(2) cells, so the plain octile distance is an admissible, consistent
//! heuristic and the search stays optimal for that cost. Costs are fixed point (a zero-cost
//! straight step is 1000), which lets the open list be a bucket queue; with `cost_weight == 0`
//! every passable step costs its length and the planner runs Jump Point Search on the passable
//! cells instead (optimal too, and much faster: the cost-agnostic mode for exploration). The cell path is then shortcut: a
//! straight segment between two of its cells replaces the cells between them only when every
//! cell the segment touches (all of them, corners included) is passable and no costlier than the
//! costliest cell of the part of the path it replaces.

use super::grid::{Cell, SearchGrid};
use super::nodes::NO_PARENT;
use super::{Endpoint, NoPathReason, PlanError, SQRT_2, SearchStats};
use super::{GridPlanner, JumpPointSearch};
use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
use rove_engine::math::{Real, Vec2};
use serde::{Deserialize, Serialize};

/// The cost values of a [`CostGrid`] cell, as in Nav2's costmap.
pub mod cost_values {
    /// No cost.
    pub const FREE: u8 = 0;
    /// The highest passable cost (inflation just outside the inscribed radius).
    pub const MAX_PASSABLE: u8 = 252;
    /// The robot's centre here means a collision: impassable.
    pub const INSCRIBED: u8 = 253;
    /// An obstacle (or a blocked unknown cell, or outside the map): impassable.
    pub const LETHAL: u8 = 254;
}

use cost_values::{INSCRIBED, LETHAL, MAX_PASSABLE};

/// How unknown cells of the map are planned through.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum UnknownCells {
    /// Passable (exploration: plan into unexplored space), at `CostConfig::unknown_cost`.
    Traversable,
    /// Obstacles: lethal, and inflated like occupied cells.
    Blocked,
}

/// The inflation of obstacles by the robot footprint. Defaults are for a Clearpath Husky
/// (0.987 x 0.570 m: inscribed radius 0.285 m, circumscribed radius about 0.567 m).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct InflationConfig {
    /// Radius of the largest circle inside the footprint, metres; a cell centre this close to an
    /// obstacle centre is impassable. Default 0.285 m.
    pub inscribed_radius_m: Real,
    /// Distance from an obstacle beyond which the cost is 0, metres; at least the circumscribed
    /// radius so the corners of the footprint keep away from walls. Default 1.0 m.
    pub inflation_radius_m: Real,
    /// Decay rate `k` of the cost beyond the inscribed radius, 1/metre. Default 3.0 (Nav2's).
    pub cost_scaling_factor: Real,
}

impl Default for InflationConfig {
    fn default() -> Self {
        Self {
            inscribed_radius_m: 0.285,
            inflation_radius_m: 1.0,
            cost_scaling_factor: 3.0,
        }
    }
}

/// The settings of cost-grid planning: how the grid is built and how the planner weighs it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CostConfig {
    /// Unknown cells: traversable or blocked. Default `Traversable` (exploration).
    pub unknown: UnknownCells,
    /// Cost of a traversable unknown cell, `0..=252` (at least its inflation cost). Default 0.
    pub unknown_cost: u8,
    /// Obstacle inflation. Default: the Husky's footprint.
    pub inflation: InflationConfig,
    /// Weight of the cell cost in the step cost `length * (1 + cost_weight * cost / 252)`,
    /// dimensionless, clamped to `0..=100`. Default 2.0. With 0 the planner ignores the cost
    /// (still keeping out of the inscribed zone) and runs Jump Point Search.
    pub cost_weight: f64,
    /// Replace runs of cells with straight segments where safe (see the module docs). Default true.
    pub shortcut: bool,
}

impl Default for CostConfig {
    fn default() -> Self {
        Self {
            unknown: UnknownCells::Traversable,
            unknown_cost: 0,
            inflation: InflationConfig::default(),
            cost_weight: 2.0,
            shortcut: true,
        }
    }
}

/// A padded cost grid built from an [`OccupancyGrid`] and a [`CostConfig`]: cell `(x, y)` of the
/// occupancy grid (row 0 at the bottom) is node `(y + 1) * stride + x + 1`, the border is lethal.
/// Build it once per map update; [`CostGrid::rebuild`] reuses its buffers.
#[derive(Clone, Debug)]
pub struct CostGrid {
    geometry: GridGeometry,
    config: CostConfig,
    stride: usize,
    costs: Vec<u8>,
    /// Fixed-point cost of a straight step into a cell of each cost:
    /// `round(1000 * (1 + cost_weight * c / 252))`.
    straight_fp: [u32; 256],
    /// The same for a diagonal step: `round(1000 * sqrt(2) * (1 + cost_weight * c / 252))`.
    diagonal_fp: [u32; 256],
    /// The largest step cost.
    max_step_fp: u32,
    /// Distance-transform scratch, kept for rebuilds.
    scratch: EdtScratch,
    /// With `cost_weight == 0` every passable step costs its length, so Jump Point Search on the
    /// passable cells is optimal for the cost: this is its grid (`None` otherwise).
    uniform: Option<SearchGrid>,
}

#[derive(Clone, Debug, Default)]
struct EdtScratch {
    squared: Vec<f64>,
    line_in: Vec<f64>,
    line_out: Vec<f64>,
    hull_at: Vec<usize>,
    hull_from: Vec<f64>,
}

/// The largest `cost_weight` used; larger values are clamped (they only grow the bucket queue).
pub const MAX_COST_WEIGHT: f64 = 100.0;

/// "No obstacle" in the distance transform: large, but small enough that sums stay exact enough.
const FAR: f64 = 1e18;

impl CostGrid {
    /// Builds the cost grid of `map` with `config`.
    pub fn build(map: &OccupancyGrid, config: &CostConfig) -> Self {
        let mut grid = Self {
            geometry: map.geometry,
            config: *config,
            stride: 0,
            costs: Vec::new(),
            straight_fp: [COST_SCALE; 256],
            diagonal_fp: [DIAGONAL_FLOOR; 256],
            max_step_fp: DIAGONAL_FLOOR,
            scratch: EdtScratch::default(),
            uniform: None,
        };
        grid.rebuild(map, config);
        grid
    }

    /// Rebuilds in place from a new map (and config), reusing the buffers.
    pub fn rebuild(&mut self, map: &OccupancyGrid, config: &CostConfig) {
        let geometry = map.geometry;
        let (w, h) = (geometry.width as usize, geometry.height as usize);
        self.geometry = geometry;
        self.config = *config;
        self.stride = w + 2;
        self.costs.clear();
        self.costs.resize(self.stride * (h + 2), LETHAL);
        let weight = config.cost_weight.clamp(0.0, MAX_COST_WEIGHT);
        for c in 0..256 {
            let multiplier =
                1.0 + weight * c.min(MAX_PASSABLE as usize) as f64 / MAX_PASSABLE as f64;
            self.straight_fp[c] = (COST_SCALE as f64 * multiplier).round() as u32;
            self.diagonal_fp[c] = (COST_SCALE as f64 * SQRT_2 * multiplier).round() as u32;
        }
        self.max_step_fp = self.diagonal_fp[MAX_PASSABLE as usize];

        let is_obstacle = |cell: Occupancy| match cell {
            Occupancy::Occupied => true,
            Occupancy::Unknown => config.unknown == UnknownCells::Blocked,
            Occupancy::Free => false,
        };
        let s = &mut self.scratch;
        s.squared.clear();
        s.squared.extend(
            map.cells
                .iter()
                .map(|&c| if is_obstacle(c) { 0.0 } else { FAR }),
        );
        squared_distance_transform(s, w, h);

        // Cost by squared distance in cells, tabulated up to the inflation radius.
        let cell_m = geometry.cell_m.max(Real::EPSILON) as f64;
        let inflation = config.inflation;
        let radius_cells = (inflation.inflation_radius_m.max(0.0) as f64 / cell_m).min(4096.0);
        let max_d2 = (radius_cells * radius_cells).floor() as usize;
        let table: Vec<u8> = (0..=max_d2)
            .map(|d2| {
                let d_m = (d2 as f64).sqrt() * cell_m;
                if d2 == 0 {
                    LETHAL
                } else if d_m <= inflation.inscribed_radius_m as f64 {
                    INSCRIBED
                } else {
                    let decay = (-(inflation.cost_scaling_factor as f64)
                        * (d_m - inflation.inscribed_radius_m as f64))
                        .exp();
                    (MAX_PASSABLE as f64 * decay)
                        .round()
                        .clamp(0.0, MAX_PASSABLE as f64) as u8
                }
            })
            .collect();
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let d2 = s.squared[i];
                let mut cost = if d2 == 0.0 {
                    LETHAL
                } else if d2 <= max_d2 as f64 {
                    table[d2 as usize]
                } else {
                    0
                };
                if map.cells[i] == Occupancy::Unknown && cost < INSCRIBED {
                    cost = cost.max(config.unknown_cost.min(MAX_PASSABLE));
                }
                self.costs[(y + 1) * self.stride + x + 1] = cost;
            }
        }
        self.uniform = (weight == 0.0).then(|| {
            let costs = &self.costs;
            let stride = self.stride;
            SearchGrid::from_fn(geometry.width, geometry.height, |x, y| {
                costs[(y as usize + 1) * stride + x as usize + 1] < INSCRIBED
            })
        });
    }

    /// Placement and size (the occupancy grid's).
    pub fn geometry(&self) -> GridGeometry {
        self.geometry
    }

    /// The config the grid was built with; the planner reads its weight and shortcut setting.
    pub fn config(&self) -> &CostConfig {
        &self.config
    }

    /// The cost of cell `(x, y)`; [`cost_values::LETHAL`] outside the grid.
    #[inline]
    pub fn cost(&self, x: i64, y: i64) -> u8 {
        if self.geometry.contains(x, y) {
            self.costs[(y as usize + 1) * self.stride + x as usize + 1]
        } else {
            LETHAL
        }
    }

    /// True when the robot's centre may be in cell `(x, y)`.
    #[inline]
    pub fn is_passable(&self, x: i64, y: i64) -> bool {
        self.cost(x, y) < INSCRIBED
    }
}

/// Exact squared Euclidean distance transform (Felzenszwalb & Huttenlocher 2012), in cells, in
/// place on `s.squared` (0 at obstacles, [`FAR`] elsewhere): columns, then rows.
fn squared_distance_transform(s: &mut EdtScratch, w: usize, h: usize) {
    let n = w.max(h);
    s.line_in.resize(n, 0.0);
    s.line_out.resize(n, 0.0);
    s.hull_at.resize(n, 0);
    s.hull_from.resize(n + 1, 0.0);
    for x in 0..w {
        for y in 0..h {
            s.line_in[y] = s.squared[y * w + x];
        }
        edt_1d(
            &s.line_in[..h],
            &mut s.line_out[..h],
            &mut s.hull_at,
            &mut s.hull_from,
        );
        for y in 0..h {
            s.squared[y * w + x] = s.line_out[y];
        }
    }
    for y in 0..h {
        s.line_in[..w].copy_from_slice(&s.squared[y * w..(y + 1) * w]);
        edt_1d(
            &s.line_in[..w],
            &mut s.line_out[..w],
            &mut s.hull_at,
            &mut s.hull_from,
        );
        s.squared[y * w..(y + 1) * w].copy_from_slice(&s.line_out[..w]);
    }
}

/// One line of the distance transform: `out[q] = min_p (q - p)^2 + f[p]` (lower envelope of
/// parabolas).
fn edt_1d(f: &[f64], out: &mut [f64], hull_at: &mut [usize], hull_from: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0usize;
    hull_at[0] = 0;
    hull_from[0] = f64::NEG_INFINITY;
    hull_from[1] = f64::INFINITY;
    for q in 1..n {
        let qf = q as f64;
        loop {
            let p = hull_at[k];
            let pf = p as f64;
            let s = ((f[q] + qf * qf) - (f[p] + pf * pf)) / (2.0 * qf - 2.0 * pf);
            if s <= hull_from[k] && k > 0 {
                k -= 1;
                continue;
            }
            if s <= hull_from[k] {
                // k == 0: the new parabola dominates from the start.
                hull_at[0] = q;
                hull_from[0] = f64::NEG_INFINITY;
                hull_from[1] = f64::INFINITY;
                break;
            }
            k += 1;
            hull_at[k] = q;
            hull_from[k] = s;
            hull_from[k + 1] = f64::INFINITY;
            break;
        }
    }
    k = 0;
    for (q, value) in out.iter_mut().enumerate() {
        let qf = q as f64;
        while hull_from[k + 1] < qf {
            k += 1;
        }
        let p = hull_at[k] as f64;
        *value = ((qf - p) * (qf - p) + f[hull_at[k]]).min(FAR);
    }
}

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

/// Fixed-point scale of the weighted costs: a straight zero-cost step costs 1000.
pub(crate) const COST_SCALE: u32 = 1000;
/// `floor(1000 * sqrt(2))`: the heuristic's diagonal step, at most any diagonal step's cost.
const DIAGONAL_FLOOR: u32 = 1414;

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

/// Visits every cell a segment between two cell centres touches, in order ("supercover": where
/// the segment passes exactly through a cell corner, both side cells are visited, so a passing
/// segment never cuts a corner). Stops and returns false as soon as `visit` does.
fn walk_segment(from: Cell, to: Cell, mut visit: impl FnMut(i64, i64) -> bool) -> bool {
    let (mut x, mut y) = (from.0 as i64, from.1 as i64);
    let (dx, dy) = (to.0 as i64 - x, to.1 as i64 - y);
    let (nx, ny) = (dx.abs(), dy.abs());
    let (sx, sy) = (dx.signum(), dy.signum());
    if !visit(x, y) {
        return false;
    }
    let (mut ix, mut iy) = (0i64, 0i64);
    while ix < nx || iy < ny {
        let decision = (1 + 2 * ix) * ny - (1 + 2 * iy) * nx;
        if decision == 0 {
            if !visit(x + sx, y) || !visit(x, y + sy) {
                return false;
            }
            x += sx;
            y += sy;
            ix += 1;
            iy += 1;
        } else if decision < 0 {
            x += sx;
            ix += 1;
        } else {
            y += sy;
            iy += 1;
        }
        if !visit(x, y) {
            return false;
        }
    }
    true
}

/// Emits the interior waypoints of the shortcut path (not the first and last cell): greedily, from
/// each anchor the farthest turning point of the cell path reachable by a straight segment that
/// stays on passable cells no costlier than the costliest cell of the path part it replaces.
fn shortcut_waypoints(grid: &CostGrid, cells: &[Cell], emit: &mut impl FnMut(Cell)) {
    if cells.len() < 3 {
        return;
    }
    let cost_of = |c: Cell| grid.cost(c.0 as i64, c.1 as i64);
    let last = cells.len() - 1;
    // The end of the straight (or diagonal) run of cells that starts at `from`.
    let run_end = |from: usize| {
        let mut j = from + 1;
        while j < last && is_straight(cells[j - 1], cells[j], cells[j + 1]) {
            j += 1;
        }
        j
    };
    let mut anchor = 0usize;
    while anchor < last {
        // The first run is the path itself: always taken.
        let mut best = run_end(anchor);
        let mut max_cost = cells[anchor..=best]
            .iter()
            .map(|&c| cost_of(c))
            .max()
            .unwrap_or(0);
        while best < last {
            let j = run_end(best);
            max_cost = cells[best + 1..=j]
                .iter()
                .map(|&c| cost_of(c))
                .fold(max_cost, u8::max);
            let clear = walk_segment(cells[anchor], cells[j], |x, y| {
                let c = grid.cost(x, y);
                c < INSCRIBED && c <= max_cost
            });
            if !clear {
                break;
            }
            best = j;
        }
        if best == last {
            break;
        }
        emit(cells[best]);
        anchor = best;
    }
}

fn is_straight(a: Cell, b: Cell, c: Cell) -> bool {
    let d1 = (b.0 as i64 - a.0 as i64, b.1 as i64 - a.1 as i64);
    let d2 = (c.0 as i64 - b.0 as i64, c.1 as i64 - b.1 as i64);
    d1 == d2
}

#[cfg(test)]
mod tests {
    use super::super::test_support::SplitMix64;
    use super::*;

    fn open_map(width: u32, height: u32, cell_m: f32) -> OccupancyGrid {
        OccupancyGrid::filled(
            GridGeometry::new(Vec2::ZERO, cell_m, width, height),
            Occupancy::Free,
        )
    }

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
    fn inflation_is_lethal_inscribed_then_decays() {
        let mut map = open_map(41, 41, 0.05);
        map.set(20, 20, Occupancy::Occupied);
        let config = CostConfig::default();
        let grid = CostGrid::build(&map, &config);
        assert_eq!(grid.cost(20, 20), cost_values::LETHAL);
        // 5 cells = 0.25 m < 0.285 m inscribed radius: inscribed.
        assert_eq!(grid.cost(25, 20), cost_values::INSCRIBED);
        assert_eq!(
            grid.cost(23, 24),
            cost_values::INSCRIBED,
            "distance 0.25 m diagonally"
        );
        // 6 cells = 0.30 m: just outside, close to 252.
        let near = grid.cost(26, 20);
        let expected = (252.0 * (-3.0f64 * (0.30 - 0.285)).exp()).round() as u8;
        assert_eq!(near, expected);
        // Monotonically decaying outwards, 0 beyond the inflation radius (1.0 m = 20 cells).
        let mut last = near;
        for x in 27..=40 {
            let c = grid.cost(x, 20);
            assert!(c <= last, "cost grows at x {x}: {c} > {last}");
            last = c;
        }
        assert!(grid.cost(40, 20) == 0, "1.0 m away the cost is 0");
        assert_eq!(grid.cost(20, 41), cost_values::LETHAL, "outside is lethal");
    }

    #[test]
    fn distance_transform_is_exact() {
        let mut rng = SplitMix64(7);
        let (w, h) = (37usize, 23usize);
        let obstacles: Vec<bool> = (0..w * h).map(|_| rng.next_f64() < 0.03).collect();
        let mut s = EdtScratch {
            squared: obstacles
                .iter()
                .map(|&o| if o { 0.0 } else { FAR })
                .collect(),
            ..Default::default()
        };
        squared_distance_transform(&mut s, w, h);
        for y in 0..h {
            for x in 0..w {
                let brute = (0..w * h)
                    .filter(|&i| obstacles[i])
                    .map(|i| {
                        let (ox, oy) = (i % w, i / w);
                        ((ox as f64 - x as f64).powi(2) + (oy as f64 - y as f64).powi(2)).min(FAR)
                    })
                    .fold(FAR, f64::min);
                assert_eq!(s.squared[y * w + x], brute, "cell ({x}, {y})");
            }
        }
    }

    #[test]
    fn unknown_cells_follow_the_config() {
        let mut map = open_map(30, 10, 0.1);
        for y in 0..10 {
            map.set(15, y, Occupancy::Unknown);
        }
        let start = Vec2::new(0.55, 0.55);
        let goal = Vec2::new(2.55, 0.55);
        let mut planner = CostPlanner::new();
        let through = planner.plan_on_occupancy(&map, &CostConfig::default(), start, goal);
        assert!(through.is_ok(), "unknown traversable: {through:?}");
        let blocked = CostConfig {
            unknown: UnknownCells::Blocked,
            ..CostConfig::default()
        };
        let err = planner
            .plan_on_occupancy(&map, &blocked, start, goal)
            .unwrap_err();
        assert_eq!(err, PlanError::NoPath(NoPathReason::Unreachable));
        let costly = CostConfig {
            unknown_cost: 200,
            ..CostConfig::default()
        };
        let grid = CostGrid::build(&map, &costly);
        assert_eq!(grid.cost(15, 5), 200);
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
    fn path_keeps_away_from_walls_and_shortcuts_never_cross_obstacles() {
        let mut rng = SplitMix64(99);
        let mut planner = CostPlanner::new();
        let mut planned = 0;
        for _ in 0..20 {
            let mut map = open_map(80, 60, 0.05);
            // Random wall segments.
            for _ in 0..12 {
                let (x, y) = (rng.below(80) as i64, rng.below(60) as i64);
                let horizontal = rng.below(2) == 0;
                for k in 0..15 {
                    if horizontal {
                        map.set(x + k, y, Occupancy::Occupied)
                    } else {
                        map.set(x, y + k, Occupancy::Occupied)
                    }
                }
            }
            let grid = CostGrid::build(&map, &CostConfig::default());
            let free_point = |rng: &mut SplitMix64| {
                (0..1000)
                    .map(|_| (rng.below(80), rng.below(60)))
                    .find(|&(x, y)| grid.is_passable(x as i64, y as i64))
            };
            let (Some(s), Some(g)) = (free_point(&mut rng), free_point(&mut rng)) else {
                continue;
            };
            let (start, goal) = (
                grid.geometry().cell_center(s.0, s.1),
                grid.geometry().cell_center(g.0, g.1),
            );
            let Ok(path) = planner.plan(&grid, start, goal) else {
                continue;
            };
            planned += 1;
            let points = &path.points_in_world;
            assert_eq!(
                (points[0], *points.last().expect("non-empty")),
                (start, goal)
            );
            // Every point of every segment (sampled finely) is passable: inside no inscribed zone.
            for pair in points.windows(2) {
                let steps = (pair[0].distance(pair[1]) / 0.005).ceil() as usize + 1;
                for k in 0..=steps {
                    let p = pair[0].lerp(pair[1], k as f32 / steps as f32);
                    let (x, y) = grid
                        .geometry()
                        .cell_of(p)
                        .expect("path stays inside the map");
                    assert!(
                        grid.is_passable(x as i64, y as i64),
                        "segment {pair:?} crosses cell ({x}, {y})"
                    );
                }
            }
            assert!(path.stats.length_m <= path.stats.cells as f32 * 0.05 * SQRT_2 as f32 + 1e-3);
        }
        assert!(
            planned >= 10,
            "only {planned} of 20 random queries had a path"
        );
    }

    #[test]
    fn shortcut_turns_a_staircase_into_one_segment() {
        let map = open_map(50, 50, 0.1);
        let grid = CostGrid::build(&map, &CostConfig::default());
        let start = grid.geometry().cell_center(2, 3);
        let goal = grid.geometry().cell_center(45, 20);
        let path = CostPlanner::new()
            .plan(&grid, start, goal)
            .expect("open map");
        assert_eq!(path.points_in_world.len(), 2, "{:?}", path.points_in_world);
        assert!((path.stats.length_m - start.distance(goal)).abs() < 1e-4);
        let no_shortcut = CostGrid::build(
            &map,
            &CostConfig {
                shortcut: false,
                ..CostConfig::default()
            },
        );
        let raw = CostPlanner::new()
            .plan(&no_shortcut, start, goal)
            .expect("open map");
        assert_eq!(raw.points_in_world.len() as u32, raw.stats.cells);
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
