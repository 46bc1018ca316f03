//! Turning a scene into a running simulation: the world resources, the plugins of the run
//! (body, LiDAR, trajectory log; SLAM, exploration and scripting as the scene asks), then one
//! entity per robot, to which the plugins' observers attach their per-robot state.

use crate::body::BodyPlugin;
use crate::explore::system::{ExplorationSettings, ExplorePlugin};
use crate::lidar::LidarPlugin;
use crate::robots::{RobotRoster, extra_start_poses, random_start_poses, spawn_robot};
use crate::script::system::ScriptPlugin;
use crate::slam::system::SlamPlugin;
use crate::trajectory::TrajectoryPlugin;
use rove_engine::components::*;
use rove_engine::math::{Pose2, Real, Vec2};
use rove_engine::scene::{Behaviour, LoadedScene, Placement, RobotSpec, SceneError};
use rove_engine::sim::Simulation;
use rove_engine::world::reachable_free;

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
    /// Only the core plugins: no SLAM, no exploration (robots dead-reckon; for benchmarks).
    pub core_only: bool,
    /// Replace the scene's exploration strategy.
    pub strategy: Option<rove_engine::scene::Strategy>,
    /// Turns loop closure on or off whatever the scene says (`--loop-closure`,
    /// `--no-loop-closure`).
    pub loop_closure: Option<bool>,
    /// Replaces the scene's `slam.known_starts` (`--unknown-starts`).
    pub known_starts: Option<bool>,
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

    /// The trajectory log as `rove run`'s `traj.csv` (ground truth included).
    pub fn trajectory_csv(&self) -> String {
        let names = self.robot_names();
        self.sim
            .world
            .resource::<crate::trajectory::TrajectoryLog>()
            .to_csv(self.sim.clock().dt_secs, &names)
    }

    /// The times any robot was stopped by a wall or another robot so far.
    pub fn contacts(&mut self) -> u32 {
        let mut q = self.sim.world.query::<&MotionStatus>();
        q.iter(&self.sim.world).map(|s| s.contacts).sum()
    }
}

/// The number of ticks of `dt_secs` a duration limit allows.
pub fn max_ticks(duration_secs: f64, dt_secs: f64) -> u64 {
    (duration_secs / dt_secs).ceil() as u64
}

/// The robots of a run: the scene's, truncated or extended to `options.robots` (extra robots
/// are copies of the first at free start poses near it).
fn run_robots(
    loaded: &LoadedScene,
    world: &rove_engine::world::StaticWorld,
    free: &rove_engine::grid::OccupancyGrid,
    options: &RunOptions,
) -> Result<Vec<RobotSpec>, SceneError> {
    let mut robots = loaded.scene.robots.clone();
    if robots.is_empty() {
        return Err(SceneError::Invalid {
            path: loaded.path.clone(),
            line: rove_engine::scene::line_of(&loaded.text, "robots"),
            message: "the scene has no robots; add at least one to `robots: [...]`".into(),
        });
    }
    let crowd = loaded.scene.crowd;
    let wanted = options.robots.or(crowd.map(|c| c.robots));
    if let Some(n) = wanted
        && n > robots.len()
    {
        let template = robots[0].clone();
        let placed: Vec<(Pose2, Vec2)> = robots
            .iter()
            .map(|r| (r.start.to_pose(), r.model.half_extents_m()))
            .collect();
        let poses = match crowd.map(|c| c.placement).unwrap_or_default() {
            Placement::Near => extra_start_poses(
                world,
                free,
                &placed,
                template.start.to_pose(),
                template.model.half_extents_m(),
                n - robots.len(),
            ),
            Placement::Random => random_start_poses(
                world,
                free,
                &placed,
                options.seed.unwrap_or(loaded.scene.seed),
                template.model.half_extents_m(),
                n - robots.len(),
            ),
        };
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
    } else if let Some(n) = wanted {
        robots.truncate(n.max(1));
    }
    Ok(robots)
}

/// Builds the simulation of a scene: the world resources, the plugins the scene asks for, then
/// its robots. Recording is one more plugin (`rove_systems::record::RecordPlugin`), added by
/// the runner that owns the files.
pub fn build_simulation(loaded: &LoadedScene, options: &RunOptions) -> Result<SimRun, SceneError> {
    let scene = &loaded.scene;
    let built = loaded.build_world()?;
    let seed = options.seed.unwrap_or(scene.seed);
    let duration = options.duration_secs.unwrap_or(scene.duration_secs);
    let starts: Vec<Vec2> = scene
        .robots
        .iter()
        .map(|r| Vec2::new(r.start.x, r.start.y))
        .collect();
    let raster = built
        .world
        .rasterize(GROUND_TRUTH_CELL_M, GROUND_TRUTH_MARGIN_M);
    let (free, free_cells) = reachable_free(&raster, &starts);
    let robots = run_robots(loaded, &built.world, &free, options)?;
    let names: Vec<&str> = robots.iter().map(|r| r.name.as_str()).collect();
    loaded.check_event_robots(&names)?;

    let mut sim = Simulation::new(scene.dt_secs);
    sim.world.insert_resource(WorldGeometry(built.world));
    sim.world.insert_resource(GroundTruthMap {
        grid: free,
        free_cells,
    });
    sim.world.insert_resource(SceneSeed(seed));
    sim.world.insert_resource(RobotRoster::default());
    let every_ticks = match options.trajectory_every_ticks {
        0 => 4,
        n => n,
    };
    sim.add_plugin(BodyPlugin)
        .add_plugin(LidarPlugin)
        .add_plugin(TrajectoryPlugin { every_ticks });
    if !options.core_only && scene.slam.enabled {
        let loop_closure = options.loop_closure.unwrap_or(scene.slam.loop_closure);
        let known_starts = options.known_starts.unwrap_or(scene.slam.known_starts);
        if !known_starts {
            sim.world.insert_resource(crate::robots::UnknownStarts);
        }
        sim.add_plugin(SlamPlugin {
            loop_closure: loop_closure.then(Default::default),
            alignment: (!known_starts).then(Default::default),
            ..SlamPlugin::default()
        });
        if scene.behaviour == Behaviour::Explore {
            let mut spec = scene.exploration;
            if let Some(strategy) = options.strategy {
                spec.strategy = strategy;
            }
            let lidar_range_m = robots.first().map_or(30.0, |r| r.lidar.range_max_m);
            sim.add_plugin(ExplorePlugin {
                settings: ExplorationSettings {
                    stop_at_coverage: scene.stop_at_coverage,
                    ..ExplorationSettings::from_spec(&spec, lidar_range_m, seed)
                },
            });
        }
    }
    if scene.behaviour == Behaviour::Wander {
        sim.add_plugin(crate::control::WanderPlugin);
    }
    if !scene.events.is_empty() || !scene.doors.is_empty() || !scene.obstacles.is_empty() {
        let script = ScriptPlugin::compile(loaded, built.static_segments, &sim.world)?;
        sim.add_plugin(script);
    }
    for spec in &robots {
        spawn_robot(&mut sim.world, spec);
    }
    let max_ticks = max_ticks(duration, scene.dt_secs);
    Ok(SimRun {
        sim,
        robots,
        seed,
        max_ticks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rove_engine::scan::LaserScan;
    use rove_engine::world::rectangles_overlap;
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
        run.sim.check_ambiguities().expect("no ambiguous systems");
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

    /// An 8 x 6 m room with two inner walls (a door between them) and a box, explored by two
    /// robots with a 3.5 m LiDAR, 60 s, with `strategy`.
    fn explore_rooms(strategy: Option<rove_engine::scene::Strategy>) -> (f64, u32, u32) {
        const ROOMS: &str = r#"Scene(
            name: "rooms",
            seed: 2,
            duration_secs: 60.0,
            world: Geometry(walls: [
                Polyline(points: [(-4, -3), (4, -3), (4, 3), (-4, 3)], closed: true),
                Segment((0, -3), (0, -0.6)), Segment((0, 0.6), (0, 3)),
                Box(center: (2, 1.5), size: (0.5, 0.5)),
            ]),
            robots: [Robot(name: "a", start: (x: -2, y: 0), lidar: (range_max_m: 3.5, beams: 541))],
        )"#;
        let loaded =
            LoadedScene::from_text(Path::new("rooms.ron"), ROOMS.into()).expect("scene parses");
        let mut run = build_simulation(
            &loaded,
            &RunOptions {
                robots: Some(2),
                strategy,
                ..Default::default()
            },
        )
        .expect("builds");
        run.run_to_end(|_| {});
        let coverage = run
            .sim
            .world
            .resource::<crate::explore::system::CoverageState>()
            .tracker
            .latest();
        let mut q = run.sim.world.query::<&MotionStatus>();
        let (walls, robots) = q.iter(&run.sim.world).fold((0, 0), |(w, r), s| {
            (w + s.wall_contacts, r + s.robot_contacts)
        });
        (coverage, walls, robots)
    }

    #[test]
    fn every_strategy_explores_two_rooms_without_touching_a_wall() {
        for strategy in rove_engine::scene::Strategy::ALL {
            let (coverage, walls, robots) = explore_rooms(Some(strategy));
            println!(
                "{}: coverage {coverage:.3}, wall contacts {walls}, robot contacts {robots}",
                strategy.name()
            );
            assert!(coverage > 0.9, "{}: coverage {coverage}", strategy.name());
            assert_eq!(walls, 0, "{}: wall contacts", strategy.name());
        }
    }

    #[test]
    fn an_unknown_strategy_or_exploration_field_names_its_line() {
        let scene = |exploration: &str| {
            format!(
                "Scene(\n    name: \"room\",\n    world: Geometry(walls: []),\n    robots: [Robot(name: \"a\", start: (x: 0, y: 0))],\n    exploration: {exploration},\n)"
            )
        };
        let ok = LoadedScene::from_text(Path::new("s.ron"), scene("(strategy: mmpf, gain: disc)"))
            .expect("a known strategy parses");
        assert_eq!(
            ok.scene.exploration.strategy,
            rove_engine::scene::Strategy::Mmpf
        );
        for bad in [
            "(strategy: spiral)",
            "(gain_radius: 3.0)",
            "(rrt_step_m: -1.0)",
        ] {
            let err = LoadedScene::from_text(Path::new("s.ron"), scene(bad))
                .expect_err(bad)
                .to_string();
            assert!(err.contains("s.ron:5"), "{bad}: {err}");
        }
        assert!(
            rove_engine::scene::Strategy::from_name("spiral")
                .unwrap_err()
                .contains("nearest, greedy, hungarian, anticlockwise, mmpf, rrt")
        );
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

    /// A crowd of small robots at random poses in the room, wandering with SLAM off.
    fn crowd_scene(seed: u64, robots: usize) -> LoadedScene {
        LoadedScene::from_text(Path::new("crowd.ron"), crowd_text(seed, robots))
            .expect("scene parses")
    }

    fn crowd_text(seed: u64, robots: usize) -> String {
        format!(
            r#"Scene(
                name: "crowd",
                seed: {seed},
                duration_secs: 5.0,
                behaviour: Wander,
                slam: (enabled: false),
                crowd: Some(Crowd(robots: {robots}, placement: Random)),
                world: Geometry(walls: [Polyline(points: [(-4, -3), (4, -3), (4, 3), (-4, 3)], closed: true), Box(center: (2, 0), size: (0.5, 0.5))]),
                robots: [Robot(name: "a", start: (x: -2, y: 0), model: (length_m: 0.44, width_m: 0.38, max_speed_mps: 0.5))],
            )"#
        )
    }

    fn start_poses(run: &mut SimRun) -> Vec<(u32, Pose2, Vec2)> {
        let mut q = run.sim.world.query::<(&Robot, &GroundTruthPose, &Body)>();
        let mut poses: Vec<(u32, Pose2, Vec2)> = q
            .iter(&run.sim.world)
            .map(|(r, p, b)| (r.index, p.0, b.0.half_extents_m()))
            .collect();
        poses.sort_by_key(|p| p.0);
        poses
    }

    #[test]
    fn a_crowd_starts_at_random_free_poses_that_the_seed_fixes() {
        let build = |seed| {
            build_simulation(&crowd_scene(seed, 30), &RunOptions::default()).expect("builds")
        };
        let mut run = build(1);
        let poses = start_poses(&mut run);
        assert_eq!(poses.len(), 30, "the crowd's count");
        let world = &run.sim.world.resource::<WorldGeometry>().0;
        for (i, a) in poses.iter().enumerate() {
            assert!(!world.collides_rectangle(&a.1, a.2), "robot {i} in a wall");
            for b in &poses[..i] {
                assert!(
                    !rectangles_overlap(&a.1, a.2, &b.1, b.2),
                    "robots {i} and {} overlap",
                    b.0
                );
            }
        }
        // Spread over the room and facing every way, not packed around the first robot.
        let xs: Vec<Real> = poses.iter().map(|p| p.1.x).collect();
        let spread = xs.iter().copied().fold(Real::MIN, Real::max)
            - xs.iter().copied().fold(Real::MAX, Real::min);
        assert!(spread > 5.0, "x spread {spread}");
        assert!(poses.iter().any(|p| p.1.theta < -1.0) && poses.iter().any(|p| p.1.theta > 1.0));
        assert_eq!(
            start_poses(&mut build(1)),
            poses,
            "the same seed, the same poses"
        );
        assert_ne!(
            start_poses(&mut build(2)),
            poses,
            "another seed, other poses"
        );
        // --robots overrides the crowd's count.
        let mut fewer = build_simulation(
            &crowd_scene(1, 30),
            &RunOptions {
                robots: Some(5),
                ..Default::default()
            },
        )
        .expect("builds");
        assert_eq!(start_poses(&mut fewer), poses[..5]);
        // Wanderers move, without SLAM.
        for _ in 0..run.max_ticks {
            run.sim.step();
        }
        assert!(
            !run.sim
                .world
                .contains_resource::<crate::slam::system::SlamSettings>()
        );
        let moved = run
            .sim
            .world
            .query::<&MotionStatus>()
            .iter(&run.sim.world)
            .filter(|s| s.distance_m > 0.3)
            .count();
        assert!(moved >= 20, "{moved} of 30 wanderers moved");
    }

    #[test]
    fn a_crowd_too_large_for_its_world_is_refused() {
        let err = build_simulation(&crowd_scene(1, 400), &RunOptions::default())
            .err()
            .expect("400 robots do not fit in a 8 x 6 m room");
        assert!(err.to_string().contains("free start poses"), "{err}");
        let text = crowd_text(1, 0);
        let err = LoadedScene::from_text(Path::new("crowd.ron"), text)
            .expect_err("a crowd of none is refused");
        let message = err.to_string();
        assert!(
            message.contains("crowd.ron:7") && message.contains("crowd.robots"),
            "{message}"
        );
        let text = crowd_text(1, 3).replace("behaviour: Wander,", "");
        let err = LoadedScene::from_text(Path::new("crowd.ron"), text)
            .expect_err("exploring without SLAM is refused");
        assert!(err.to_string().contains("exploration needs SLAM"), "{err}");
    }
}
