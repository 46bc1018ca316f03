//! What a run measured, gathered from the world at the end (and, for coverage, every tick).

use crate::setup::SimRun;
use rove_engine::components::{EstimatedPose, GroundTruthPose, MotionStatus, Odometry, Robot};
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
