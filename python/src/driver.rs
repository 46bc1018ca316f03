//! The simulation driven from outside, one step at a time: a scene built exactly as `rove run`
//! builds it ([`build_simulation`]) plus [`ExternalControlPlugin`], actions applied before a
//! step, observations read after it. No Python in here: the bindings (`bindings.rs`) convert
//! and call; this is what `cargo test` checks without an interpreter.

use bevy_ecs::prelude::*;
use rove_engine::components::EstimatedPose;
use rove_engine::components::{
    GroundTruthPose, MotionStatus, Odometry, Robot, SimClock, VelocityCommand,
};
use rove_engine::grid::{Occupancy, OccupancyGrid};
use rove_engine::math::{Pose2, Real, Vec2};
use rove_engine::scan::LaserScan;
use rove_engine::scene::{Behaviour, LoadedScene, SceneError, Strategy};
use rove_systems::explore::system::{CoverageState, SharedMap};
use rove_systems::external::{ExternalControlPlugin, command_goal, commanded_goal, set_override};
use rove_systems::run_metrics::run_metrics_json;
use rove_systems::setup::{RunOptions, SimRun, build_simulation};
use rove_systems::slam::system::SlamState;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What can go wrong driving a simulation.
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    /// The scene does not load or build (the message names its file and line, as the CLI's).
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// An argument or action is not valid (what and why).
    #[error("{0}")]
    Invalid(String),
    /// A file could not be written, or the recording failed.
    #[error("{0}")]
    Output(String),
}

/// What one robot is told to do in a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    /// Its own behaviour (tour, exploration, a goal it was given, or standing still).
    Own,
    /// Drive with this velocity for the step's ticks (limited by the model as it is applied).
    Velocity {
        /// Forward speed, m/s.
        v_mps: Real,
        /// Turn rate, rad/s (counter-clockwise positive).
        omega_rps: Real,
    },
    /// Go to this point (world metres) with the built-in planner and follower; the robot keeps
    /// the goal over the next steps until it reaches it (or finds no path), then resumes its
    /// behaviour.
    Goal(Vec2),
}

impl Action {
    /// The action after checking its numbers are finite.
    pub fn checked(self) -> Result<Self, String> {
        let finite = match self {
            Action::Own => true,
            Action::Velocity { v_mps, omega_rps } => v_mps.is_finite() && omega_rps.is_finite(),
            Action::Goal(p) => p.is_finite(),
        };
        if finite {
            Ok(self)
        } else {
            let what = match self {
                Action::Own => String::new(),
                Action::Velocity { v_mps, omega_rps } => {
                    format!("(v, omega) = ({v_mps}, {omega_rps})")
                }
                Action::Goal(p) => format!("Goal({}, {})", p.x, p.y),
            };
            Err(format!(
                "{what}: an action's numbers must be finite (no NaN or infinity)"
            ))
        }
    }
}

/// How to build a simulation: the scene and the overrides of a run.
#[derive(Clone, Debug)]
pub struct DriverConfig {
    /// The scene, loaded.
    pub loaded: LoadedScene,
    /// The run's overrides (robot count, seed, strategy, duration; `core_only` for SLAM off).
    pub options: RunOptions,
    /// Threads of the simulation's own rayon pool; `None` uses rayon's global pool.
    pub threads: Option<usize>,
}

impl DriverConfig {
    /// A configuration from the Python API's arguments: `scene` is a path or a shipped scene
    /// name (`None`: the embedded office), `strategy` an exploration strategy's name, `slam`
    /// false for the core plugins only (no SLAM, no exploration: robots dead-reckon).
    pub fn new(
        scene: Option<&Path>,
        robots: Option<usize>,
        seed: Option<u64>,
        strategy: Option<&str>,
        threads: Option<usize>,
        slam: bool,
        duration_secs: Option<f64>,
    ) -> Result<Self, DriverError> {
        let loaded = rove_engine::scene::load_scene(scene)?;
        let strategy = strategy
            .map(|name| Strategy::from_name(name).map_err(DriverError::Invalid))
            .transpose()?;
        if robots == Some(0) {
            return Err(DriverError::Invalid(
                "robots=0: a run needs at least one robot".into(),
            ));
        }
        if threads == Some(0) {
            return Err(DriverError::Invalid(
                "threads=0: give at least one thread, or None for all cores".into(),
            ));
        }
        if let Some(d) = duration_secs
            && !(d.is_finite() && d > 0.0)
        {
            return Err(DriverError::Invalid(format!(
                "duration_secs={d}: must be a positive number of seconds"
            )));
        }
        Ok(Self {
            loaded,
            options: RunOptions {
                robots,
                seed,
                duration_secs,
                trajectory_every_ticks: 0,
                core_only: !slam,
                strategy,
                loop_closure: None,
                known_starts: None,
            },
            threads,
        })
    }
}

/// A live robot: its index, name and entity.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotHandle {
    /// Index in the run (the order of every per-robot list).
    pub index: u32,
    /// Unique name.
    pub name: String,
    /// Its entity.
    pub entity: Entity,
}

/// A trinary map as ROS holds it: `-1` unknown, `0` free, `100` occupied, row-major with row 0
/// at the bottom (the `origin_m` corner), as `nav_msgs/OccupancyGrid`.
#[derive(Clone, Debug, PartialEq)]
pub struct RosMap {
    /// Cell values, `width * height` of them.
    pub cells: Vec<i8>,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// World position of the lower-left corner of cell (0, 0), metres.
    pub origin_m: Vec2,
    /// Side of a cell, metres.
    pub resolution_m: Real,
}

impl RosMap {
    /// The ROS form of a trinary grid.
    pub fn from_grid(grid: &OccupancyGrid) -> Self {
        let snapshot = rove_systems::record::MapSnapshot::from_grid(grid);
        Self {
            cells: snapshot.occupancy_percent,
            width: grid.geometry.width,
            height: grid.geometry.height,
            origin_m: grid.geometry.origin_m,
            resolution_m: grid.geometry.cell_m,
        }
    }
}

/// One frontier of the shared map: its goal point and size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrontierInfo {
    /// The point a robot would be sent to, world metres.
    pub goal_m: Vec2,
    /// The mean of its cells, world metres.
    pub centroid_m: Vec2,
    /// Its length, cells.
    pub size_cells: u32,
}

/// A run with its recorders, when `record(dir)` asked for them.
#[cfg(feature = "record")]
struct Recording {
    out: PathBuf,
}

/// A simulation driven step by step.
pub struct Driver {
    config: DriverConfig,
    run: SimRun,
    pool: Option<rayon::ThreadPool>,
    robots: Vec<RobotHandle>,
    /// Robots whose velocity override this step set (cleared after the step).
    overridden: Vec<Entity>,
    /// Wall-clock seconds spent stepping since the last reset.
    wall_secs: f64,
    /// True when the scene can add or remove robots while it runs (scripts).
    scripted: bool,
    #[cfg(feature = "record")]
    recording: Option<Recording>,
}

impl Driver {
    /// Builds the simulation of `config`.
    pub fn new(config: DriverConfig) -> Result<Self, DriverError> {
        let pool = match config.threads {
            Some(n) => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .map_err(|e| DriverError::Invalid(format!("threads={n}: {e}")))?,
            ),
            None => None,
        };
        let run = Self::build(&config)?;
        let mut driver = Self {
            scripted: !config.loaded.scene.events.is_empty(),
            config,
            run,
            pool,
            robots: Vec::new(),
            overridden: Vec::new(),
            wall_secs: 0.0,
            #[cfg(feature = "record")]
            recording: None,
        };
        driver.refresh_robots();
        Ok(driver)
    }

    fn build(config: &DriverConfig) -> Result<SimRun, DriverError> {
        let mut run = build_simulation(&config.loaded, &config.options)?;
        run.sim.add_plugin(ExternalControlPlugin);
        Ok(run)
    }

    /// Builds the simulation again from the scene, with `seed` if given (and kept for later
    /// resets) or the seed in effect. A recording in progress is finished first.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<(), DriverError> {
        self.finish()?;
        if seed.is_some() {
            self.config.options.seed = seed;
        }
        self.run = Self::build(&self.config)?;
        self.wall_secs = 0.0;
        self.overridden.clear();
        self.refresh_robots();
        Ok(())
    }

    fn refresh_robots(&mut self) {
        let world = &mut self.run.sim.world;
        let mut q = world.query::<(Entity, &Robot)>();
        let mut robots: Vec<RobotHandle> = q
            .iter(world)
            .map(|(entity, r)| RobotHandle {
                index: r.index,
                name: r.name.clone(),
                entity,
            })
            .collect();
        robots.sort_by_key(|r| r.index);
        self.robots = robots;
    }

    /// The live robots, in index order.
    pub fn robots(&self) -> &[RobotHandle] {
        &self.robots
    }

    /// The position in [`Driver::robots`] of the robot called `name`.
    pub fn robot_position(&self, name: &str) -> Result<usize, DriverError> {
        self.robots
            .iter()
            .position(|r| r.name == name)
            .ok_or_else(|| {
                DriverError::Invalid(format!(
                    "no robot named {name:?}; the robots are {:?}",
                    self.robots.iter().map(|r| &r.name).collect::<Vec<_>>()
                ))
            })
    }

    /// The scene as loaded.
    pub fn loaded(&self) -> &LoadedScene {
        &self.config.loaded
    }

    /// The run (world and schedule), for what the driver does not wrap.
    pub fn run(&self) -> &SimRun {
        &self.run
    }

    /// The clock.
    pub fn clock(&self) -> SimClock {
        self.run.sim.clock()
    }

    /// True once the duration is used up or a system ended the run.
    pub fn is_finished(&self) -> bool {
        self.run.is_finished()
    }

    /// Why the run ended, once it has.
    pub fn outcome(&self) -> Option<String> {
        self.run.sim.outcome()
    }

    /// Sets the actions of the next step: `actions[k]` is for `robots()[k]`. Checked first, all
    /// or nothing: an error leaves every robot as it was.
    pub fn set_actions(&mut self, actions: &[Action]) -> Result<(), DriverError> {
        if actions.len() != self.robots.len() {
            return Err(DriverError::Invalid(format!(
                "{} actions for {} robots {:?}; give one per robot (None for its own behaviour)",
                actions.len(),
                self.robots.len(),
                self.robots.iter().map(|r| &r.name).collect::<Vec<_>>()
            )));
        }
        for (action, robot) in actions.iter().zip(&self.robots) {
            action
                .checked()
                .map_err(|e| DriverError::Invalid(format!("robot {:?}: {e}", robot.name)))?;
        }
        for (k, action) in actions.iter().enumerate() {
            self.set_action(k, *action);
        }
        Ok(())
    }

    /// Sets the action of robot `robots()[position]` for the next step (a checked action).
    pub fn set_action(&mut self, position: usize, action: Action) {
        let entity = self.robots[position].entity;
        let world = &mut self.run.sim.world;
        match action {
            Action::Own => {}
            Action::Velocity { v_mps, omega_rps } => {
                set_override(world, entity, Some(VelocityCommand { v_mps, omega_rps }));
                self.overridden.push(entity);
            }
            Action::Goal(goal) => {
                if commanded_goal(world, entity) != Some(goal) {
                    command_goal(world, entity, goal);
                }
            }
        }
    }

    /// Runs `ticks` ticks with the actions set (velocity commands hold for all of them), then
    /// clears the velocity overrides: the next step without an action is the robot's own.
    pub fn step(&mut self, ticks: u64) {
        let started = Instant::now();
        let sim = &mut self.run.sim;
        match &self.pool {
            Some(pool) => pool.install(|| {
                for _ in 0..ticks {
                    sim.step();
                }
            }),
            None => {
                for _ in 0..ticks {
                    sim.step();
                }
            }
        }
        self.wall_secs += started.elapsed().as_secs_f64();
        for entity in self.overridden.drain(..) {
            set_override(&mut self.run.sim.world, entity, None);
        }
        if self.scripted {
            self.refresh_robots();
        }
    }

    /// Steps with the robots' own behaviour until the run is finished, the clock reaches
    /// `until_secs`, or the union coverage reaches `until_coverage` (checked after each tick);
    /// returns the ticks run.
    pub fn run_until(&mut self, until_secs: Option<f64>, until_coverage: Option<f64>) -> u64 {
        let started = Instant::now();
        let run = &mut self.run;
        let mut ticks = 0;
        let mut body = || {
            while !run.is_finished()
                && until_secs.is_none_or(|t| run.sim.clock().time_secs() < t - 1e-9)
                && until_coverage.is_none_or(|c| coverage_of(run).is_none_or(|now| now < c))
            {
                run.sim.step();
                ticks += 1;
            }
        };
        match &self.pool {
            Some(pool) => pool.install(body),
            None => body(),
        }
        self.wall_secs += started.elapsed().as_secs_f64();
        if self.scripted {
            self.refresh_robots();
        }
        ticks
    }

    fn component<T: Component>(&self, position: usize) -> Option<&T> {
        self.run.sim.world.get::<T>(self.robots[position].entity)
    }

    /// The latest scan of robot `robots()[position]`.
    pub fn scan(&self, position: usize) -> &LaserScan {
        self.component::<LaserScan>(position)
            .expect("every robot has a LaserScan (spawn_robot)")
    }

    /// Where the robot believes it is (SLAM's estimate, or dead reckoning without SLAM).
    pub fn estimated_pose(&self, position: usize) -> Pose2 {
        self.component::<EstimatedPose>(position)
            .expect("every robot has an EstimatedPose (spawn_robot)")
            .0
    }

    /// Where the robot really is: for scoring and debugging, never for a policy.
    pub fn true_pose(&self, position: usize) -> Pose2 {
        self.component::<GroundTruthPose>(position)
            .expect("every robot has a GroundTruthPose (spawn_robot)")
            .0
    }

    /// The robot's wheel odometry pose.
    pub fn odometry(&self, position: usize) -> Pose2 {
        self.component::<Odometry>(position)
            .expect("every robot has Odometry (spawn_robot)")
            .pose
    }

    /// The robot's speed limits: forward speed (m/s) and turn rate (rad/s), each in both
    /// directions.
    pub fn limits(&self, position: usize) -> (Real, Real) {
        let model = self
            .component::<rove_engine::components::Body>(position)
            .expect("every robot has a Body (spawn_robot)")
            .0;
        (model.max_speed_mps, model.max_turn_rate_rps)
    }

    /// The robot's LiDAR as the scene describes it.
    pub fn lidar(&self, position: usize) -> rove_engine::scene::LidarSpec {
        self.component::<rove_engine::components::Lidar>(position)
            .expect("every robot has a Lidar (spawn_robot)")
            .spec
    }

    /// How often the robot was stopped by contact so far (walls and robots).
    pub fn contacts(&self, position: usize) -> u32 {
        self.component::<MotionStatus>(position)
            .expect("every robot has a MotionStatus (spawn_robot)")
            .contacts
    }

    /// The robot's own SLAM map (`None` with SLAM off or before its first scan).
    pub fn slam_map(&self, position: usize) -> Option<&OccupancyGrid> {
        self.component::<SlamState>(position)
            .and_then(|s| s.grid.as_ref())
    }

    /// The robot's own SLAM map's version (it increments when the map changes).
    pub fn slam_map_version(&self, position: usize) -> Option<u64> {
        self.component::<SlamState>(position).map(|s| s.map_version)
    }

    /// The team's merged map, when the run explores and a robot has a map.
    pub fn merged_map(&self) -> Option<&OccupancyGrid> {
        rove_systems::run_metrics::shared_map(&self.run)
    }

    /// The frontiers of the merged map, in their sorted order.
    pub fn frontiers(&self) -> Vec<FrontierInfo> {
        self.run
            .sim
            .world
            .get_resource::<SharedMap>()
            .and_then(|m| m.frontiers.as_ref())
            .map(|f| {
                f.frontiers()
                    .iter()
                    .map(|f| FrontierInfo {
                        goal_m: f.goal_m,
                        centroid_m: f.centroid_m,
                        size_cells: f.size_cells,
                    })
                    .collect()
            })
            .unwrap_or_default()
    }

    /// The union coverage of the reachable free area, as last measured (exploring runs only).
    pub fn coverage(&self) -> Option<f64> {
        coverage_of(&self.run)
    }

    /// Known (free or occupied) area of the robot's own SLAM map, or of the merged map for
    /// `None`, square metres; 0 before there is a map.
    pub fn known_area_m2(&self, position: Option<usize>) -> f64 {
        let grid = match position {
            Some(p) => self.slam_map(p),
            None => self.merged_map(),
        };
        grid.map_or(0.0, |g| {
            let known = g.cells.iter().filter(|c| **c != Occupancy::Unknown).count();
            known as f64 * (g.geometry.cell_m as f64).powi(2)
        })
    }

    /// The metrics of the run so far: `metrics.json`'s dictionary, with the wall time spent
    /// stepping since the last reset.
    pub fn metrics(&mut self) -> serde_json::Value {
        let name = self.config.loaded.scene.name.clone();
        run_metrics_json(&mut self.run, &name, self.wall_secs)
    }

    /// The trajectory log as `rove run`'s `traj.csv` (ground truth included: for scoring).
    pub fn trajectory_csv(&self) -> String {
        self.run.trajectory_csv()
    }

    /// Writes `metrics.json` and `traj.csv` into `out` (created if missing), as `rove run`
    /// names them.
    pub fn save(&mut self, out: &Path) -> Result<(), DriverError> {
        let metrics = self.metrics();
        std::fs::create_dir_all(out).map_err(|e| output_error(out, e))?;
        let traj = out.join("traj.csv");
        std::fs::write(&traj, self.trajectory_csv()).map_err(|e| output_error(&traj, e))?;
        let path = out.join("metrics.json");
        let text = serde_json::to_string_pretty(&metrics)
            .map_err(|e| DriverError::Output(format!("metrics: {e}")))?;
        std::fs::write(&path, text).map_err(|e| output_error(&path, e))
    }

    /// The exploration strategy's name of the run (`none` without exploration).
    pub fn strategy_name(&self) -> &'static str {
        let loaded = &self.config.loaded;
        if self.config.options.core_only || loaded.scene.behaviour != Behaviour::Explore {
            return "none";
        }
        self.config
            .options
            .strategy
            .unwrap_or(loaded.scene.exploration.strategy)
            .name()
    }

    /// Records the run into `out` as `rove run` does: `run.mcap` and `run.rrd` from the first
    /// tick, then, when the recording is finished ([`Driver::finish`]: on reset, close or
    /// drop), `record_stats.json`, `metrics.json`, `traj.csv`, the SLAM map and the coverage
    /// plot. Only before the first step.
    #[cfg(feature = "record")]
    pub fn record(&mut self, out: &Path) -> Result<(), DriverError> {
        if self.clock().tick != 0 {
            return Err(DriverError::Invalid(format!(
                "record({}): a recording starts at the first tick, and this run is at tick {}; call reset() first",
                out.display(),
                self.clock().tick
            )));
        }
        if self.recording.is_some() {
            return Err(DriverError::Invalid(
                "record(): this run is already being recorded".into(),
            ));
        }
        std::fs::create_dir_all(out).map_err(|e| output_error(out, e))?;
        let name = self.config.loaded.scene.name.clone();
        let strategy = self.strategy_name();
        rove_tools::commands::run::start_recording(&mut self.run, &name, strategy, out, None)
            .map_err(|e| DriverError::Output(format!("{e:#}")))?;
        self.recording = Some(Recording {
            out: out.to_path_buf(),
        });
        Ok(())
    }

    /// Finishes a recording in progress (see [`Driver::record`]); returns its folder.
    #[cfg(feature = "record")]
    pub fn finish(&mut self) -> Result<Option<PathBuf>, DriverError> {
        let Some(recording) = self.recording.take() else {
            return Ok(None);
        };
        let out = recording.out;
        let name = self.config.loaded.scene.name.clone();
        let dt = self.clock().dt_secs;
        use rove_tools::commands::run::{finish_recording, finish_run};
        finish_recording(&mut self.run, &out).map_err(|e| DriverError::Output(format!("{e:#}")))?;
        finish_run(&mut self.run, &name, dt, self.wall_secs, &out)
            .map_err(|e| DriverError::Output(format!("{e:#}")))?;
        Ok(Some(out))
    }

    /// Without the `record` feature there is never a recording to finish.
    #[cfg(not(feature = "record"))]
    pub fn finish(&mut self) -> Result<Option<PathBuf>, DriverError> {
        Ok(None)
    }
}

#[cfg(feature = "record")]
impl Drop for Driver {
    fn drop(&mut self) {
        if let Err(err) = self.finish() {
            // No caller is left to return it to.
            eprintln!("rove: finishing the recording failed: {err}");
        }
    }
}

fn coverage_of(run: &SimRun) -> Option<f64> {
    run.sim
        .world
        .get_resource::<CoverageState>()
        .filter(|c| !c.tracker.samples().is_empty())
        .map(|c| c.tracker.latest())
}

fn output_error(path: &Path, err: std::io::Error) -> DriverError {
    DriverError::Output(format!("{}: cannot write: {err}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn office(slam: bool, robots: Option<usize>) -> Driver {
        let config = DriverConfig::new(None, robots, Some(1), None, Some(1), slam, Some(5.0))
            .expect("the embedded office loads");
        Driver::new(config).expect("the office builds")
    }

    #[test]
    fn bad_actions_are_refused_whole() {
        let mut d = office(false, Some(2));
        let nan = Action::Velocity {
            v_mps: Real::NAN,
            omega_rps: 0.0,
        };
        let err = d
            .set_actions(&[Action::Own, nan])
            .expect_err("NaN is refused");
        assert!(err.to_string().contains("finite"), "{err}");
        let err = d
            .set_actions(&[Action::Own])
            .expect_err("one action for two robots");
        assert!(err.to_string().contains("1 actions for 2 robots"), "{err}");
        assert!(d.robot_position("nobody").is_err());
        d.step(1);
    }

    #[test]
    fn a_velocity_holds_for_its_step_only() {
        let mut d = office(false, None);
        let start = d.true_pose(0);
        d.set_actions(&[Action::Velocity {
            v_mps: 0.0,
            omega_rps: 1.0,
        }])
        .expect("a valid action");
        d.step(40);
        let turned = d.true_pose(0);
        assert!(
            rove_engine::math::wrap_angle(turned.theta - start.theta).abs() > 0.5,
            "turned: {start:?} -> {turned:?}"
        );
        // No SLAM, no exploration: without an action the robot stands (after braking).
        d.step(40);
        let before = d.true_pose(0);
        d.step(40);
        assert_eq!(before, d.true_pose(0), "stands once the override is gone");
        assert_eq!(d.scan(0).ranges_m.len(), 1081);
    }

    #[test]
    fn steps_without_actions_give_the_run_of_rove_run() {
        let config = DriverConfig::new(None, None, Some(3), None, Some(2), true, Some(4.0))
            .expect("the embedded office loads");
        let mut stepped = Driver::new(config.clone()).expect("builds");
        while !stepped.is_finished() {
            stepped.set_actions(&[Action::Own]).expect("valid");
            stepped.step(1);
        }
        let mut plain = build_simulation(&config.loaded, &config.options).expect("builds");
        plain.run_to_end(|_| {});
        let csv = plain.trajectory_csv();
        assert_eq!(stepped.trajectory_csv(), csv);
        stepped.reset(None).expect("resets");
        assert_eq!(stepped.clock().tick, 0);
        stepped.run_until(None, None);
        assert_eq!(stepped.trajectory_csv(), csv, "a reset run is the same run");
    }
}
