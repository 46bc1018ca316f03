//! The trajectory log behind `traj.csv`: every robot's ground truth, odometry and estimate,
//! sampled at one instant (the end of a tick, after motion, when the estimate has been carried
//! forward by that tick's odometry), every few ticks.

use crate::robots::{TrueMapFrame, in_world};
use bevy_ecs::prelude::*;
use rove_engine::components::{EstimatedPose, GroundTruthPose, Odometry, Robot, SimClock};
use rove_engine::math::Pose2;
use rove_engine::sim::{SimPlugin, SimSystems, Simulation};

/// One recorded trajectory sample: the state at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajectoryRow {
    /// The instant of the sample, in ticks completed (time = `tick * dt_secs`).
    pub tick: u64,
    /// Robot index.
    pub robot: u32,
    /// Ground truth.
    pub truth: Pose2,
    /// Odometry (with unknown starts, moved from the robot's own frame into the world through
    /// its true start: scoring only).
    pub odometry: Pose2,
    /// The robot's own estimate (with unknown starts, in the world as `odometry` is).
    pub estimate: Pose2,
}

/// The trajectories of every robot, sampled every `every_ticks`.
#[derive(Resource, Clone, Debug, Default)]
pub struct TrajectoryLog {
    /// Sampling period, ticks.
    pub every_ticks: u32,
    /// The samples, by tick then robot index.
    pub rows: Vec<TrajectoryRow>,
}

impl TrajectoryLog {
    /// CSV with a header; floats in shortest round-trip form, so equal runs give equal bytes.
    pub fn to_csv(&self, dt_secs: f64, names: &[String]) -> String {
        let mut out = String::from(
            "tick,time_secs,robot,gt_x,gt_y,gt_theta,odom_x,odom_y,odom_theta,est_x,est_y,est_theta\n",
        );
        for r in &self.rows {
            let name = names
                .get(r.robot as usize)
                .map(String::as_str)
                .unwrap_or("?");
            out.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{},{},{}\n",
                r.tick,
                r.tick as f64 * dt_secs,
                name,
                r.truth.x,
                r.truth.y,
                r.truth.theta,
                r.odometry.x,
                r.odometry.y,
                r.odometry.theta,
                r.estimate.x,
                r.estimate.y,
                r.estimate.theta
            ));
        }
        out
    }
}

/// The systems of the trajectory log.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TrajectorySystems {
    /// `record_trajectories`.
    Record,
}

/// Appends a trajectory sample per robot after every tick `k` with `k % every_ticks == 0`
/// (the `Record` phase). The sample is the state at the end of that tick, labelled with its
/// instant: `tick = k + 1` ticks completed.
pub fn record_trajectories(
    clock: Res<SimClock>,
    mut log: ResMut<TrajectoryLog>,
    robots: Query<(
        &Robot,
        &GroundTruthPose,
        &Odometry,
        &EstimatedPose,
        Option<&TrueMapFrame>,
    )>,
) {
    if !clock.tick.is_multiple_of(log.every_ticks.max(1) as u64) {
        return;
    }
    let instant = clock.tick + 1;
    // Appended in place, then put in robot order.
    let start = log.rows.len();
    let samples = robots
        .iter()
        .map(|(robot, truth, odom, est, frame)| TrajectoryRow {
            tick: instant,
            robot: robot.index,
            truth: truth.0,
            odometry: in_world(frame, odom.pose),
            estimate: in_world(frame, est.0),
        });
    crate::rows::gather_into(samples, &mut log.rows);
    log.rows[start..].sort_by_key(|r| r.robot);
}

/// The trajectory log: a [`TrajectoryLog`] sampled every `every_ticks` ticks.
#[derive(Clone, Copy, Debug)]
pub struct TrajectoryPlugin {
    /// Sampling period, ticks (at least 1).
    pub every_ticks: u32,
}

impl SimPlugin for TrajectoryPlugin {
    fn build(self, sim: &mut Simulation) {
        sim.world.insert_resource(TrajectoryLog {
            every_ticks: self.every_ticks.max(1),
            rows: Vec::new(),
        });
        sim.add_systems(
            record_trajectories
                .in_set(TrajectorySystems::Record)
                .in_set(SimSystems::Record),
        );
    }
}
