//! The Moving AI scenario harness: runs every query of a `.scen` file through a planner, checks
//! the lengths against the optimal ones and times each query.

use super::{GridPlanner, SearchGrid};
use rove_engine::formats::movingai::{MovingAiMap, Scenario};
use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
use rove_engine::math::Vec2;
use std::time::Instant;

/// Absolute tolerance on path lengths, in cells.
pub const LENGTH_TOLERANCE: f64 = 1e-4;

/// One query whose length differs from the scenario's optimal length.
#[derive(Clone, Debug, PartialEq)]
pub struct Mismatch {
    /// Index of the query in the scenario list.
    pub query_index: usize,
    /// Start `(x, y)`, y from the top.
    pub start: (u32, u32),
    /// Goal `(x, y)`, y from the top.
    pub goal: (u32, u32),
    /// The scenario's optimal length.
    pub expected: f64,
    /// The planner's length, `None` when it found no path.
    pub found: Option<f64>,
}

/// The result of running a scenario list.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// The planner's name ("jps", "astar").
    pub planner: &'static str,
    /// Queries run.
    pub queries: usize,
    /// Queries whose length is off by more than [`LENGTH_TOLERANCE`] (or that found no path).
    pub mismatches: Vec<Mismatch>,
    /// Mean time per query, microseconds.
    pub mean_us: f64,
    /// Median time per query, microseconds.
    pub median_us: f64,
    /// Nodes expanded, summed over all queries.
    pub total_expanded: u64,
}

impl Report {
    /// Mean nodes expanded per query.
    pub fn mean_expanded(&self) -> f64 {
        if self.queries == 0 {
            0.0
        } else {
            self.total_expanded as f64 / self.queries as f64
        }
    }
}

/// Runs `scenarios` on `map` through `planner` (Moving AI coordinates, row 0 at the top), one at a
/// time on the calling thread, timing each query including path reconstruction.
pub fn run_scenarios(
    map: &MovingAiMap,
    scenarios: &[Scenario],
    planner: &mut impl GridPlanner,
) -> Report {
    let grid = SearchGrid::from_movingai(map);
    run_scenarios_on(&grid, scenarios, planner)
}

/// [`run_scenarios`] on a prepared grid.
pub fn run_scenarios_on(
    grid: &SearchGrid,
    scenarios: &[Scenario],
    planner: &mut impl GridPlanner,
) -> Report {
    let mut path = Vec::new();
    let mut times_us = Vec::with_capacity(scenarios.len());
    let mut mismatches = Vec::new();
    let mut total_expanded = 0u64;
    for (query_index, scenario) in scenarios.iter().enumerate() {
        let begin = Instant::now();
        let result = planner.plan_into(grid, scenario.start, scenario.goal, &mut path);
        times_us.push(begin.elapsed().as_secs_f64() * 1e6);
        let found = match result {
            Ok(stats) => {
                total_expanded += stats.expanded as u64;
                Some(stats.length)
            }
            Err(_) => None,
        };
        if found.is_none_or(|length| (length - scenario.optimal_length).abs() > LENGTH_TOLERANCE) {
            mismatches.push(Mismatch {
                query_index,
                start: scenario.start,
                goal: scenario.goal,
                expected: scenario.optimal_length,
                found,
            });
        }
    }
    let queries = scenarios.len();
    let mean_us = if queries == 0 {
        0.0
    } else {
        times_us.iter().sum::<f64>() / queries as f64
    };
    Report {
        planner: planner.name(),
        queries,
        mismatches,
        mean_us,
        median_us: median(&mut times_us),
        total_expanded,
    }
}

/// The median of `values` (sorted in place); 0 for none.
pub fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// Geometric mean of positive values; 0 for none.
pub fn geometric_mean(values: &[f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    (values.iter().map(|v| v.ln()).sum::<f64>() / values.len() as f64).exp()
}

/// The data folder: `$ROVE_DATA`, else `<workspace root>/../shared/data`.
pub fn data_dir(workspace_root: &std::path::Path) -> std::path::PathBuf {
    match std::env::var_os("ROVE_DATA") {
        Some(dir) => dir.into(),
        None => workspace_root.join("..").join("shared").join("data"),
    }
}

/// The six Moving AI maps of `shared/data/movingai`, by file name.
pub const MOVINGAI_MAPS: [&str; 6] = [
    "arena.map",
    "arena2.map",
    "maze512-1-0.map",
    "random512-10-0.map",
    "8room_000.map",
    "Berlin_0_512.map",
];

/// The layout of [`synthetic_slam_map`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SyntheticLayout {
    /// A building of 10 x 10 rooms with 1-cell walls, one 1.5 m door per wall, furniture boxes:
    /// a hard case for A* (doors force detours, inflation covers most of the floor).
    Office,
    /// Open ground with scattered boxes (no walls): the easy case.
    Open,
}

/// A synthetic SLAM-like map for benchmarks: `size x size` cells of 5 cm with the given layout
/// (doors and boxes placed by `seed`), boxes of 0.2 to 0.75 m, and an unexplored (unknown) band
/// along the top and right edges. Row 0 is the bottom.
pub fn synthetic_slam_map(size: u32, layout: SyntheticLayout, seed: u64) -> OccupancyGrid {
    let geometry = GridGeometry::new(Vec2::ZERO, 0.05, size, size);
    let mut map = OccupancyGrid::filled(geometry, Occupancy::Free);
    let mut state = seed;
    let mut next = move || {
        // splitmix64
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    let s = size as i64;
    let room = (s / 10).max(8);
    let door = 30.min(room / 2);
    let walls = if layout == SyntheticLayout::Office {
        s / room
    } else {
        -1
    };
    for k in 0..=walls {
        let wall = (k * room).min(s - 1);
        for i in 0..s {
            map.set(wall, i, Occupancy::Occupied);
            map.set(i, wall, Occupancy::Occupied);
        }
    }
    // One door in every wall segment between two rooms.
    for k in 1..walls.max(1) {
        let wall = k * room;
        for r in 0..s / room {
            for (horizontal, offset) in [(true, next()), (false, next())] {
                let start = r * room + 4 + (offset % (room - door - 8).max(1) as u64) as i64;
                for d in 0..door {
                    if horizontal {
                        map.set(start + d, wall, Occupancy::Free);
                    } else {
                        map.set(wall, start + d, Occupancy::Free);
                    }
                }
            }
        }
    }
    // Furniture: small boxes inside rooms.
    for _ in 0..(s * s / 4000) {
        let (x, y) = ((next() % s as u64) as i64, (next() % s as u64) as i64);
        let (w, h) = (4 + (next() % 12) as i64, 4 + (next() % 12) as i64);
        for yy in y..y + h {
            for xx in x..x + w {
                map.set(xx, yy, Occupancy::Occupied);
            }
        }
    }
    // Unexplored band.
    let band = s / 20;
    for y in 0..s {
        for x in 0..s {
            if x >= s - band || y >= s - band {
                map.set(x, y, Occupancy::Unknown);
            }
        }
    }
    map
}

/// The centre of the zero-cost cell of `grid` nearest to `point_in_world` (by cell ring), or the
/// point itself when none lies within 100 cells: a safe query end for benchmarks.
pub fn nearest_free_point(grid: &super::CostGrid, point_in_world: Vec2) -> Vec2 {
    let geometry = grid.geometry();
    let g = geometry.world_to_grid(point_in_world);
    let (cx, cy) = (g.x as i64, g.y as i64);
    for r in 0..100i64 {
        for dy in -r..=r {
            for dx in -r..=r {
                if dx.abs().max(dy.abs()) == r && grid.cost(cx + dx, cy + dy) == 0 {
                    return geometry.cell_center((cx + dx) as u32, (cy + dy) as u32);
                }
            }
        }
    }
    point_in_world
}
