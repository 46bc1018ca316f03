//! Grid A* path planning (F = G + H): 8-connected, no corner cutting, octile heuristic.
//!
//! The pieces, each a plain struct with no ECS in it:
//! - [`SearchGrid`]: a padded, blocked-border byte grid plus bit-packed rows and columns, built once
//!   per map, so searches need no bounds checks and straight jumps scan 64 cells per step.
//! - [`JumpPointSearch`]: optimal Jump Point Search for the no-corner-cutting rule (unit / sqrt(2)
//!   costs): the fast planner for binary maps (Moving AI benchmarks, thresholded maps).
//! - [`GridAstar`]: plain optimal A* on the same grid, the reference implementation.
//! - [`CostGrid`] + [`CostPlanner`]: for SLAM maps and robots: unknown cells configurable,
//!   obstacles inflated by the footprint (Nav2-style decaying cost), weighted A* that is optimal for
//!   the weighted cost, world-coordinate input and output with line-of-sight shortcutting.
//! - [`plan_many`]: many robots' queries in parallel with rayon, results in input order.
//! - [`bench`](mod@bench): the Moving AI scenario harness used by `rove plan-bench` and the benches.
//!
//! Movement rules everywhere: 8-connected, straight step 1 and diagonal step sqrt(2) (times the
//! cell size in metres for the world planner), and a diagonal step needs both side cells free (no
//! corner cutting). Every planner reuses the buffers it holds: a query allocates nothing beyond
//! growing the output path vector the caller passes in.
//!
//! Open lists: JPS and plain A* use a radix heap on `f` quantized to 2^-20 cells (equal keys pop
//! last-in first-out, favouring deeper nodes), so their paths are optimal to about 1e-6 cells and
//! the reported length is the path's exact length; the weighted planner uses fixed-point costs
//! (a zero-cost straight step is 1000) and a bucket queue, optimal for those costs.

pub mod bench;
mod cost;
mod grid;
mod jps;
mod nodes;
mod parallel;
mod search;

pub use cost::{
    CostConfig, CostGrid, CostPlanner, InflationConfig, PathStats, UnknownCells, WorldPath,
    cost_values,
};
pub use grid::{Cell, SearchGrid};
pub use jps::JumpPointSearch;
pub use parallel::{PlanRequest, plan_many};
pub use search::GridAstar;

use thiserror::Error;

/// The square root of two: the cost of a diagonal step in cells.
pub const SQRT_2: f64 = std::f64::consts::SQRT_2;

/// Which end of a query a problem is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Endpoint {
    /// The start.
    Start,
    /// The goal.
    Goal,
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Endpoint::Start => "start",
            Endpoint::Goal => "goal",
        })
    }
}

/// Why a well-formed query has no path.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NoPathReason {
    /// The start cell is blocked (an obstacle, or lethal cost).
    StartBlocked,
    /// The goal cell is blocked (an obstacle, or lethal cost).
    GoalBlocked,
    /// Both ends are free but no path connects them under the movement rules.
    Unreachable,
}

impl std::fmt::Display for NoPathReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            NoPathReason::StartBlocked => "the start cell is blocked",
            NoPathReason::GoalBlocked => "the goal cell is blocked",
            NoPathReason::Unreachable => "the goal is unreachable from the start",
        })
    }
}

/// A failed planning query.
#[derive(Clone, Copy, Debug, PartialEq, Error)]
pub enum PlanError {
    /// The query is well formed but has no path.
    #[error("no path: {0}")]
    NoPath(NoPathReason),
    /// A cell of the query lies outside the grid.
    #[error("{which} cell ({x}, {y}) is outside the {width} x {height} grid")]
    OutOfGrid {
        /// Start or goal.
        which: Endpoint,
        /// Column asked for.
        x: u32,
        /// Row asked for.
        y: u32,
        /// Grid width in cells.
        width: u32,
        /// Grid height in cells.
        height: u32,
    },
    /// A world point of the query lies outside the grid (or is not finite).
    #[error("{which} point ({x_m}, {y_m}) m is outside the map")]
    OutsideMap {
        /// Start or goal.
        which: Endpoint,
        /// World x, metres.
        x_m: f32,
        /// World y, metres.
        y_m: f32,
    },
}

impl PlanError {
    /// The no-path reason, if this is a `NoPath` error.
    pub fn no_path_reason(&self) -> Option<NoPathReason> {
        match self {
            PlanError::NoPath(reason) => Some(*reason),
            _ => None,
        }
    }
}

/// What a grid search found, besides the path itself.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchStats {
    /// Path length in cells (straight 1, diagonal sqrt(2)).
    pub length: f64,
    /// Nodes taken off the open list and expanded.
    pub expanded: u32,
}

/// A planner on a binary [`SearchGrid`] with unit / sqrt(2) costs: [`JumpPointSearch`] or
/// [`GridAstar`]. Both are optimal, so they return paths of equal length.
pub trait GridPlanner {
    /// Plans from `start` to `goal` (cells `(x, y)` of the grid) and writes the path, every cell
    /// from start to goal inclusive with consecutive cells 8-adjacent, into `path` (cleared first).
    /// Allocates nothing once `path` and the planner's buffers have grown to size.
    fn plan_into(
        &mut self,
        grid: &SearchGrid,
        start: Cell,
        goal: Cell,
        path: &mut Vec<Cell>,
    ) -> Result<SearchStats, PlanError>;

    /// [`GridPlanner::plan_into`] returning a new path vector.
    fn plan(
        &mut self,
        grid: &SearchGrid,
        start: Cell,
        goal: Cell,
    ) -> Result<(Vec<Cell>, SearchStats), PlanError> {
        let mut path = Vec::new();
        let stats = self.plan_into(grid, start, goal, &mut path)?;
        Ok((path, stats))
    }

    /// A short name for reports: "jps" or "astar".
    fn name(&self) -> &'static str;
}

/// Octile distance between two cells: `max + (sqrt(2) - 1) * min` of the axis differences.
#[inline]
pub fn octile_distance(a: Cell, b: Cell) -> f64 {
    let dx = a.0.abs_diff(b.0) as f64;
    let dy = a.1.abs_diff(b.1) as f64;
    let (lo, hi) = if dx < dy { (dx, dy) } else { (dy, dx) };
    hi + (SQRT_2 - 1.0) * lo
}

#[cfg(test)]
pub(crate) mod test_support {
    //! A deterministic RNG, random grids and a brute-force Dijkstra for the planners' tests.

    use super::*;

    /// splitmix64: tiny, deterministic, good enough for test grids.
    pub struct SplitMix64(pub u64);

    impl SplitMix64 {
        pub fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }

        /// Uniform in `[0, 1)`.
        pub fn next_f64(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
        }

        /// Uniform in `0..n`.
        pub fn below(&mut self, n: u32) -> u32 {
            (self.next_u64() % n as u64) as u32
        }
    }

    /// A `width x height` grid, each cell blocked with probability `density`.
    pub fn random_grid(rng: &mut SplitMix64, width: u32, height: u32, density: f64) -> SearchGrid {
        let passable: Vec<bool> = (0..width * height)
            .map(|_| rng.next_f64() >= density)
            .collect();
        SearchGrid::from_fn(width, height, |x, y| passable[(y * width + x) as usize])
    }

    /// Grid from ASCII rows, top row first; `#` blocked, anything else free. Returns the grid with
    /// row 0 = the first line (y grows downwards, as in Moving AI).
    pub fn ascii_grid(rows: &[&str]) -> SearchGrid {
        let height = rows.len() as u32;
        let width = rows[0].len() as u32;
        SearchGrid::from_fn(width, height, |x, y| {
            rows[y as usize].as_bytes()[x as usize] != b'#'
        })
    }

    /// Brute-force Dijkstra (array scan, O(V^2)) with the same movement rules; `None` when
    /// unreachable or an end is blocked.
    pub fn dijkstra_length(grid: &SearchGrid, start: Cell, goal: Cell) -> Option<f64> {
        let (w, h) = (grid.width() as i64, grid.height() as i64);
        if !grid.is_free(start.0 as i64, start.1 as i64)
            || !grid.is_free(goal.0 as i64, goal.1 as i64)
        {
            return None;
        }
        let n = (w * h) as usize;
        let mut dist = vec![f64::INFINITY; n];
        let mut done = vec![false; n];
        dist[(start.1 as i64 * w + start.0 as i64) as usize] = 0.0;
        loop {
            let mut best = usize::MAX;
            let mut best_d = f64::INFINITY;
            for i in 0..n {
                if !done[i] && dist[i] < best_d {
                    best_d = dist[i];
                    best = i;
                }
            }
            if best == usize::MAX {
                return None;
            }
            done[best] = true;
            let (x, y) = (best as i64 % w, best as i64 / w);
            if (x as u32, y as u32) == goal {
                return Some(best_d);
            }
            for dy in -1..=1i64 {
                for dx in -1..=1i64 {
                    if (dx, dy) == (0, 0) || !grid.is_free(x + dx, y + dy) {
                        continue;
                    }
                    let step = if dx != 0 && dy != 0 {
                        if !grid.is_free(x + dx, y) || !grid.is_free(x, y + dy) {
                            continue;
                        }
                        SQRT_2
                    } else {
                        1.0
                    };
                    let j = ((y + dy) * w + x + dx) as usize;
                    if best_d + step < dist[j] {
                        dist[j] = best_d + step;
                    }
                }
            }
        }
    }

    /// Checks that `path` runs from `start` to `goal` through free, 8-adjacent cells without
    /// cutting corners, and returns its length.
    pub fn check_path(grid: &SearchGrid, path: &[Cell], start: Cell, goal: Cell) -> f64 {
        assert_eq!(path.first(), Some(&start), "path starts at the start");
        assert_eq!(path.last(), Some(&goal), "path ends at the goal");
        let mut length = 0.0;
        for pair in path.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            let dx = b.0 as i64 - a.0 as i64;
            let dy = b.1 as i64 - a.1 as i64;
            assert!(
                dx.abs() <= 1 && dy.abs() <= 1 && (dx, dy) != (0, 0),
                "{a:?} -> {b:?} not adjacent"
            );
            assert!(grid.is_free(b.0 as i64, b.1 as i64), "{b:?} is blocked");
            if dx != 0 && dy != 0 {
                assert!(
                    grid.is_free(a.0 as i64 + dx, a.1 as i64)
                        && grid.is_free(a.0 as i64, a.1 as i64 + dy),
                    "{a:?} -> {b:?} cuts a corner"
                );
                length += SQRT_2;
            } else {
                length += 1.0;
            }
        }
        length
    }
}
