//! What a run measured, gathered from the world at the end (and, for coverage, every tick).

use crate::explore::merge::transform_trinary;
use crate::explore::system::SharedMap;
use crate::explore::system::crop_to_known;
use crate::robots::{RobotRoster, TrueMapFrame, in_world};
use crate::setup::SimRun;
use crate::slam::accuracy::{
    MAP_TOLERANCE_M, MapAccuracy, TrajectoryError, map_accuracy, trajectory_error,
};
use crate::slam::alignment::transform_error;
use crate::slam::system::SlamState;
use crate::slam::system::TeamFrames;
use crate::trajectory::TrajectoryLog;
use rove_engine::components::{
    EstimatedPose, GroundTruthMap, GroundTruthPose, MotionStatus, Odometry, Robot, WorldGeometry,
};
use rove_engine::grid::OccupancyGrid;
use rove_engine::math::{Pose2, Vec2};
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
        Option<&TrueMapFrame>,
    )>();
    let mut rows: Vec<_> = q.iter(world).collect();
    rows.sort_by_key(|r| r.0.index);
    rows.into_iter()
        .map(|(robot, truth, odom, est, status, frame)| {
            let odom = in_world(frame, odom.pose);
            let est = in_world(frame, est.0);
            (
                robot.name.clone(),
                RobotMetrics {
                    distance_m: status.distance_m,
                    contacts: status.contacts,
                    wall_contacts: status.wall_contacts,
                    robot_contacts: status.robot_contacts,
                    blocked_at_end: status.blocked,
                    odometry_error_m: (odom.translation() - truth.0.translation()).length() as f64,
                    estimate_error_m: (est.translation() - truth.0.translation()).length() as f64,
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
    let mut q = world.query::<(&Robot, &SlamState, Option<&TrueMapFrame>)>();
    let world = &*world;
    let walls = &world.resource::<WorldGeometry>().0;
    let reachable = &world.resource::<GroundTruthMap>().grid;
    let mut maps: BTreeMap<u32, MapAccuracy> = BTreeMap::new();
    // A map in a robot's own frame is scored in the world through its true start.
    let score = |grid: &OccupancyGrid, frame: Option<&TrueMapFrame>| match frame {
        None => map_accuracy(grid, walls, reachable, MAP_TOLERANCE_M),
        Some(f) => {
            let moved =
                transform_trinary(&crop_to_known(grid, 1, 1), &f.world_from_map, Vec2::ZERO);
            map_accuracy(&moved, walls, reachable, MAP_TOLERANCE_M)
        }
    };
    let mut first_frame: Option<(u32, Option<&TrueMapFrame>)> = None;
    for (robot, state, frame) in q.iter(world) {
        if first_frame.is_none_or(|f| robot.index < f.0) {
            first_frame = Some((robot.index, frame));
        }
        if let Some(grid) = &state.grid {
            maps.insert(robot.index, score(grid, frame));
        }
    }
    // The first team's map is in its leader's frame: the first robot's.
    let team_map = world
        .get_resource::<SharedMap>()
        .and_then(|m| m.grid.as_ref())
        .map(|grid| score(grid, first_frame.and_then(|f| f.1)));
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

/// One pair of robots' frame alignment, without known starts.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct PairAlignmentMetrics {
    /// The two robots, by name (lower index first).
    pub robots: [String; 2],
    /// When they came to share a team frame, simulated seconds; `None` when never.
    pub aligned_at_secs: Option<f64>,
    /// The estimated relative transform of their frames against the truth: translation, metres.
    pub error_m: Option<f64>,
    /// The same, rotation, degrees.
    pub error_deg: Option<f64>,
}

/// The team's frame alignment against the truth, without known starts.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct TeamAlignmentMetrics {
    /// When every pair shared a frame, simulated seconds; `None` when some never did.
    pub all_aligned_at_secs: Option<f64>,
    /// The largest pair error, metres and degrees, over the aligned pairs.
    pub max_error_m: Option<f64>,
    /// See `max_error_m`, degrees.
    pub max_error_deg: Option<f64>,
    /// Every pair, in index order.
    pub pairs: Vec<PairAlignmentMetrics>,
    /// Searches run, verified matches, and the searches' rejections.
    pub searches: usize,
    /// See `searches`.
    pub matches: usize,
    /// See `searches`: ambiguous best poses.
    pub ambiguous: usize,
    /// See `searches`: refinements that failed their checks.
    pub unverified: usize,
}

/// Every pair's alignment time and error against the truth (each robot's true start); `None`
/// with known starts.
pub fn team_alignment(run: &mut SimRun) -> Option<TeamAlignmentMetrics> {
    let world = &mut run.sim.world;
    let names = world.resource::<RobotRoster>().names.clone();
    let mut q = world.query::<(&Robot, &TrueMapFrame)>();
    let mut starts: Vec<(u32, Pose2)> = q
        .iter(world)
        .map(|(r, f)| (r.index, f.world_from_map))
        .collect();
    starts.sort_by_key(|s| s.0);
    let frames = world.get_resource::<TeamFrames>()?;
    let alignment = &frames.alignment;
    let name = |i: u32| {
        names
            .get(i as usize)
            .cloned()
            .unwrap_or_else(|| format!("robot{i}"))
    };
    let mut pairs = Vec::new();
    for (k, &(a, world_from_a)) in starts.iter().enumerate() {
        for &(b, world_from_b) in &starts[k + 1..] {
            let at = alignment.joined().get(&(a, b)).copied();
            let error = alignment.a_from_b(a, b).map(|estimate| {
                let truth = world_from_a.inverse().compose(&world_from_b);
                transform_error(&estimate, &truth)
            });
            pairs.push(PairAlignmentMetrics {
                robots: [name(a), name(b)],
                aligned_at_secs: at,
                error_m: error.map(|e| e.0 as f64),
                error_deg: error.map(|e| (e.1 as f64).to_degrees()),
            });
        }
    }
    let all = pairs
        .iter()
        .map(|p| p.aligned_at_secs)
        .try_fold(0.0f64, |m, t| t.map(|t| m.max(t)));
    let max_of =
        |f: fn(&PairAlignmentMetrics) -> Option<f64>| pairs.iter().filter_map(f).reduce(f64::max);
    let stats = alignment.stats();
    Some(TeamAlignmentMetrics {
        all_aligned_at_secs: all,
        max_error_m: max_of(|p| p.error_m),
        max_error_deg: max_of(|p| p.error_deg),
        pairs,
        searches: stats.searches,
        matches: stats.matches,
        ambiguous: stats.ambiguous,
        unverified: stats.unverified,
    })
}
