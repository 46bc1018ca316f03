//! Autonomous frontier exploration: the plain algorithm cores, with no ECS in them.
//!
//! - [`frontier`]: frontier cells (free cells next to unknown ones) clustered into frontiers,
//!   recomputed incrementally where the map changed.
//! - [`cost`]: the [`cost::PathCost`] trait goal choice takes path costs through, and
//!   [`cost::DistanceField`], an 8-connected Dijkstra (Dial bucket queue) distance transform
//!   from the robot that gives costs to every frontier in one pass.
//! - [`goals`]: one robot's goal choice (utility = gain - lambda * cost, hysteresis, blacklist,
//!   replan reasons) and multi-robot assignment (Burgard et al. 2005 greedy with discounting,
//!   and an optimal Hungarian assignment).
//! - [`follow`]: pure pursuit path following within the robot's limits, with a scan safety check
//!   and a recovery state machine.
//! - [`coverage`]: coverage and overlap metrics against the ground truth, T_90 / T_99, and a
//!   coverage-over-time PNG.
//! - [`merge`]: merging several robots' maps that share the world frame.

pub mod cost;
pub mod coverage;
pub mod follow;
pub mod frontier;
pub mod goals;
pub mod merge;

#[cfg(test)]
mod tests {
    //! The cores wired together the way the ECS systems will: a robot with a perfect pose and
    //! a ray-cast range sensor explores a two-room map until no frontier is left.

    use super::cost::{DistanceField, DistanceFieldConfig};
    use super::coverage::{CoverageTracker, GroundTruthCoverage};
    use super::follow::{FollowConfig, PathFollower};
    use super::frontier::{CellRect, FrontierConfig, FrontierMap};
    use super::goals::{GoalConfig, GoalDecision, GoalFeedback, GoalSelector};
    use crate::kinematics::{integrate_pose, limit_velocity};
    use rove_engine::components::BodyVelocity;
    use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
    use rove_engine::math::{Pose2, Real, Vec2};
    use rove_engine::scene::RobotModel;

    /// 12 x 8 m at 0.1 m: outer walls, a wall at x = 6 m with a 3 m door at the top, and a
    /// room in the lower left behind a wall at y = 4 m with a 1.5 m door.
    fn two_rooms() -> OccupancyGrid {
        let mut truth =
            OccupancyGrid::filled(GridGeometry::new(Vec2::ZERO, 0.1, 120, 80), Occupancy::Free);
        for x in 0..120 {
            truth.set(x, 0, Occupancy::Occupied);
            truth.set(x, 79, Occupancy::Occupied);
        }
        for y in 0..80 {
            truth.set(0, y, Occupancy::Occupied);
            truth.set(119, y, Occupancy::Occupied);
        }
        for y in 0..50 {
            truth.set(60, y, Occupancy::Occupied);
        }
        for x in 0..40 {
            if !(15..30).contains(&x) {
                truth.set(x, 40, Occupancy::Occupied);
            }
        }
        truth
    }

    /// Casts 360 rays of `range_m` from `position` in the ground truth and copies what they see
    /// into `map`; returns the cells that may have changed.
    fn sense(
        truth: &OccupancyGrid,
        map: &mut OccupancyGrid,
        position: Vec2,
        range_m: Real,
    ) -> CellRect {
        let g = truth.geometry;
        for k in 0..360 {
            let (s, c) = (k as Real).to_radians().sin_cos();
            let mut r = 0.0;
            while r <= range_m {
                let Some((x, y)) = g.cell_of(position + Vec2::new(c, s) * r) else {
                    break;
                };
                let cell = truth.get(x as i64, y as i64);
                map.set(x as i64, y as i64, cell);
                if cell == Occupancy::Occupied {
                    break;
                }
                r += 0.05;
            }
        }
        let lo = g
            .world_to_grid(position - Vec2::splat(range_m + 0.2))
            .max(Vec2::ZERO);
        let hi = g
            .world_to_grid(position + Vec2::splat(range_m + 0.2))
            .max(Vec2::ZERO);
        CellRect::new(lo.x as u32, lo.y as u32, hi.x as u32 + 1, hi.y as u32 + 1)
            .expanded_clamped(0, &g)
    }

    #[test]
    fn one_robot_explores_two_rooms() {
        let truth = two_rooms();
        let start = Vec2::new(2.0, 6.0);
        let (reachable, _) = rove_engine::world::reachable_free(&truth, &[start]);
        let mut coverage = GroundTruthCoverage::new(&reachable);
        let mut tracker = CoverageTracker::new();
        let model = RobotModel::default();
        let mut map = OccupancyGrid::filled(truth.geometry, Occupancy::Unknown);
        let mut frontiers = FrontierMap::new(FrontierConfig::default());
        let mut field = DistanceField::new(DistanceFieldConfig::default());
        let mut selector = GoalSelector::new(GoalConfig::default());
        let mut follower = PathFollower::new(FollowConfig::default(), model);
        let mut path = Vec::new();
        let mut pose = Pose2::new(start.x, start.y, 0.0);
        let mut velocity = BodyVelocity::default();
        let dt = 0.05;
        let mut exhausted_at = None;
        let mut feedback = GoalFeedback::None;
        let mut new_goals = 0;
        for tick in 0..6000u32 {
            let now = tick as f64 * dt as f64;
            let changed = sense(&truth, &mut map, pose.translation(), 4.0);
            frontiers.update(&map, Some(changed));
            if tick % 10 == 0 || feedback != GoalFeedback::None {
                tracker.record(now, coverage.coverage(&map));
                let decision = selector.decide(
                    now,
                    &map,
                    &frontiers,
                    pose.translation(),
                    &mut field,
                    feedback,
                );
                match decision {
                    GoalDecision::New { goal, .. } => {
                        new_goals += 1;
                        assert!(
                            field.extract_path(goal.goal_m, &mut path),
                            "a goal with a cost has a path"
                        );
                        follower.set_path(&path);
                    }
                    GoalDecision::Keep(_) => {}
                    GoalDecision::Exhausted { .. } => {
                        exhausted_at = Some(now);
                        break;
                    }
                }
            }
            let out = follower.step(now, &pose, velocity, None);
            feedback = GoalFeedback::from_follow_status(out.status);
            if follower.remaining_path_blocked(&map, 0.2) {
                feedback = GoalFeedback::PathBlocked;
            }
            velocity = limit_velocity(&model, velocity, out.command, dt);
            pose = integrate_pose(&pose, velocity.v_mps, velocity.omega_rps, dt);
            assert_ne!(
                truth.at_world(pose.translation()),
                Occupancy::Occupied,
                "tick {tick}: drove into a wall at {pose:?}"
            );
        }
        let final_coverage = coverage.coverage(&map);
        assert!(
            exhausted_at.is_some(),
            "exploration ends (coverage {final_coverage:.3}, {new_goals} goals)"
        );
        assert!(
            final_coverage > 0.95,
            "explored {final_coverage:.3} of the reachable space"
        );
        assert!(tracker.t90_secs().is_some(), "reached 90%");
    }
}
