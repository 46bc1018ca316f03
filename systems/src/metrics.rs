//! What a run measured, gathered from the world at the end (and, for coverage, every tick).

use crate::explore::system::SharedMap;
use crate::robots::RobotRoster;
use crate::setup::SimRun;
use crate::slam::accuracy::{
    MAP_TOLERANCE_M, MapAccuracy, TrajectoryError, map_accuracy, trajectory_error,
};
use crate::slam::system::SlamState;
use crate::trajectory::TrajectoryLog;
use rove_engine::components::{
    EstimatedPose, GroundTruthMap, GroundTruthPose, MotionStatus, Odometry, Robot, WorldGeometry,
};
use rove_engine::math::Pose2;
use serde::Serialize;
use std::collections::BTreeMap;

/// Per-robot results.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct RobotMetrics {
    /// Ground-truth distance travelled, metres.
    pub distance_m: f64,
    /// Times a wall or robot stopped it.
    pub contacts: u32,
    /// Of `contacts`, times a wall or obstacle stopped it.
    pub wall_contacts: u32,
    /// Of `contacts`, times another robot stopped it.
    pub robot_contacts: u32,
    /// Whether it ended blocked.
    pub blocked_at_end: bool,
    /// Final position error of odometry against ground truth, metres.
    pub odometry_error_m: f64,
    /// Final position error of the robot's own estimate against ground truth, metres.
    pub estimate_error_m: f64,
}

/// Per-robot metrics in robot order, keyed by name.
pub fn robot_metrics(run: &mut SimRun) -> BTreeMap<String, RobotMetrics> {
    let world = &mut run.sim.world;
    let mut q = world.query::<(
        &Robot,
        &GroundTruthPose,
        &Odometry,
        &EstimatedPose,
        &MotionStatus,
    )>();
    let mut rows: Vec<_> = q.iter(world).collect();
    rows.sort_by_key(|r| r.0.index);
    rows.into_iter()
        .map(|(robot, truth, odom, est, status)| {
            (
                robot.name.clone(),
                RobotMetrics {
                    distance_m: status.distance_m,
                    contacts: status.contacts,
                    wall_contacts: status.wall_contacts,
                    robot_contacts: status.robot_contacts,
                    blocked_at_end: status.blocked,
                    odometry_error_m: (odom.pose.translation() - truth.0.translation()).length()
                        as f64,
                    estimate_error_m: (est.0.translation() - truth.0.translation()).length() as f64,
                },
            )
        })
        .collect()
}

/// One robot's SLAM accuracy against the ground truth.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct RobotSlamAccuracy {
    /// Its estimated trajectory (as logged in `traj.csv`) against the truth.
    pub trajectory: TrajectoryError,
    /// Its own SLAM map against the true walls, once it has one.
    pub map: Option<MapAccuracy>,
}

/// The SLAM accuracy of a run: every robot's ATE and map, and the map the run produced.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct SlamAccuracy {
    /// RMS over every robot's aligned position errors (each robot aligned on its own), metres.
    pub ate_m: f64,
    /// The largest robot ATE, metres.
    pub ate_max_m: f64,
    /// The run's map against the true walls: the team's merged map when the run explored,
    /// else the first robot's own map.
    pub map: Option<MapAccuracy>,
    /// Per robot, by name.
    pub per_robot: BTreeMap<String, RobotSlamAccuracy>,
}

/// ATE and map precision/recall of every robot with SLAM (see [`crate::slam::accuracy`]);
/// `None` when the trajectory log is empty.
pub fn slam_accuracy(run: &mut SimRun) -> Option<SlamAccuracy> {
    let world = &mut run.sim.world;
    let names = world.resource::<RobotRoster>().names.clone();
    let log = world.resource::<TrajectoryLog>();
    let mut by_robot: BTreeMap<u32, (Vec<Pose2>, Vec<Pose2>)> = BTreeMap::new();
    for row in &log.rows {
        let e = by_robot.entry(row.robot).or_default();
        e.0.push(row.estimate);
        e.1.push(row.truth);
    }
    if by_robot.is_empty() {
        return None;
    }
    let mut q = world.query::<(&Robot, &SlamState)>();
    let world = &*world;
    let walls = &world.resource::<WorldGeometry>().0;
    let reachable = &world.resource::<GroundTruthMap>().grid;
    let mut maps: BTreeMap<u32, MapAccuracy> = BTreeMap::new();
    for (robot, state) in q.iter(world) {
        if let Some(grid) = &state.grid {
            maps.insert(
                robot.index,
                map_accuracy(grid, walls, reachable, MAP_TOLERANCE_M),
            );
        }
    }
    let team_map = world
        .get_resource::<SharedMap>()
        .and_then(|m| m.grid.as_ref())
        .map(|grid| map_accuracy(grid, walls, reachable, MAP_TOLERANCE_M));
    let mut per_robot = BTreeMap::new();
    let (mut sum_sq, mut poses, mut worst) = (0.0f64, 0usize, 0.0f64);
    for (index, (estimate, truth)) in &by_robot {
        let Some(trajectory) = trajectory_error(estimate, truth) else {
            continue;
        };
        sum_sq += trajectory.ate_m.powi(2) * trajectory.poses as f64;
        poses += trajectory.poses;
        worst = worst.max(trajectory.ate_m);
        let name = names
            .get(*index as usize)
            .cloned()
            .unwrap_or_else(|| format!("robot{index}"));
        per_robot.insert(
            name,
            RobotSlamAccuracy {
                trajectory,
                map: maps.get(index).copied(),
            },
        );
    }
    Some(SlamAccuracy {
        ate_m: (sum_sq / poses.max(1) as f64).sqrt(),
        ate_max_m: worst,
        map: team_map.or_else(|| maps.values().next().copied()),
        per_robot,
    })
}
