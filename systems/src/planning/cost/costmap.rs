//! The costmap: a [`CostGrid`] built from an occupancy grid and a [`CostConfig`], obstacles
//! inflated by the robot footprint ([`InflationConfig`], Nav2's decaying cost) through an exact
//! Euclidean distance transform, unknown cells blocked or traversable ([`UnknownCells`]), and the
//! fixed-point step costs the weighted search reads.

use super::{COST_SCALE, DIAGONAL_FLOOR};
use crate::planning::SQRT_2;
use crate::planning::grid::SearchGrid;
use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
use rove_engine::math::Real;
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
    pub(super) geometry: GridGeometry,
    pub(super) config: CostConfig,
    pub(super) stride: usize,
    pub(super) costs: Vec<u8>,
    /// Fixed-point cost of a straight step into a cell of each cost:
    /// `round(1000 * (1 + cost_weight * c / 252))`.
    pub(super) straight_fp: [u32; 256],
    /// The same for a diagonal step: `round(1000 * sqrt(2) * (1 + cost_weight * c / 252))`.
    pub(super) diagonal_fp: [u32; 256],
    /// The largest step cost.
    pub(super) max_step_fp: u32,
    /// Distance-transform scratch, kept for rebuilds.
    scratch: EdtScratch,
    /// With `cost_weight == 0` every passable step costs its length, so Jump Point Search on the
    /// passable cells is optimal for the cost: this is its grid (`None` otherwise).
    pub(super) uniform: Option<SearchGrid>,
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::cost::CostPlanner;
    use crate::planning::cost::test_support::open_map;
    use crate::planning::test_support::SplitMix64;
    use crate::planning::{NoPathReason, PlanError};
    use rove_engine::math::Vec2;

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
}
