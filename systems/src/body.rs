//! The body plugin: what moves a robot and what it knows of its own motion. Waypoint tours
//! (`Act`), differential-drive motion against walls and robots, wheel odometry, and dead
//! reckoning for robots without a pose estimator (`Integrate`). Every robot has it.

use crate::control::follow_waypoints;
use crate::kinematics::integrate_motion;
use crate::odometry::{estimate_pose_from_odometry, update_odometry};
use bevy_ecs::prelude::*;
use rove_engine::sim::{SimPlugin, SimSystems, Simulation};

/// The systems of the body plugin, for other plugins to order against.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BodySystems {
    /// `follow_waypoints`: scripted tours set velocity commands (`Act`).
    FollowWaypoints,
    /// `integrate_motion`: limits, integration, collisions (`Integrate`).
    Move,
    /// `update_odometry`: the tick's noisy motion into the odometry (`Integrate`, after `Move`).
    Odometry,
    /// `estimate_pose_from_odometry`: robots without a pose estimator believe their odometry
    /// (`Integrate`, after `Odometry`).
    DeadReckon,
}

/// Kinematics, odometry, waypoint tours and dead reckoning.
#[derive(Clone, Copy, Debug, Default)]
pub struct BodyPlugin;

impl SimPlugin for BodyPlugin {
    fn build(self, sim: &mut Simulation) {
        sim.schedule.configure_sets(
            (
                BodySystems::Move,
                BodySystems::Odometry,
                BodySystems::DeadReckon,
            )
                .chain()
                .in_set(SimSystems::Integrate),
        );
        sim.add_systems((
            follow_waypoints
                .in_set(BodySystems::FollowWaypoints)
                .in_set(SimSystems::Act),
            integrate_motion.in_set(BodySystems::Move),
            update_odometry.in_set(BodySystems::Odometry),
            estimate_pose_from_odometry.in_set(BodySystems::DeadReckon),
        ));
    }
}
