//! Planning for many robots at once: one [`CostPlanner`] per rayon worker, results in input order.

use super::{CostGrid, CostPlanner, PlanError, WorldPath};
use rayon::prelude::*;
use rove_engine::math::Vec2;

/// One robot's query, world frame, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanRequest {
    /// Where the robot is.
    pub start_in_world: Vec2,
    /// Where it should go.
    pub goal_in_world: Vec2,
}

/// Plans every request on `grid` in parallel. Each rayon worker reuses one planner (`map_init`),
/// and the results come back in the order of `requests`; each result depends only on its request
/// and the grid, so the output is identical for any thread count.
pub fn plan_many(grid: &CostGrid, requests: &[PlanRequest]) -> Vec<Result<WorldPath, PlanError>> {
    requests
        .par_iter()
        .map_init(CostPlanner::new, |planner, request| {
            planner.plan(grid, request.start_in_world, request.goal_in_world)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::CostConfig;
    use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};

    #[test]
    fn parallel_results_match_sequential_in_order_for_any_thread_count() {
        let mut map = OccupancyGrid::filled(
            GridGeometry::new(Vec2::new(-5.0, -5.0), 0.1, 100, 100),
            Occupancy::Free,
        );
        for y in 10..90 {
            map.set(50, y, Occupancy::Occupied);
        }
        let grid = CostGrid::build(&map, &CostConfig::default());
        let requests: Vec<PlanRequest> = (0..24)
            .map(|i| PlanRequest {
                start_in_world: Vec2::new(-4.0 + 0.1 * i as f32, -3.0),
                goal_in_world: Vec2::new(4.0, 3.0 - 0.2 * i as f32),
            })
            .collect();
        let mut planner = CostPlanner::new();
        let sequential: Vec<_> = requests
            .iter()
            .map(|r| planner.plan(&grid, r.start_in_world, r.goal_in_world))
            .collect();
        for threads in [1, 2, 4] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("thread pool");
            let parallel = pool.install(|| plan_many(&grid, &requests));
            assert_eq!(parallel, sequential, "{threads} threads");
        }
        assert!(
            sequential.iter().all(|r| r.is_ok()),
            "all requests have paths"
        );
    }
}
