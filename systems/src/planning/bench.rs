//! The Moving AI scenario harness: runs every query of a `.scen` file through a planner, checks
//! the lengths against the optimal ones and times each query.

use super::{GridPlanner, SearchGrid};
use rove_engine::formats::movingai::{MovingAiMap, Scenario};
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
