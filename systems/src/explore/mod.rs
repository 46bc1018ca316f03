//! Autonomous frontier exploration: the plain algorithm cores, with no ECS in them, and
//! [`system`], the thin ECS adapter ([`system::ExplorePlugin`]).
//!
//! - [`frontier`]: frontier cells (free cells next to unknown ones) clustered into frontiers,
//!   recomputed incrementally where the map changed.
//! - [`distance_field`]: the [`distance_field::PathCost`] trait goal choice takes path costs
//!   through, and [`distance_field::DistanceField`], an 8-connected Dijkstra (Dial bucket
//!   queue) distance transform from the robot that gives costs to every frontier in one pass.
//! - [`goals`]: one robot's goal choice (utility = gain - lambda * cost, hysteresis, blacklist,
//!   replan reasons) and multi-robot assignment (Burgard et al. 2005 greedy with discounting,
//!   and an optimal Hungarian assignment).
//! - [`explorer`]: one robot's exploration state and the run's settings.
//! - [`team_goals`]: one round of goal assignment for the team (commanded goals, a robot
//!   alone, the Hungarian assignment), with the paths planned for the goals.
//! - [`follow`]: pure pursuit path following within the robot's limits, with a scan safety check
//!   and a recovery state machine.
//! - [`coverage`]: coverage and overlap metrics against the ground truth, T_90 / T_99.
//! - [`merge`]: merging several robots' maps that share the world frame.
//!
//! Wiring, per tick ([`system`]; the end-to-end test below drives the cores the same way):
//! 1. `merge_maps` (`Map`, after SLAM's map updates): the robots' maps merged, then
//!    `FrontierMap::update(&merged, None)`.
//! 2. `assign_goals` (`Plan`, every `replan_period_secs` or at once on feedback):
//!    [`team_goals::GoalRounds::run`]. One robot: `GoalSelector::decide(now, &map, &frontiers,
//!    pose, &mut distance_field, feedback)`; several: one `DistanceField::compute` per robot,
//!    `assignment_costs`, `assign_hungarian` with each robot's current target for hysteresis;
//!    then an A* path (or `DistanceField::extract_path`) and `PathFollower::set_path`.
//! 3. `follow_paths` (`Act`): `PathFollower::step(now, &pose, velocity, Some(&scan))` gives the
//!    `VelocityCommand`; its status becomes the `GoalFeedback` of the next round.
//! 4. `measure_coverage` (`Record`): `GroundTruthCoverage::measure_into(&maps, ..)`,
//!    `CoverageTracker::record`, and the run's end at the coverage target or when nothing is
//!    left to explore.

pub mod coverage;
pub mod distance_field;
pub mod explorer;
pub mod follow;
pub mod frontier;
pub mod goals;
pub mod guard;
pub mod merge;
pub mod rrt;
pub mod system;
pub mod team_goals;

#[cfg(test)]
mod tests {
    //! The cores wired together the way the ECS systems will: a robot with a perfect pose and
    //! a ray-cast range sensor explores a two-room map until no frontier is left.

    use super::coverage::{CoverageTracker, GroundTruthCoverage};
    use super::distance_field::{DistanceField, DistanceFieldConfig};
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
        let mut follower = PathFollower::new(FollowConfig::default());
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
            let out = follower.step(now, &pose, velocity, None, &model);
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

    #[test]
    fn three_robots_explore_on_a_merged_map() {
        use super::goals::{
            AssignmentProblem, CoordinationConfig, GainModel, assign_hungarian, assignment_costs,
            information_gain,
        };
        use super::merge::merge_trinary;
        let truth = two_rooms();
        let starts = [
            Vec2::new(2.0, 6.0),
            Vec2::new(3.0, 6.0),
            Vec2::new(2.0, 7.0),
        ];
        let (reachable, _) = rove_engine::world::reachable_free(&truth, &starts);
        let mut coverage = GroundTruthCoverage::new(&reachable);
        let model = RobotModel::default();
        let mut maps: Vec<OccupancyGrid> = starts
            .iter()
            .map(|_| OccupancyGrid::filled(truth.geometry, Occupancy::Unknown))
            .collect();
        let mut poses: Vec<Pose2> = starts.iter().map(|s| Pose2::new(s.x, s.y, 0.0)).collect();
        let mut velocities = vec![BodyVelocity::default(); starts.len()];
        let mut followers: Vec<PathFollower> = starts
            .iter()
            .map(|_| PathFollower::new(FollowConfig::default()))
            .collect();
        let mut fields: Vec<DistanceField> = starts
            .iter()
            .map(|_| DistanceField::new(DistanceFieldConfig::default()))
            .collect();
        let mut goals: Vec<Option<Vec2>> = vec![None; starts.len()];
        let mut frontiers = FrontierMap::new(FrontierConfig::default());
        let config = CoordinationConfig::default();
        let gain = GainModel::UnknownArea {
            radius_m: 3.0,
            cap_m2: 20.0,
            stride: 2,
        };
        let mut path = Vec::new();
        let dt = 0.05;
        let mut done_at = None;
        for tick in 0..6000u32 {
            let now = tick as f64 * dt as f64;
            for (map, pose) in maps.iter_mut().zip(&poses) {
                sense(&truth, map, pose.translation(), 4.0);
            }
            if tick % 10 == 0 {
                let refs: Vec<&OccupancyGrid> = maps.iter().collect();
                let merged = merge_trinary(&refs).expect("one resolution");
                frontiers.update(&merged, None);
                for (field, pose) in fields.iter_mut().zip(&poses) {
                    field.compute(&merged, pose.translation());
                }
                let targets: Vec<Vec2> = frontiers.frontiers().iter().map(|f| f.goal_m).collect();
                let gains: Vec<Real> = frontiers
                    .frontiers()
                    .iter()
                    .map(|f| information_gain(&gain, &merged, f))
                    .collect();
                let costs = assignment_costs(&fields, &targets);
                let current: Vec<Option<usize>> = goals
                    .iter()
                    .map(|g| g.and_then(|g| targets.iter().position(|t| (*t - g).length() < 0.3)))
                    .collect();
                let problem = AssignmentProblem {
                    targets_m: &targets,
                    gains: &gains,
                    costs_m: &costs,
                    robots: starts.len(),
                    current: &current,
                };
                let assignment = assign_hungarian(&config, &problem);
                if assignment.iter().all(Option::is_none) {
                    done_at = Some(now);
                    break;
                }
                for (r, a) in assignment.iter().enumerate() {
                    match a {
                        Some(t) if current[r] != Some(*t) => {
                            assert!(
                                fields[r].extract_path(targets[*t], &mut path),
                                "an assigned target has a path"
                            );
                            followers[r].set_path(&path);
                            goals[r] = Some(targets[*t]);
                        }
                        Some(_) => {}
                        None => {
                            followers[r].clear();
                            goals[r] = None;
                        }
                    }
                }
            }
            for r in 0..starts.len() {
                let out = followers[r].step(now, &poses[r], velocities[r], None, &model);
                velocities[r] = limit_velocity(&model, velocities[r], out.command, dt);
                poses[r] =
                    integrate_pose(&poses[r], velocities[r].v_mps, velocities[r].omega_rps, dt);
                assert_ne!(
                    truth.at_world(poses[r].translation()),
                    Occupancy::Occupied,
                    "robot {r} drove into a wall"
                );
            }
        }
        let refs: Vec<&OccupancyGrid> = maps.iter().collect();
        let sample = coverage.measure(&refs);
        assert!(done_at.is_some(), "exploration ends: {sample:?}");
        assert!(sample.union > 0.95, "together they explored {sample:?}");
        assert!(
            sample.per_robot.iter().all(|c| *c < sample.union),
            "each robot saw only part: {sample:?}"
        );
        assert!(sample.overlap_rate >= 0.0);
    }
}
