//! The components and resources every robot and every run has. Algorithm-specific state (SLAM
//! maps, plans, frontiers) lives with its system in `rove_systems`.

use crate::grid::OccupancyGrid;
use crate::math::{Pose2, Real, Vec2};
use crate::rng::RngStream;
use crate::scene::{LidarSpec, OdometryNoise, RobotModel};
use crate::world::{BeamPattern, ScanHint, StaticWorld};
use bevy_ecs::prelude::*;

/// Identity of a robot: its index in the scene (the order of every per-robot loop) and name.
#[derive(Component, Clone, Debug, PartialEq, Eq)]
pub struct Robot {
    /// Index in the scene's robot list; also the seed of its random streams.
    pub index: u32,
    /// Unique name.
    pub name: String,
}

/// Where the robot really is (ground truth). Only the simulator and the metrics read it.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct GroundTruthPose(pub Pose2);

/// Where the robot believes it is: written by SLAM (or by dead reckoning without SLAM). The
/// only pose that planning, exploration and control may read.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct EstimatedPose(pub Pose2);

/// The body's actual velocity after limits and collisions.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct BodyVelocity {
    /// Forward speed, m/s.
    pub v_mps: Real,
    /// Turn rate, rad/s (counter-clockwise positive).
    pub omega_rps: Real,
}

/// The velocity the controller asks for; limited by the model before it is applied.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct VelocityCommand {
    /// Forward speed, m/s.
    pub v_mps: Real,
    /// Turn rate, rad/s.
    pub omega_rps: Real,
}

/// The robot's body and motion limits.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct Body(pub RobotModel);

/// The robot's LiDAR: its spec, the precomputed beam directions, and how often it fires.
#[derive(Component, Clone, Debug)]
pub struct Lidar {
    /// The scene's description.
    pub spec: LidarSpec,
    /// Beam directions in the sensor frame.
    pub pattern: BeamPattern,
    /// Fires every `period_ticks` ticks (1 at 40 Hz with the default 0.025 s step).
    pub period_ticks: u32,
}

impl Lidar {
    /// A LiDAR from its spec for a simulation step of `dt_secs`.
    pub fn new(spec: LidarSpec, dt_secs: f64) -> Self {
        let pattern = BeamPattern::new(
            spec.angle_min_deg.to_radians(),
            spec.angle_max_deg.to_radians(),
            spec.beams as usize,
        );
        let period_ticks = ((1.0 / (spec.rate_hz as f64 * dt_secs)).round() as u32).max(1);
        Self {
            spec,
            pattern,
            period_ticks,
        }
    }
}

/// Integrated wheel odometry: a noisy pose in the odometry frame (starts at the start pose).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct Odometry {
    /// The odometry pose.
    pub pose: Pose2,
    /// The drift model.
    pub noise: OdometryNoise,
}

/// Motion bookkeeping: blocked state, distance and collisions.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct MotionStatus {
    /// True when the last commanded motion was stopped by a wall or a robot.
    pub blocked: bool,
    /// Consecutive ticks spent blocked.
    pub blocked_ticks: u32,
    /// Number of times the robot was stopped by contact (walls and robots).
    pub contacts: u32,
    /// Of `contacts`, the times a wall or obstacle stopped it.
    pub wall_contacts: u32,
    /// Of `contacts`, the times another robot stopped it.
    pub robot_contacts: u32,
    /// Ground-truth distance travelled, metres.
    pub distance_m: f64,
}

/// What the robot's previous scan swept, swept first by its next one: it makes scans faster and
/// never changes a range (see [`ScanHint`]).
#[derive(Component, Clone, Debug, Default)]
pub struct LidarHint(pub ScanHint);

/// The robot's independent random streams.
#[derive(Component, Clone, Debug)]
pub struct RobotRngs {
    /// LiDAR noise.
    pub lidar: RngStream,
    /// Odometry drift.
    pub odometry: RngStream,
    /// Behaviour tie-breaks.
    pub behaviour: RngStream,
}

/// A scripted tour: points driven to in order.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct WaypointTour {
    /// The points, world metres.
    pub points: Vec<Vec2>,
    /// Index of the point being driven to; `points.len()` once done.
    pub next: usize,
    /// Distance at which a point counts as reached, metres. Default 0.3.
    pub tolerance_m: Real,
}

impl WaypointTour {
    /// A tour over `points`.
    pub fn new(points: Vec<Vec2>) -> Self {
        Self {
            points,
            next: 0,
            tolerance_m: 0.3,
        }
    }

    /// True once every point was reached.
    pub fn is_done(&self) -> bool {
        self.next >= self.points.len()
    }
}

/// The ground-truth pose at the start of the tick, kept to measure the tick's true motion.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct PreviousPose(pub Pose2);

/// The simulation clock.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct SimClock {
    /// Ticks completed.
    pub tick: u64,
    /// Fixed step, seconds.
    pub dt_secs: f64,
}

impl SimClock {
    /// Simulated time at the start of the current tick, seconds.
    pub fn time_secs(&self) -> f64 {
        self.tick as f64 * self.dt_secs
    }
}

/// The static world geometry of the run.
#[derive(Resource, Debug)]
pub struct WorldGeometry(pub StaticWorld);

/// The ground truth the metrics compare against: reachable free space (free) and everything
/// else (occupied), rasterised at `cell_m`.
#[derive(Resource, Clone, Debug)]
pub struct GroundTruthMap {
    /// Reachable free cells are `Free`; walls and unreachable cells are `Occupied`.
    pub grid: OccupancyGrid,
    /// Number of reachable free cells.
    pub free_cells: usize,
}

/// Set when the run should end (time limit, coverage target, nothing left to explore).
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct RunOutcome(pub Option<String>);

/// The scene seed, for systems that derive streams at run time.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct SceneSeed(pub u64);
