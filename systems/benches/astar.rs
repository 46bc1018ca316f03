//! Planner benchmark: our Jump Point Search against `pathfinding::prelude::astar` on the same
//! Moving AI queries (every k-th query of each `.scen`, ~100 per map), same movement rules, same
//! run; prints the per-map speed ratio and the geometric mean, then criterion measurements, and a
//! query across a synthetic 1000 x 1000 SLAM-like map with the weighted cost planner.
//!
//! Run: `cargo bench -p rove_systems --bench astar`. Maps absent from the data folder are skipped;
//! `ROVE_BENCH_MAP_DIR=DIR` benches every `.map` (with its `.map.scen`) of `DIR` instead.

use criterion::Criterion;
use pathfinding::prelude::astar;
use rove_engine::formats::movingai::{MovingAiMap, Scenario, read_scenarios};
use rove_engine::math::Vec2;
use rove_systems::planning::bench::{
    MOVINGAI_MAPS, SyntheticLayout, data_dir, geometric_mean, median, nearest_free_point,
    synthetic_slam_map,
};
use rove_systems::planning::{
    CostConfig, CostGrid, CostPlanner, GridPlanner, JumpPointSearch, SQRT_2, SearchGrid,
};
use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

/// Queries per map in the comparison pass (every k-th query).
const QUERIES_PER_MAP: usize = 100;

/// Fixed-point costs for the reference: `pathfinding::astar` needs `Ord` costs, so step costs are
/// integers scaled by 1e9 (diagonal rounded down, so the octile heuristic stays admissible and
/// consistent). Used only inside the reference.
const STRAIGHT_FP: u64 = 1_000_000_000;
const DIAGONAL_FP: u64 = 1_414_213_562;

/// The reference: `pathfinding::prelude::astar` on the Moving AI map, 8-connected, no corner
/// cutting. Returns the exact length (counted from the path's steps) of the path it finds.
fn reference_length(map: &MovingAiMap, start: (u32, u32), goal: (u32, u32)) -> Option<f64> {
    let free = |x: i32, y: i32| map.is_passable(x as i64, y as i64);
    let goal = (goal.0 as i32, goal.1 as i32);
    let (path, _) = astar(
        &(start.0 as i32, start.1 as i32),
        |&(x, y)| {
            let mut next = Vec::with_capacity(8);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if (dx, dy) == (0, 0) || !free(x + dx, y + dy) {
                        continue;
                    }
                    if dx != 0 && dy != 0 {
                        if free(x + dx, y) && free(x, y + dy) {
                            next.push(((x + dx, y + dy), DIAGONAL_FP));
                        }
                    } else {
                        next.push(((x + dx, y + dy), STRAIGHT_FP));
                    }
                }
            }
            next
        },
        |&(x, y)| {
            let dx = x.abs_diff(goal.0) as u64;
            let dy = y.abs_diff(goal.1) as u64;
            dx.max(dy) * STRAIGHT_FP + dx.min(dy) * (DIAGONAL_FP - STRAIGHT_FP)
        },
        |&node| node == goal,
    )?;
    Some(
        path.windows(2)
            .map(|pair| {
                if pair[0].0 != pair[1].0 && pair[0].1 != pair[1].1 {
                    SQRT_2
                } else {
                    1.0
                }
            })
            .sum(),
    )
}

struct MapCase {
    name: String,
    map: MovingAiMap,
    grid: SearchGrid,
    queries: Vec<Scenario>,
}

fn load_cases() -> Vec<MapCase> {
    let workspace_root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut dir = data_dir(&workspace_root).join("movingai");
    let mut names: Vec<String> = MOVINGAI_MAPS.iter().map(|n| n.to_string()).collect();
    // ROVE_BENCH_MAP_DIR: bench every `.map` of another folder instead (for example a held-out
    // set, run once to report).
    if let Some(other) = std::env::var_os("ROVE_BENCH_MAP_DIR") {
        dir = other.into();
        names = std::fs::read_dir(&dir)
            .map(|entries| {
                entries
                    .filter_map(|e| e.ok()?.file_name().into_string().ok())
                    .filter(|n| n.ends_with(".map"))
                    .collect()
            })
            .unwrap_or_default();
        names.sort();
    }
    let mut cases = Vec::new();
    for name in names {
        let map_path = dir.join(&name);
        let scen_path = dir.join(format!("{name}.scen"));
        if !map_path.is_file() || !scen_path.is_file() {
            eprintln!(
                "skipping {name}: {} or its .scen is absent",
                map_path.display()
            );
            continue;
        }
        let map = match MovingAiMap::read(&map_path) {
            Ok(map) => map,
            Err(err) => {
                eprintln!("skipping {name}: {err}");
                continue;
            }
        };
        let scenarios = match read_scenarios(&scen_path) {
            Ok(scenarios) => scenarios,
            Err(err) => {
                eprintln!("skipping {name}: {err}");
                continue;
            }
        };
        let step = scenarios.len().div_ceil(QUERIES_PER_MAP).max(1);
        let queries = scenarios.into_iter().step_by(step).collect();
        let grid = SearchGrid::from_movingai(&map);
        cases.push(MapCase {
            name,
            map,
            grid,
            queries,
        });
    }
    cases
}

/// Times each query once through both planners, checks lengths, prints the table.
fn compare(cases: &[MapCase]) {
    println!(
        "\nJPS vs pathfinding::astar (same queries, same rules, this run; profile = bench/release)"
    );
    println!(
        "{:<20} {:>7} {:>6} {:>11} {:>11} {:>11} {:>11} {:>7}",
        "map", "queries", "mism.", "jps mean", "jps median", "pf mean", "pf median", "ratio"
    );
    let mut jps = JumpPointSearch::new();
    let mut path = Vec::new();
    let mut ratios = Vec::new();
    for case in cases {
        let (mut ours_us, mut theirs_us) = (Vec::new(), Vec::new());
        let mut mismatches = 0;
        for q in &case.queries {
            let begin = Instant::now();
            let ours = jps
                .plan_into(&case.grid, q.start, q.goal, &mut path)
                .map(|s| s.length)
                .ok();
            ours_us.push(begin.elapsed().as_secs_f64() * 1e6);
            let begin = Instant::now();
            let theirs = black_box(reference_length(&case.map, q.start, q.goal));
            theirs_us.push(begin.elapsed().as_secs_f64() * 1e6);
            for length in [ours, theirs] {
                if length.is_none_or(|l| (l - q.optimal_length).abs() > 1e-4) {
                    mismatches += 1;
                }
            }
        }
        let ours_mean = ours_us.iter().sum::<f64>() / ours_us.len() as f64;
        let theirs_mean = theirs_us.iter().sum::<f64>() / theirs_us.len() as f64;
        let ratio = theirs_mean / ours_mean;
        ratios.push(ratio);
        println!(
            "{:<20} {:>7} {:>6} {:>9.1}us {:>9.1}us {:>9.1}us {:>9.1}us {:>6.1}x",
            case.name,
            case.queries.len(),
            mismatches,
            ours_mean,
            median(&mut ours_us),
            theirs_mean,
            median(&mut theirs_us),
            ratio
        );
    }
    println!(
        "geometric mean speed-up (pathfinding mean / jps mean): {:.1}x\n",
        geometric_mean(&ratios)
    );
}

fn main() {
    let mut criterion = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .configure_from_args();
    let cases = load_cases();
    if !cases.is_empty() {
        compare(&cases);
    }
    for case in &cases {
        // Criterion on a quarter of the comparison queries keeps the whole bench near 2 minutes.
        let queries: Vec<Scenario> = case.queries.iter().step_by(4).cloned().collect();
        let mut group = criterion.benchmark_group(case.name.as_str());
        let mut jps = JumpPointSearch::new();
        let mut path = Vec::new();
        group.bench_function("jps", |b| {
            b.iter(|| {
                for q in &queries {
                    black_box(jps.plan_into(&case.grid, q.start, q.goal, &mut path).ok());
                }
            })
        });
        group.bench_function("pathfinding", |b| {
            b.iter(|| {
                for q in &queries {
                    black_box(reference_length(&case.map, q.start, q.goal));
                }
            })
        });
        group.finish();
    }
    slam_queries(&mut criterion);
    criterion.final_summary();
}

/// A corner-to-corner query across synthetic 1000 x 1000 SLAM-like maps (5 cm cells, 50 x 50 m)
/// with the default cost config (Husky inflation, cost weight 2: weighted A*) and with cost
/// weight 0 (Jump Point Search on the passable cells), in world coordinates, shortcut included.
fn slam_queries(criterion: &mut Criterion) {
    let mut group = criterion.benchmark_group("slam1000");
    let weighted = CostConfig::default();
    let uniform = CostConfig {
        cost_weight: 0.0,
        ..CostConfig::default()
    };
    for (name, layout, config) in [
        ("office_weighted", SyntheticLayout::Office, weighted),
        ("open_weighted", SyntheticLayout::Open, weighted),
        ("office_uniform_jps", SyntheticLayout::Office, uniform),
        ("open_uniform_jps", SyntheticLayout::Open, uniform),
    ] {
        let map = synthetic_slam_map(1000, layout, 1);
        let begin = Instant::now();
        let grid = CostGrid::build(&map, &config);
        let build_ms = begin.elapsed().as_secs_f64() * 1e3;
        let start = nearest_free_point(&grid, Vec2::new(1.0, 1.0));
        let goal = nearest_free_point(&grid, Vec2::new(48.5, 48.5));
        let mut planner = CostPlanner::new();
        let mut points = Vec::new();
        let mut times_ms = Vec::new();
        let mut stats = None;
        for _ in 0..5 {
            let begin = Instant::now();
            stats = planner.plan_into(&grid, start, goal, &mut points).ok();
            times_ms.push(begin.elapsed().as_secs_f64() * 1e3);
        }
        match stats {
            Some(stats) => println!(
                "slam1000/{name}: cost grid build {build_ms:.1} ms; query {start:?} -> {goal:?}: median {:.2} ms over 5, \
                 {:.1} m, {} cells -> {} points, {} expanded",
                median(&mut times_ms),
                stats.length_m,
                stats.cells,
                points.len(),
                stats.expanded
            ),
            None => println!("slam1000/{name}: no path"),
        }
        group.bench_function(name, |b| {
            b.iter(|| black_box(planner.plan_into(&grid, start, goal, &mut points).ok()))
        });
    }
    group.finish();
}
