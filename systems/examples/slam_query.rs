//! Times a weighted query across the synthetic 1000 x 1000 SLAM-like map (a quick check; the
//! criterion bench `astar` measures the same query).

use rove_engine::math::Vec2;
use rove_systems::planning::bench::{SyntheticLayout, nearest_free_point, synthetic_slam_map};
use rove_systems::planning::{CostConfig, CostGrid, CostPlanner};
use std::time::Instant;

fn main() {
    let layout = if std::env::var("LAYOUT").as_deref() == Ok("open") {
        SyntheticLayout::Open
    } else {
        SyntheticLayout::Office
    };
    let map = synthetic_slam_map(1000, layout, 1);
    let begin = Instant::now();
    let mut config = CostConfig::default();
    let env = |name: &str| std::env::var(name).ok().and_then(|v| v.parse::<f64>().ok());
    if let Some(r) = env("INFLATION_RADIUS_M") {
        config.inflation.inflation_radius_m = r as f32;
    }
    if let Some(k) = env("COST_SCALING") {
        config.inflation.cost_scaling_factor = k as f32;
    }
    if let Some(w) = env("COST_WEIGHT") {
        config.cost_weight = w;
    }
    println!("{config:?}");
    let grid = CostGrid::build(&map, &config);
    println!(
        "cost grid build: {:.2} ms",
        begin.elapsed().as_secs_f64() * 1e3
    );
    let mut planner = CostPlanner::new();
    let start = nearest_free_point(&grid, Vec2::new(1.0, 1.0));
    let goal = nearest_free_point(&grid, Vec2::new(48.5, 48.5));
    println!("start {start:?} goal {goal:?}");
    for _ in 0..5 {
        let begin = Instant::now();
        let result = planner.plan(&grid, start, goal);
        let ms = begin.elapsed().as_secs_f64() * 1e3;
        match result {
            Ok(path) => println!(
                "query: {ms:.2} ms, {} points, {:.1} m, {} cells, {} expanded",
                path.points_in_world.len(),
                path.stats.length_m,
                path.stats.cells,
                path.stats.expanded
            ),
            Err(err) => println!("query: {ms:.2} ms, {err}"),
        }
    }
}
