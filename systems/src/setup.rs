//! Turning a scene into a running simulation: the world resources, one entity per robot, and
//! the core systems in their phases.

use crate::control::{WaypointTour, follow_waypoints};
use crate::kinematics::integrate_motion;
use crate::lidar::cast_lidar_rays;
use crate::odometry::{PreviousPose, update_odometry};
use bevy_ecs::prelude::*;
use rove_engine::components::*;
use rove_engine::grid::Occupancy;
use rove_engine::math::{Pose2, Real, Vec2};
use rove_engine::rng::{RngStream, StreamPurpose};
use rove_engine::scan::LaserScan;
use rove_engine::scene::{LoadedScene, RobotSpec, SceneError};
use rove_engine::sim::{SimSystems, Simulation};
use rove_engine::world::{StaticWorld, reachable_free, rectangles_overlap};

/// Cell size of the ground-truth grid that coverage is measured on, metres.
pub const GROUND_TRUTH_CELL_M: Real = 0.05;

/// Free margin around the walls' bounds in the ground-truth grid, metres.
pub const GROUND_TRUTH_MARGIN_M: Real = 1.0;

/// Overrides of a scene for one run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Run with this many robots: extra ones are copies of the first, placed at free poses near it.
    pub robots: Option<usize>,
    /// Replace the scene's seed.
    pub seed: Option<u64>,
    /// Replace the scene's duration, seconds.
    pub duration_secs: Option<f64>,
    /// Record a trajectory row every this many ticks (0 means every 4 ticks: 10 Hz at 40 Hz).
    pub trajectory_every_ticks: u32,
    /// Only the core systems: no SLAM, no exploration (robots dead-reckon; for benchmarks).
    pub core_only: bool,
}

/// A simulation ready to step, with what the runner needs to know about it.
pub struct SimRun {
    /// The world and schedule.
    pub sim: Simulation,
    /// The robots the run starts with, in index order (events may spawn more: see
    /// [`SimRun::robot_names`]).
    pub robots: Vec<RobotSpec>,
    /// The seed in effect.
    pub seed: u64,
    /// The number of ticks the duration allows.
    pub max_ticks: u64,
}

impl SimRun {
    /// True once the duration is used up or a system ended the run.
    pub fn is_finished(&self) -> bool {
        self.sim.clock().tick >= self.max_ticks || self.sim.outcome().is_some()
    }

    /// Steps until the run is finished, calling `on_tick` after every tick.
    pub fn run_to_end(&mut self, mut on_tick: impl FnMut(&Simulation)) {
        while !self.is_finished() {
            self.sim.step();
            on_tick(&self.sim);
        }
    }

    /// The names of every robot the run had (spawned ones included), in index order.
    pub fn robot_names(&self) -> Vec<String> {
        self.sim.world.resource::<RobotRoster>().names.clone()
    }
}

/// Every robot a run has had, by index (spawned robots get the next index; removed robots keep
/// theirs, so indices are never reused and each robot's random streams stay its own).
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct RobotRoster {
    /// Names by robot index.
    pub names: Vec<String>,
}

/// What a robot spawned during a run gets besides the core components, as the robots of the
/// scene got it.
#[derive(Resource, Clone, Debug, Default)]
pub struct RobotAttachments {
    /// Hector SLAM with this configuration (none: dead reckoning).
    pub slam: Option<crate::slam::HectorConfig>,
    /// An explorer (with the run's `ExplorationSettings`).
    pub explore: bool,
}

/// Spawns a robot with the next free index: its core components, its own random streams
/// (from the scene seed and that index), its waypoint tour, and whatever [`RobotAttachments`]
/// the run has (none while the simulation is being built; `build_simulation` attaches SLAM and
/// exploration to its robots afterwards). Needs the [`RobotRoster`], [`SceneSeed`] and
/// [`SimClock`] resources.
pub fn spawn_robot(world: &mut World, spec: &RobotSpec) -> Entity {
    let seed = world.resource::<SceneSeed>().0;
    let dt_secs = world.resource::<SimClock>().dt_secs;
    let mut roster = world.resource_mut::<RobotRoster>();
    let index = roster.names.len() as u32;
    roster.names.push(spec.name.clone());
    let start = spec.start.to_pose();
    let lidar = Lidar::new(spec.lidar, dt_secs);
    let mut entity = world.spawn((
        Robot {
            index,
            name: spec.name.clone(),
        },
        GroundTruthPose(start),
        EstimatedPose(start),
        PreviousPose(start),
        BodyVelocity::default(),
        VelocityCommand::default(),
        Body(spec.model),
        lidar.clone(),
        LaserScan::default(),
        LidarHint::default(),
        Odometry {
            pose: start,
            noise: spec.odometry,
        },
        MotionStatus::default(),
        RobotRngs {
            lidar: RngStream::for_robot(seed, index, StreamPurpose::Lidar),
            odometry: RngStream::for_robot(seed, index, StreamPurpose::Odometry),
            behaviour: RngStream::for_robot(seed, index, StreamPurpose::Behaviour),
        },
    ));
    if !spec.waypoints.is_empty() {
        entity.insert(WaypointTour::new(
            spec.waypoints.iter().map(|p| Vec2::new(p.0, p.1)).collect(),
        ));
    }
    let id = entity.id();
    let Some(attach) = world.get_resource::<RobotAttachments>().cloned() else {
        return id;
    };
    if let Some(config) = &attach.slam {
        world.entity_mut(id).insert((
            crate::slam::system::SlamState::new(config.clone(), &lidar),
            HasPoseEstimator,
        ));
    }
    if attach.explore
        && let Some(settings) = world.get_resource::<crate::explore::system::ExplorationSettings>()
    {
        let explorer = crate::explore::system::Explorer::new(settings, &Body(spec.model));
        world.entity_mut(id).insert(explorer);
    }
    id
}

/// One recorded trajectory sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajectoryRow {
    /// Tick of the sample.
    pub tick: u64,
    /// Robot index.
    pub robot: u32,
    /// Ground truth.
    pub truth: Pose2,
    /// Odometry.
    pub odometry: Pose2,
    /// The robot's own estimate.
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

/// Appends a trajectory sample per robot every `every_ticks` (the `Record` phase).
pub fn record_trajectories(
    clock: Res<SimClock>,
    mut log: ResMut<TrajectoryLog>,
    robots: Query<(&Robot, &GroundTruthPose, &Odometry, &EstimatedPose)>,
) {
    if !clock.tick.is_multiple_of(log.every_ticks.max(1) as u64) {
        return;
    }
    // Appended in place, then put in robot order.
    let start = log.rows.len();
    let samples = robots
        .iter()
        .map(|(robot, truth, odom, est)| TrajectoryRow {
            tick: clock.tick,
            robot: robot.index,
            truth: truth.0,
            odometry: odom.pose,
            estimate: est.0,
        });
    crate::rows::gather_into(samples, &mut log.rows);
    log.rows[start..].sort_by_key(|r| r.robot);
}

/// Marker of robots whose pose estimate comes from something better than dead reckoning
/// (SLAM); the others estimate their pose from odometry alone.
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct HasPoseEstimator;

/// Dead reckoning: robots without a pose estimator believe their odometry (the `Estimate` phase).
pub fn estimate_pose_from_odometry(
    mut robots: Query<(&Odometry, &mut EstimatedPose), Without<HasPoseEstimator>>,
) {
    for (odom, mut est) in &mut robots {
        est.0 = odom.pose;
    }
}

/// Adds the core systems (sensing, dead reckoning, waypoint tours, motion, odometry, trajectory
/// recording) to a tick schedule.
pub fn add_core_systems(schedule: &mut Schedule) {
    schedule.add_systems(cast_lidar_rays.in_set(SimSystems::Sense));
    schedule.add_systems(estimate_pose_from_odometry.in_set(SimSystems::Estimate));
    schedule.add_systems(follow_waypoints.in_set(SimSystems::Act));
    schedule.add_systems(
        (integrate_motion, update_odometry)
            .chain()
            .in_set(SimSystems::Integrate),
    );
    schedule.add_systems(record_trajectories.in_set(SimSystems::Record));
}

/// Free start poses for `count` extra robots near `anchor`: the clear cells of the reachable
/// free space in order of distance from it (deterministic), each clear of walls and of every
/// robot already placed by a margin.
pub fn extra_start_poses(
    world: &StaticWorld,
    free: &rove_engine::grid::OccupancyGrid,
    placed: &[(Pose2, Vec2)],
    anchor: Pose2,
    half_extents_m: Vec2,
    count: usize,
) -> Vec<Pose2> {
    let g = free.geometry;
    let margin = Vec2::splat(0.25);
    let mut candidates: Vec<(u64, usize)> = (0..g.len())
        .filter(|&i| free.cells[i] == Occupancy::Free)
        .map(|i| {
            let (x, y) = g.coords(i);
            let d = (g.cell_center(x, y) - anchor.translation()).length();
            (((d * 1000.0) as u64), i)
        })
        .collect();
    candidates.sort_unstable();
    let mut placed: Vec<(Pose2, Vec2)> = placed.to_vec();
    let mut out = Vec::new();
    // Step through candidates coarsely: neighbouring cells are nearly the same pose.
    for (_, i) in candidates.into_iter().step_by(3) {
        if out.len() == count {
            break;
        }
        let (x, y) = g.coords(i);
        let c = g.cell_center(x, y);
        let pose = Pose2::new(c.x, c.y, anchor.theta);
        if world.collides_rectangle(&pose, half_extents_m + margin) {
            continue;
        }
        if placed
            .iter()
            .any(|(q, h)| rectangles_overlap(&pose, half_extents_m + margin, q, *h + margin))
        {
            continue;
        }
        placed.push((pose, half_extents_m));
        out.push(pose);
    }
    out
}

/// The number of ticks of `dt_secs` a duration limit allows.
pub fn max_ticks(duration_secs: f64, dt_secs: f64) -> u64 {
    (duration_secs / dt_secs).ceil() as u64
}

/// Builds the simulation of a scene with the core systems. Further plugins (SLAM,
/// exploration, recording) add their systems to `run.sim.schedule` afterwards.
pub fn build_simulation(loaded: &LoadedScene, options: &RunOptions) -> Result<SimRun, SceneError> {
    let scene = &loaded.scene;
    let built = loaded.build_world()?;
    let seed = options.seed.unwrap_or(scene.seed);
    let duration = options.duration_secs.unwrap_or(scene.duration_secs);
    let mut robots = scene.robots.clone();
    if robots.is_empty() {
        return Err(SceneError::Invalid {
            path: loaded.path.clone(),
            line: rove_engine::scene::line_of(&loaded.text, "robots"),
            message: "the scene has no robots; add at least one to `robots: [...]`".into(),
        });
    }
    let starts: Vec<Vec2> = robots
        .iter()
        .map(|r| Vec2::new(r.start.x, r.start.y))
        .collect();
    let raster = built
        .world
        .rasterize(GROUND_TRUTH_CELL_M, GROUND_TRUTH_MARGIN_M);
    let (free, free_cells) = reachable_free(&raster, &starts);
    if let Some(n) = options.robots
        && n > robots.len()
    {
        let template = robots[0].clone();
        let placed: Vec<(Pose2, Vec2)> = robots
            .iter()
            .map(|r| (r.start.to_pose(), r.model.half_extents_m()))
            .collect();
        let poses = extra_start_poses(
            &built.world,
            &free,
            &placed,
            template.start.to_pose(),
            template.model.half_extents_m(),
            n - robots.len(),
        );
        if poses.len() < n - robots.len() {
            return Err(SceneError::Invalid {
                path: loaded.path.clone(),
                line: None,
                message: format!(
                    "only {} free start poses found for {} robots; ask for fewer robots",
                    robots.len() + poses.len(),
                    n
                ),
            });
        }
        let first_new = robots.len();
        for (k, pose) in poses.into_iter().enumerate() {
            let mut spec = template.clone();
            spec.name = rove_engine::scene::extra_robot_name(first_new + k);
            while robots.iter().any(|r| r.name == spec.name) {
                spec.name.push('_');
            }
            spec.start = rove_engine::scene::PoseSpec {
                x: pose.x,
                y: pose.y,
                theta_deg: pose.theta.to_degrees(),
            };
            spec.waypoints.clear();
            robots.push(spec);
        }
    } else if let Some(n) = options.robots {
        robots.truncate(n.max(1));
    }
    let names: Vec<&str> = robots.iter().map(|r| r.name.as_str()).collect();
    loaded.check_event_robots(&names)?;
    let mut sim = Simulation::new(scene.dt_secs);
    sim.world.insert_resource(WorldGeometry(built.world));
    sim.world.insert_resource(GroundTruthMap {
        grid: free,
        free_cells,
    });
    sim.world.insert_resource(SceneSeed(seed));
    let every = if options.trajectory_every_ticks == 0 {
        4
    } else {
        options.trajectory_every_ticks
    };
    sim.world.insert_resource(TrajectoryLog {
        every_ticks: every,
        rows: Vec::new(),
    });
    sim.world.insert_resource(RobotRoster::default());
    for spec in &robots {
        spawn_robot(&mut sim.world, spec);
    }
    add_core_systems(&mut sim.schedule);
    let mut attachments = RobotAttachments::default();
    if !options.core_only {
        let slam = crate::slam::HectorConfig::default();
        crate::slam::system::attach_slam(&mut sim.world, &slam);
        crate::slam::system::add_slam_systems(&mut sim.schedule);
        attachments.slam = Some(slam);
        if scene.behaviour == rove_engine::scene::Behaviour::Explore {
            attachments.explore = true;
            let settings = crate::explore::system::ExplorationSettings {
                stop_at_coverage: scene.stop_at_coverage,
                ..Default::default()
            };
            crate::explore::system::attach_exploration(&mut sim.world, settings);
            crate::explore::system::add_exploration_systems(&mut sim.schedule);
        }
    }
    sim.world.insert_resource(attachments);
    if !scene.events.is_empty() || !scene.doors.is_empty() || !scene.obstacles.is_empty() {
        crate::script::system::attach_timeline(&mut sim.world, loaded, built.static_segments)?;
        crate::script::system::add_timeline_systems(&mut sim.schedule);
    }
    let max_ticks = max_ticks(duration, scene.dt_secs);
    Ok(SimRun {
        sim,
        robots,
        seed,
        max_ticks,
    })
}

/// Fails the test when the run's tick schedule has an unordered pair of systems touching the
/// same data (bevy's ambiguity detection as an error).
#[cfg(test)]
pub(crate) fn assert_no_ambiguous_systems(run: &mut SimRun) {
    use bevy_ecs::schedule::{LogLevel, ScheduleBuildSettings};
    run.sim.schedule.set_build_settings(ScheduleBuildSettings {
        ambiguity_detection: LogLevel::Error,
        ..Default::default()
    });
    if let Err(err) = run.sim.schedule.initialize(&mut run.sim.world) {
        panic!("ambiguous system pairs: {err}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    pub(crate) const ROOM: &str = r#"Scene(
        name: "room",
        seed: 3,
        duration_secs: 5.0,
        world: Geometry(walls: [Polyline(points: [(-4, -3), (4, -3), (4, 3), (-4, 3)], closed: true), Box(center: (2, 0), size: (0.5, 0.5))]),
        robots: [Robot(name: "a", start: (x: -2, y: 0), waypoints: [(0, 1.5), (-2, -1.5)])],
    )"#;

    #[test]
    fn no_two_systems_touching_the_same_data_are_unordered() {
        let loaded =
            LoadedScene::from_text(Path::new("room.ron"), ROOM.into()).expect("scene parses");
        let mut run = build_simulation(&loaded, &RunOptions::default()).expect("builds");
        assert_no_ambiguous_systems(&mut run);
    }

    #[test]
    fn a_waypoint_tour_moves_the_robot_and_odometry_drifts() {
        let loaded =
            LoadedScene::from_text(Path::new("room.ron"), ROOM.into()).expect("scene parses");
        let mut run = build_simulation(&loaded, &RunOptions::default()).expect("builds");
        for _ in 0..run.max_ticks {
            run.sim.step();
        }
        let mut q = run
            .sim
            .world
            .query::<(&GroundTruthPose, &Odometry, &MotionStatus, &LaserScan)>();
        let (truth, odom, status, scan) = q.single(&run.sim.world).expect("one robot");
        assert!(status.distance_m > 2.0, "drove {} m", status.distance_m);
        assert!(
            truth.0 != odom.pose,
            "odometry is distinct from ground truth"
        );
        assert!(
            (truth.0.translation() - odom.pose.translation()).length() < 0.5,
            "but close"
        );
        assert_eq!(scan.ranges_m.len(), 1081);
    }

    #[test]
    fn extra_robots_are_placed_clear_of_everything() {
        let loaded =
            LoadedScene::from_text(Path::new("room.ron"), ROOM.into()).expect("scene parses");
        let mut run = build_simulation(
            &loaded,
            &RunOptions {
                robots: Some(4),
                ..Default::default()
            },
        )
        .expect("builds");
        let mut q = run.sim.world.query::<(&GroundTruthPose, &Body)>();
        let bodies: Vec<(Pose2, Vec2)> = q
            .iter(&run.sim.world)
            .map(|(p, b)| (p.0, b.0.half_extents_m()))
            .collect();
        assert_eq!(bodies.len(), 4);
        let world = &run.sim.world.resource::<WorldGeometry>().0;
        for (i, a) in bodies.iter().enumerate() {
            assert!(!world.collides_rectangle(&a.0, a.1), "robot {i} in a wall");
            for b in &bodies[..i] {
                assert!(!rectangles_overlap(&a.0, a.1, &b.0, b.1), "robots overlap");
            }
        }
    }
}
