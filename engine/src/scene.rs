//! Scenes: a human-writable RON description of a world, its robots and the run's limits.
//!
//! See `scenes/README.md` for the format with examples. Unknown fields are errors; every field
//! with a default may be left out. Paths inside a scene are relative to the scene file.

use crate::formats::nav2;
use crate::grid::OccupancyGrid;
use crate::math::{Pose2, Real, Vec2};
use crate::world::{Segment, StaticWorld, grid_boundary_segments, rectangle_segments};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The scene `rove run` uses when given none (embedded in the binary).
pub const DEFAULT_SCENE_NAME: &str = "office";

/// Why a scene could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The scene file could not be read.
    #[error("{path}: cannot read the scene: {source}")]
    Io {
        /// The scene file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The RON text does not parse or has an unknown or ill-typed field.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        /// The scene file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// The scene parses but describes something impossible.
    #[error("{path}{}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    Invalid {
        /// The scene file.
        path: PathBuf,
        /// 1-based line of the offending item, where it can be found.
        line: Option<usize>,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// A referenced map could not be loaded.
    #[error("{path}: world map: {source}")]
    Map {
        /// The scene file.
        path: PathBuf,
        /// The map reader's error (it names the map file and line).
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// A whole scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Short name, used for run folders.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Seed of every random stream of the run. Default 1.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Simulated time after which the run ends, seconds. Default 300.
    #[serde(default = "default_duration")]
    pub duration_secs: f64,
    /// Simulation step, seconds. Default 0.025 (the LiDAR's 40 Hz).
    #[serde(default = "default_dt")]
    pub dt_secs: f64,
    /// The static world.
    pub world: WorldSpec,
    /// The robots, in index order.
    pub robots: Vec<RobotSpec>,
    /// What the robots do when they have no waypoints. Default `Explore`.
    #[serde(default)]
    pub behaviour: Behaviour,
    /// Ends the run once this fraction (0..1) of the reachable free area is mapped. Default none.
    #[serde(default)]
    pub stop_at_coverage: Option<f64>,
    /// Named doors: walls that events open and close. Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub doors: Vec<DoorSpec>,
    /// Named movable obstacles. Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub obstacles: Vec<ObstacleSpec>,
    /// The timeline: events that fire on a time or a condition and act on the run. Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<EventSpec>,
}

fn default_seed() -> u64 {
    1
}
fn default_duration() -> f64 {
    300.0
}
fn default_dt() -> f64 {
    0.025
}

/// What robots without a waypoint tour do.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Behaviour {
    /// Explore autonomously (frontier exploration on their own SLAM map).
    #[default]
    Explore,
    /// Stand still.
    Idle,
}

/// Where the world geometry comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum WorldSpec {
    /// Walls given as geometry.
    Geometry {
        /// The walls.
        walls: Vec<WallSpec>,
    },
    /// A Nav2 map_server map (PGM + YAML); non-free cells are solid.
    Nav2Map {
        /// The YAML file, relative to the scene file.
        yaml: PathBuf,
    },
    /// A Moving AI `.map`; blocked cells are solid.
    MovingAiMap {
        /// The `.map` file, relative to the scene file.
        map: PathBuf,
        /// Side of one map cell, metres.
        cell_m: Real,
    },
    /// A floor-plan image (PNG): dark opaque pixels are solid, light or transparent ones free
    /// (see [`crate::formats::floor_plan`]).
    FloorPlan {
        /// The image file, relative to the scene file.
        image: PathBuf,
        /// Side of one pixel, metres.
        resolution_m: Real,
        /// World position of the image's lower-left corner, metres. Default (0, 0).
        #[serde(default)]
        origin: (Real, Real),
        /// Grey level (0-255) below which a pixel is solid. Default 128.
        #[serde(default = "default_dark_below")]
        dark_below: u8,
    },
}

fn default_dark_below() -> u8 {
    crate::formats::floor_plan::DEFAULT_DARK_BELOW
}

/// One piece of wall geometry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum WallSpec {
    /// A straight wall between two points, metres.
    Segment((Real, Real), (Real, Real)),
    /// Consecutive points joined by walls; `closed` joins the last to the first.
    Polyline {
        /// The points, metres.
        points: Vec<(Real, Real)>,
        /// Whether the last point joins the first. Default false.
        #[serde(default)]
        closed: bool,
    },
    /// A rectangle given by its centre, full size and rotation.
    Box {
        /// Centre, metres.
        center: (Real, Real),
        /// Full width and height, metres.
        size: (Real, Real),
        /// Rotation, degrees counter-clockwise. Default 0.
        #[serde(default)]
        angle_deg: Real,
    },
    /// A closed polygon.
    Polygon(Vec<(Real, Real)>),
}

/// A door: walls that are solid while the door is closed and absent while it is open.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Door", deny_unknown_fields)]
pub struct DoorSpec {
    /// Unique name among doors and obstacles (events refer to it).
    pub name: String,
    /// The door leaf (usually one `Segment` across the doorway), metres.
    pub walls: Vec<WallSpec>,
    /// Whether the door starts open. Default false (closed).
    #[serde(default)]
    pub open: bool,
}

/// A movable obstacle: a shape in its own frame placed at a pose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Obstacle", deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Unique name among doors and obstacles (events refer to it).
    pub name: String,
    /// The shape around the obstacle's origin.
    pub shape: ShapeSpec,
    /// Where the obstacle starts.
    pub pose: PoseSpec,
}

/// The outline of an obstacle in its own frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ShapeSpec {
    /// A rectangle centred on the origin, full width (along x) and height, metres.
    Box((Real, Real)),
    /// A closed polygon, metres in the obstacle's frame.
    Polygon(Vec<(Real, Real)>),
}

impl ShapeSpec {
    /// The outline's segments with the obstacle at `pose`.
    pub fn segments_at(&self, pose: &Pose2) -> Vec<Segment> {
        match self {
            ShapeSpec::Box(size) => {
                rectangle_segments(pose, Vec2::new(size.0 * 0.5, size.1 * 0.5)).to_vec()
            }
            ShapeSpec::Polygon(points) => {
                let n = points.len();
                let p = |i: usize| pose.transform_point(v(points[i % n]));
                (0..n).map(|i| Segment::new(p(i), p(i + 1))).collect()
            }
        }
    }
}

/// One event of the timeline: when its trigger holds it runs its actions, once (or, with
/// `repeat`, again every time the trigger turns from false to true).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Event", deny_unknown_fields)]
pub struct EventSpec {
    /// A name for messages and the recording. Default: `event<index>`.
    #[serde(default)]
    pub name: String,
    /// When the event fires.
    pub when: TriggerSpec,
    /// What it does, in order.
    #[serde(default)]
    pub then: Vec<ActionSpec>,
    /// Fire again each time the trigger becomes true after being false. Default false (once).
    #[serde(default)]
    pub repeat: bool,
}

/// When an event fires. Conditions are evaluated at the start of every tick (the `Script`
/// phase), on the state the previous tick left.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum TriggerSpec {
    /// Once simulated time reaches this many seconds.
    At(f64),
    /// Once the tick counter reaches this tick.
    Tick(u64),
    /// Every `secs` seconds of simulated time (at `secs`, `2 secs`, ...); always repeats.
    Every(f64),
    /// Once the union coverage of the robots' maps reaches this fraction (0..1].
    Coverage(f64),
    /// Once a robot's true position is within `tolerance_m` of `(x, y)`.
    Reached {
        /// The robot's name.
        robot: String,
        /// x, metres.
        x: Real,
        /// y, metres.
        y: Real,
        /// Distance that counts as reached, metres. Default 0.5.
        #[serde(default = "default_tolerance")]
        tolerance_m: Real,
    },
    /// Once a robot has been blocked (stopped by contact) for `for_secs` seconds in a row.
    Blocked {
        /// The robot's name.
        robot: String,
        /// How long it must have been blocked, seconds. Default 0 (any blocked tick).
        #[serde(default)]
        for_secs: f64,
    },
    /// A rhai expression or script returning a bool (see `scenes/README.md`).
    Script(String),
    /// A rhai script file (relative to the scene) returning a bool.
    ScriptFile(PathBuf),
}

fn default_tolerance() -> Real {
    0.5
}

/// What an event does.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ActionSpec {
    /// Adds a robot (waits while its start overlaps a robot).
    Spawn(RobotSpec),
    /// Removes a robot.
    Remove(String),
    /// Drives a robot to a point (straight, like waypoints), then it resumes its behaviour.
    Goal {
        /// The robot's name.
        robot: String,
        /// x, metres.
        x: Real,
        /// y, metres.
        y: Real,
    },
    /// Drives a robot along points in order, then it resumes its behaviour.
    Waypoints {
        /// The robot's name.
        robot: String,
        /// The points, metres.
        points: Vec<(Real, Real)>,
    },
    /// Opens a door.
    OpenDoor(String),
    /// Closes a door (waits while the door leaf would overlap a robot).
    CloseDoor(String),
    /// Moves an obstacle (waits while it would overlap a robot at its new pose).
    MoveObstacle {
        /// The obstacle's name.
        name: String,
        /// Its new pose.
        to: PoseSpec,
    },
    /// Sets a robot's top forward speed, m/s.
    SetMaxSpeed {
        /// The robot's name.
        robot: String,
        /// The new top speed, m/s (positive).
        mps: Real,
    },
    /// Sets the exploration clearance (path inflation and goal distance field), metres.
    SetInflation(Real),
    /// Sets (or, with `None`, clears) the coverage fraction that ends the run.
    SetStopAtCoverage(Option<f64>),
    /// Ends the run with this outcome (shown in `metrics.json` and the summary).
    End(String),
    /// A rhai script that calls action functions (see `scenes/README.md`).
    Script(String),
    /// A rhai script file (relative to the scene) that calls action functions.
    ScriptFile(PathBuf),
}

/// A start pose in a scene: metres and degrees.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Pose", deny_unknown_fields)]
pub struct PoseSpec {
    /// x, metres.
    pub x: Real,
    /// y, metres.
    pub y: Real,
    /// Heading, degrees counter-clockwise from +x. Default 0.
    #[serde(default)]
    pub theta_deg: Real,
}

impl PoseSpec {
    /// As a [`Pose2`] (radians).
    pub fn to_pose(&self) -> Pose2 {
        Pose2::new(self.x, self.y, self.theta_deg.to_radians())
    }
}

/// One robot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Robot", deny_unknown_fields)]
pub struct RobotSpec {
    /// Unique name; it prefixes the robot's topics and entity paths.
    pub name: String,
    /// Start pose.
    pub start: PoseSpec,
    /// Body and motion limits. Default: Husky A200.
    #[serde(default)]
    pub model: RobotModel,
    /// The planar LiDAR. Default: 270 degrees, 1081 beams, 0.1-30 m, 40 Hz, 0.01 m noise.
    #[serde(default)]
    pub lidar: LidarSpec,
    /// Odometry drift. Default: 2% of distance, 2% of rotation.
    #[serde(default)]
    pub odometry: OdometryNoise,
    /// A scripted tour of points (metres) driven in order before anything else. Default none.
    #[serde(default)]
    pub waypoints: Vec<(Real, Real)>,
}

/// A differential-drive robot's body and limits. Defaults are the Husky A200's.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Model", deny_unknown_fields, default)]
pub struct RobotModel {
    /// Footprint length along the heading, metres. Default 0.987.
    pub length_m: Real,
    /// Footprint width, metres. Default 0.570.
    pub width_m: Real,
    /// Top forward speed, m/s. Default 1.0.
    pub max_speed_mps: Real,
    /// Top reverse speed, m/s. Default 0.5.
    pub max_reverse_mps: Real,
    /// Linear acceleration limit, m/s^2. Default 1.5.
    pub max_accel_mps2: Real,
    /// Top turn rate, rad/s. Default 2.0.
    pub max_turn_rate_rps: Real,
    /// Angular acceleration limit, rad/s^2. Default 6.0.
    pub max_turn_accel_rps2: Real,
}

impl Default for RobotModel {
    fn default() -> Self {
        Self {
            length_m: 0.987,
            width_m: 0.570,
            max_speed_mps: 1.0,
            max_reverse_mps: 0.5,
            max_accel_mps2: 1.5,
            max_turn_rate_rps: 2.0,
            max_turn_accel_rps2: 6.0,
        }
    }
}

impl RobotModel {
    /// Half extents of the footprint rectangle (x along the heading), metres.
    pub fn half_extents_m(&self) -> Vec2 {
        Vec2::new(self.length_m * 0.5, self.width_m * 0.5)
    }

    /// Radius of the largest circle inside the footprint, metres.
    pub fn inscribed_radius_m(&self) -> Real {
        self.length_m.min(self.width_m) * 0.5
    }

    /// Radius of the smallest circle around the footprint, metres.
    pub fn circumscribed_radius_m(&self) -> Real {
        self.half_extents_m().length()
    }
}

/// A planar LiDAR.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Lidar", deny_unknown_fields, default)]
pub struct LidarSpec {
    /// First beam angle, degrees. Default -135.
    pub angle_min_deg: Real,
    /// Last beam angle, degrees. Default 135.
    pub angle_max_deg: Real,
    /// Number of beams. Default 1081.
    pub beams: u32,
    /// Shortest range, metres. Default 0.1.
    pub range_min_m: Real,
    /// Longest range, metres. Default 30.
    pub range_max_m: Real,
    /// Scan rate, Hz. Default 40.
    pub rate_hz: Real,
    /// Standard deviation of Gaussian range noise, metres. Default 0.01.
    pub noise_std_m: Real,
}

impl Default for LidarSpec {
    fn default() -> Self {
        Self {
            angle_min_deg: -135.0,
            angle_max_deg: 135.0,
            beams: 1081,
            range_min_m: 0.1,
            range_max_m: 30.0,
            rate_hz: 40.0,
            noise_std_m: 0.01,
        }
    }
}

/// Odometry drift, proportional to motion (the odometry motion model of Thrun et al.).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Odometry", deny_unknown_fields, default)]
pub struct OdometryNoise {
    /// Translation error std per metre travelled. Default 0.02.
    pub trans_per_m: Real,
    /// Translation error std per radian turned, metres. Default 0.0.
    pub trans_per_rad: Real,
    /// Rotation error std per radian turned. Default 0.02.
    pub rot_per_rad: Real,
    /// Rotation error std per metre travelled, radians. Default 0.01.
    pub rot_per_m: Real,
}

impl Default for OdometryNoise {
    fn default() -> Self {
        Self {
            trans_per_m: 0.02,
            trans_per_rad: 0.0,
            rot_per_rad: 0.02,
            rot_per_m: 0.01,
        }
    }
}

/// A scene loaded from a file (or the embedded default), with the folder its paths are
/// relative to and its text (for error line lookup).
#[derive(Clone, Debug)]
pub struct LoadedScene {
    /// The parsed scene.
    pub scene: Scene,
    /// Where it came from (`<embedded>/office.ron` for the default).
    pub path: PathBuf,
    /// The RON text.
    pub text: String,
}

/// The name `--robots N` gives the extra robot at `index` (the scene's robots come first;
/// a name a scene robot already has gets a `_` appended).
pub fn extra_robot_name(index: usize) -> String {
    format!("robot{index}")
}

/// The robots `event` names (by its trigger, then its actions in order; not those it spawns),
/// the one list both the scene check and the run's check go by.
fn robots_named_by(event: &EventSpec) -> Vec<&str> {
    let mut names = Vec::new();
    if let TriggerSpec::Reached { robot, .. } | TriggerSpec::Blocked { robot, .. } = &event.when {
        names.push(robot.as_str());
    }
    for a in &event.then {
        if let ActionSpec::Remove(robot)
        | ActionSpec::Goal { robot, .. }
        | ActionSpec::Waypoints { robot, .. }
        | ActionSpec::SetMaxSpeed { robot, .. } = a
        {
            names.push(robot.as_str());
        }
    }
    names
}

/// The index of the extra robot `--robots N` would name `name`, for a scene of `scene_robots`
/// robots (`None` for any other name).
fn extra_robot_index(name: &str, scene_robots: usize) -> Option<usize> {
    let k: usize = name.strip_prefix("robot")?.parse().ok()?;
    (k >= scene_robots && extra_robot_name(k) == name).then_some(k)
}

/// The 1-based line of the first occurrence of `needle` in `text`.
pub fn line_of(text: &str, needle: &str) -> Option<usize> {
    text.find(needle)
        .map(|at| text[..at].lines().count().max(1) + usize::from(text[..at].ends_with('\n')))
}

/// The 1-based line of the `n`-th (0-based) occurrence of `needle` in `text`.
pub fn line_of_nth(text: &str, needle: &str, n: usize) -> Option<usize> {
    let (at, _) = text.match_indices(needle).nth(n)?;
    Some(text[..at].matches('\n').count() + 1)
}

impl LoadedScene {
    /// Reads and parses a scene file, then validates its numbers.
    pub fn from_file(path: &Path) -> Result<Self, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_text(path, text)
    }

    /// Parses scene text that claims to come from `path`, then validates its numbers.
    pub fn from_text(path: &Path, text: String) -> Result<Self, SceneError> {
        let scene: Scene =
            ron::Options::default()
                .from_str(&text)
                .map_err(|e| SceneError::Parse {
                    path: path.to_path_buf(),
                    line: e.span.start.line,
                    column: e.span.start.col,
                    message: e.code.to_string(),
                })?;
        let loaded = Self {
            scene,
            path: path.to_path_buf(),
            text,
        };
        loaded.validate()?;
        Ok(loaded)
    }

    fn invalid(&self, needle: Option<&str>, message: String) -> SceneError {
        SceneError::Invalid {
            path: self.path.clone(),
            line: needle.and_then(|n| line_of(&self.text, n)),
            message,
        }
    }

    /// Checks the numbers that serde cannot: positive steps and ranges, beams, unique names.
    #[expect(
        clippy::neg_cmp_op_on_partial_ord,
        reason = "`!(x > 0.0)` also rejects NaN, which `x <= 0.0` would let through"
    )]
    pub fn validate(&self) -> Result<(), SceneError> {
        let s = &self.scene;
        if !(s.dt_secs > 0.0 && s.dt_secs <= 1.0) {
            return Err(self.invalid(
                Some("dt_secs"),
                format!("dt_secs must be in (0, 1], found {}", s.dt_secs),
            ));
        }
        if !(s.duration_secs > 0.0 && s.duration_secs.is_finite()) {
            return Err(self.invalid(
                Some("duration_secs"),
                format!("duration_secs must be positive, found {}", s.duration_secs),
            ));
        }
        if let Some(c) = s.stop_at_coverage
            && !(c > 0.0 && c <= 1.0)
        {
            return Err(self.invalid(
                Some("stop_at_coverage"),
                format!("stop_at_coverage is a fraction in (0, 1], found {c}"),
            ));
        }
        if let WorldSpec::MovingAiMap { cell_m, .. } = &s.world
            && !(*cell_m > 0.0)
        {
            return Err(self.invalid(
                Some("cell_m"),
                format!("cell_m must be positive, found {cell_m}"),
            ));
        }
        if let WorldSpec::FloorPlan { resolution_m, .. } = &s.world
            && !(*resolution_m > 0.0 && resolution_m.is_finite())
        {
            return Err(self.invalid(
                Some("resolution_m"),
                format!("resolution_m (metres per pixel) must be positive, found {resolution_m}"),
            ));
        }
        for (i, r) in s.robots.iter().enumerate() {
            let at = format!("\"{}\"", r.name);
            let here = Some(at.as_str());
            let who = format!("robot {i} \"{}\"", r.name);
            if s.robots[..i].iter().any(|o| o.name == r.name) {
                return Err(self.invalid(
                    here,
                    format!("{who}: the name is used twice; give each robot its own name"),
                ));
            }
            self.validate_robot(r, &who)?;
        }
        self.validate_timeline()
    }

    /// Checks one robot's name and numbers; `who` names it in messages.
    #[expect(
        clippy::neg_cmp_op_on_partial_ord,
        reason = "`!(x > 0.0)` also rejects NaN, which `x <= 0.0` would let through"
    )]
    fn validate_robot(&self, r: &RobotSpec, who: &str) -> Result<(), SceneError> {
        let at = format!("\"{}\"", r.name);
        let here = Some(at.as_str());
        if r.name.is_empty()
            || !r
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_')
        {
            return Err(self.invalid(
                here,
                format!("{who}: names use letters, digits and _ only (they become topic names)"),
            ));
        }
        let l = &r.lidar;
        if l.beams == 0 {
            return Err(self.invalid(
                here,
                format!("{who}: lidar.beams is 0; a LiDAR needs at least one beam"),
            ));
        }
        if !(l.range_min_m >= 0.0) || !(l.range_max_m > l.range_min_m) {
            return Err(self.invalid(here, format!(
                    "{who}: lidar ranges must satisfy 0 <= range_min_m < range_max_m, found {} and {}",
                    l.range_min_m, l.range_max_m
                )));
        }
        if !(l.angle_max_deg >= l.angle_min_deg) || l.angle_max_deg - l.angle_min_deg > 360.0 {
            return Err(self.invalid(here, format!(
                    "{who}: lidar angles must satisfy angle_min_deg <= angle_max_deg within 360 degrees, found {} and {}",
                    l.angle_min_deg, l.angle_max_deg
                )));
        }
        if !(l.rate_hz > 0.0) || !(l.noise_std_m >= 0.0) {
            return Err(self.invalid(
                here,
                format!("{who}: lidar.rate_hz must be positive and noise_std_m non-negative"),
            ));
        }
        let m = &r.model;
        if !(m.length_m > 0.0
            && m.width_m > 0.0
            && m.max_speed_mps > 0.0
            && m.max_turn_rate_rps > 0.0)
        {
            return Err(self.invalid(
                here,
                format!("{who}: model sizes, speed and turn rate must be positive"),
            ));
        }
        if !(m.max_accel_mps2 > 0.0 && m.max_turn_accel_rps2 > 0.0 && m.max_reverse_mps >= 0.0) {
            return Err(self.invalid(
                here,
                format!("{who}: model acceleration limits must be positive"),
            ));
        }
        let o = &r.odometry;
        if [o.trans_per_m, o.trans_per_rad, o.rot_per_rad, o.rot_per_m]
            .iter()
            .any(|v| !(*v >= 0.0))
        {
            return Err(self.invalid(
                here,
                format!("{who}: odometry noise terms must be non-negative"),
            ));
        }
        Ok(())
    }

    /// The line of event `index` (its `Event(`), for messages.
    pub fn event_line(&self, index: usize) -> Option<usize> {
        line_of_nth(&self.text, "Event(", index)
    }

    fn invalid_event(&self, index: usize, message: String) -> SceneError {
        let name = &self.scene.events[index].name;
        let who = if name.is_empty() {
            format!("event {index}")
        } else {
            format!("event {index} \"{name}\"")
        };
        SceneError::Invalid {
            path: self.path.clone(),
            line: self.event_line(index),
            message: format!("{who}: {message}"),
        }
    }

    /// Checks doors, obstacles and events: unique names, known references, sensible numbers.
    #[expect(
        clippy::neg_cmp_op_on_partial_ord,
        reason = "`!(x > 0.0)` also rejects NaN, which `x <= 0.0` would let through"
    )]
    fn validate_timeline(&self) -> Result<(), SceneError> {
        let s = &self.scene;
        let mut items: Vec<&str> = Vec::new();
        for name in s
            .doors
            .iter()
            .map(|d| &d.name)
            .chain(s.obstacles.iter().map(|o| &o.name))
        {
            let at = format!("\"{name}\"");
            if name.is_empty() || items.contains(&name.as_str()) {
                return Err(self.invalid(
                    Some(&at),
                    format!("door or obstacle \"{name}\": give each door and obstacle its own non-empty name"),
                ));
            }
            items.push(name);
        }
        for d in &s.doors {
            if d.walls.iter().flat_map(wall_segments).next().is_none() {
                return Err(self.invalid(
                    Some(&format!("\"{}\"", d.name)),
                    format!(
                        "door \"{}\" has no walls; give it a Segment across the doorway",
                        d.name
                    ),
                ));
            }
        }
        for o in &s.obstacles {
            let ok = match &o.shape {
                ShapeSpec::Box((w, h)) => *w > 0.0 && *h > 0.0,
                ShapeSpec::Polygon(points) => points.len() >= 3,
            };
            if !ok {
                return Err(self.invalid(
                    Some(&format!("\"{}\"", o.name)),
                    format!(
                        "obstacle \"{}\": a Box needs a positive size, a Polygon at least 3 points",
                        o.name
                    ),
                ));
            }
        }
        // Every robot an event may name: the scene's and the spawned ones.
        let mut robots: Vec<&str> = s.robots.iter().map(|r| r.name.as_str()).collect();
        for (i, e) in s.events.iter().enumerate() {
            for a in &e.then {
                if let ActionSpec::Spawn(spec) = a {
                    if robots.contains(&spec.name.as_str()) {
                        return Err(self.invalid_event(i, format!(
                            "spawns robot \"{}\", a name already in use; give the new robot its own name",
                            spec.name
                        )));
                    }
                    if e.repeat || matches!(e.when, TriggerSpec::Every(_)) {
                        return Err(self.invalid_event(i, "a repeating event cannot spawn (robot names must stay unique); use one event per robot".into()));
                    }
                    robots.push(&spec.name);
                }
            }
        }
        // (A robot `--robots N` adds, such as "robot5", is checked when the run is built: see
        // `check_event_robots`.)
        let known_robot = |i: usize, name: &str| -> Result<(), SceneError> {
            if robots.contains(&name) || extra_robot_index(name, s.robots.len()).is_some() {
                Ok(())
            } else {
                Err(self.invalid_event(
                    i,
                    format!(
                        "no robot named \"{name}\" (robots: {}, or robot{} and on with --robots); fix the name",
                        robots.join(", "),
                        s.robots.len()
                    ),
                ))
            }
        };
        for (i, e) in s.events.iter().enumerate() {
            for name in robots_named_by(e) {
                known_robot(i, name)?;
            }
            match &e.when {
                TriggerSpec::At(t) if !(*t >= 0.0 && t.is_finite()) => {
                    return Err(
                        self.invalid_event(i, format!("At needs a time >= 0 seconds, found {t}"))
                    );
                }
                TriggerSpec::Every(t) if !(*t > 0.0 && t.is_finite()) => {
                    return Err(self
                        .invalid_event(i, format!("Every needs a period > 0 seconds, found {t}")));
                }
                TriggerSpec::Coverage(c) if !(*c > 0.0 && *c <= 1.0) => {
                    return Err(self
                        .invalid_event(i, format!("Coverage is a fraction in (0, 1], found {c}")));
                }
                TriggerSpec::Reached { tolerance_m, .. } if !(*tolerance_m > 0.0) => {
                    return Err(self.invalid_event(
                        i,
                        format!("Reached needs tolerance_m > 0, found {tolerance_m}"),
                    ));
                }
                TriggerSpec::Blocked { for_secs, .. }
                    if !(*for_secs >= 0.0 && for_secs.is_finite()) =>
                {
                    return Err(self.invalid_event(
                        i,
                        format!("Blocked needs for_secs >= 0, found {for_secs}"),
                    ));
                }
                _ => {}
            }
            for a in &e.then {
                let door = |name: &String| {
                    if s.doors.iter().any(|d| &d.name == name) {
                        Ok(())
                    } else {
                        Err(self.invalid_event(i, format!(
                            "no door named \"{name}\" (doors: {}); declare it in `doors: [...]` or fix the name",
                            s.doors.iter().map(|d| d.name.as_str()).collect::<Vec<_>>().join(", ")
                        )))
                    }
                };
                match a {
                    ActionSpec::Spawn(spec) => {
                        self.validate_robot(spec, &format!("spawned robot \"{}\"", spec.name))?
                    }
                    ActionSpec::Goal { x, y, .. } if !(x.is_finite() && y.is_finite()) => {
                        return Err(self.invalid_event(i, "Goal needs finite coordinates".into()));
                    }
                    ActionSpec::Waypoints { points, .. } if points.is_empty() => {
                        return Err(
                            self.invalid_event(i, "Waypoints needs at least one point".into())
                        );
                    }
                    ActionSpec::OpenDoor(name) | ActionSpec::CloseDoor(name) => door(name)?,
                    ActionSpec::MoveObstacle { name, .. }
                        if !s.obstacles.iter().any(|o| &o.name == name) =>
                    {
                        return Err(self.invalid_event(i, format!(
                            "no obstacle named \"{name}\"; declare it in `obstacles: [...]` or fix the name"
                        )));
                    }
                    ActionSpec::SetMaxSpeed { mps, .. } if !(*mps > 0.0) => {
                        return Err(self
                            .invalid_event(i, format!("SetMaxSpeed needs mps > 0, found {mps}")));
                    }
                    ActionSpec::SetInflation(m) if !(*m >= 0.0 && m.is_finite()) => {
                        return Err(self.invalid_event(
                            i,
                            format!("SetInflation needs metres >= 0, found {m}"),
                        ));
                    }
                    ActionSpec::SetStopAtCoverage(Some(c)) if !(*c > 0.0 && *c <= 1.0) => {
                        return Err(self.invalid_event(
                            i,
                            format!("SetStopAtCoverage is a fraction in (0, 1], found {c}"),
                        ));
                    }
                    ActionSpec::End(outcome) if outcome.trim().is_empty() => {
                        return Err(self.invalid_event(i, "End needs an outcome text".into()));
                    }
                    _ => {}
                }
            }
        }
        Ok(())
    }

    /// The robots the events name, as (event index, robot name), in event order.
    fn event_robot_references(&self) -> Vec<(usize, &str)> {
        let events = self.scene.events.iter().enumerate();
        events
            .flat_map(|(i, e)| robots_named_by(e).into_iter().map(move |name| (i, name)))
            .collect()
    }

    /// The fewest robots a run needs for every robot the events name: the scene's, or more
    /// when an event names one that only `--robots N` adds (robot5 needs 6).
    pub fn robots_events_need(&self) -> usize {
        let scene_robots = self.scene.robots.len();
        self.event_robot_references()
            .into_iter()
            .filter_map(|(_, name)| extra_robot_index(name, scene_robots))
            .map(|k| k + 1)
            .fold(scene_robots, usize::max)
    }

    /// Checks that every robot the events name is in a run with the robots `run_robots` (the
    /// scene's, less those `--robots N` left out, plus those it added) or spawned by an event:
    /// a scene may name a robot that only `--robots N` adds, such as "robot5", and a run with
    /// too few robots for it is refused before it starts, naming the event and the fix.
    pub fn check_event_robots(&self, run_robots: &[&str]) -> Result<(), SceneError> {
        let spawned = self
            .scene
            .events
            .iter()
            .flat_map(|e| &e.then)
            .filter_map(|a| match a {
                ActionSpec::Spawn(spec) => Some(spec.name.as_str()),
                _ => None,
            });
        let known: Vec<&str> = run_robots.iter().copied().chain(spawned).collect();
        for (i, name) in self.event_robot_references() {
            if known.contains(&name) {
                continue;
            }
            let needs = match extra_robot_index(name, self.scene.robots.len()) {
                Some(k) => format!("run it with --robots {} or more", k + 1),
                None => "run it with more robots (--robots) or fix the name".into(),
            };
            return Err(self.invalid_event(
                i,
                format!(
                    "names robot \"{name}\", which this run of {} robots does not have; {needs}",
                    run_robots.len()
                ),
            ));
        }
        Ok(())
    }

    /// The segments of the dynamic items as the scene starts: closed doors and obstacles.
    pub fn initial_dynamic_segments(&self) -> Vec<Segment> {
        let s = &self.scene;
        s.doors
            .iter()
            .filter(|d| !d.open)
            .flat_map(|d| d.walls.iter().flat_map(wall_segments))
            .chain(
                s.obstacles
                    .iter()
                    .flat_map(|o| o.shape.segments_at(&o.pose.to_pose())),
            )
            .collect()
    }

    /// Resolves a path written in the scene against the scene file's folder.
    pub fn resolve(&self, relative: &Path) -> PathBuf {
        if relative.is_absolute() {
            relative.to_path_buf()
        } else {
            self.path.parent().unwrap_or(Path::new(".")).join(relative)
        }
    }

    /// Builds the world (walls, closed doors, obstacles at their start poses); checks that every
    /// robot starts clear of them and of each other.
    pub fn build_world(&self) -> Result<BuiltWorld, SceneError> {
        let (segments, source_grid) = match &self.scene.world {
            WorldSpec::Geometry { walls } => (
                walls.iter().flat_map(wall_segments).collect::<Vec<_>>(),
                None,
            ),
            WorldSpec::Nav2Map { yaml } => {
                let grid = nav2::read_map(&self.resolve(yaml)).map_err(|e| SceneError::Map {
                    path: self.path.clone(),
                    source: Box::new(e),
                })?;
                (grid_boundary_segments(&grid), Some(grid))
            }
            WorldSpec::MovingAiMap { map, cell_m } => {
                let grid = crate::formats::movingai::MovingAiMap::read(self.resolve(map))
                    .map_err(|e| SceneError::Map {
                        path: self.path.clone(),
                        source: Box::new(e),
                    })?
                    .to_occupancy_grid(*cell_m, Vec2::ZERO);
                (grid_boundary_segments(&grid), Some(grid))
            }
            WorldSpec::FloorPlan {
                image,
                resolution_m,
                origin,
                dark_below,
            } => {
                use crate::formats::floor_plan::{FloorPlanOptions, read_floor_plan};
                let options = FloorPlanOptions {
                    resolution_m: *resolution_m,
                    origin_m: v(*origin),
                    dark_below: *dark_below,
                };
                // Reported as `Invalid` with the line of `FloorPlan`, so the message points at what to fix.
                let grid = read_floor_plan(&self.resolve(image), &options)
                    .map_err(|e| self.invalid(Some("FloorPlan"), format!("world map: {e}")))?;
                (grid_boundary_segments(&grid), Some(grid))
            }
        };
        if segments.is_empty() {
            return Err(self.invalid(
                Some("world"),
                "the world has no walls; add walls or a map".into(),
            ));
        }
        let static_segments = segments.clone();
        let mut segments = segments;
        segments.extend(self.initial_dynamic_segments());
        let world = StaticWorld::new(segments);
        let starts: Vec<Pose2> = self
            .scene
            .robots
            .iter()
            .map(|r| r.start.to_pose())
            .collect();
        for (i, r) in self.scene.robots.iter().enumerate() {
            let at = format!("\"{}\"", r.name);
            let pose = starts[i];
            let half = r.model.half_extents_m();
            if world.collides_rectangle(&pose, half) || !inside_bounds(&world, pose.translation()) {
                return Err(self.invalid(Some(&at), format!(
                    "robot \"{}\" starts inside or touching a wall at ({}, {}); move its start pose into free space",
                    r.name, r.start.x, r.start.y
                )));
            }
            if let Some(grid) = &source_grid
                && grid.at_world(pose.translation()) != crate::grid::Occupancy::Free
            {
                return Err(self.invalid(Some(&at), format!(
                    "robot \"{}\" starts on a cell of the map that is not free at ({}, {}); move its start pose",
                    r.name, r.start.x, r.start.y
                )));
            }
            for (j, other) in self.scene.robots[..i].iter().enumerate() {
                if crate::world::rectangles_overlap(
                    &pose,
                    half,
                    &starts[j],
                    other.model.half_extents_m(),
                ) {
                    return Err(self.invalid(
                        Some(&at),
                        format!(
                            "robot \"{}\" starts overlapping robot \"{}\"; move one of them",
                            r.name, other.name
                        ),
                    ));
                }
            }
        }
        Ok(BuiltWorld {
            world,
            source_grid,
            static_segments,
        })
    }
}

fn inside_bounds(world: &StaticWorld, p: Vec2) -> bool {
    p.x >= world.min_m.x && p.y >= world.min_m.y && p.x <= world.max_m.x && p.y <= world.max_m.y
}

/// The static world of a scene plus the grid it came from, when it came from a map.
#[derive(Debug)]
pub struct BuiltWorld {
    /// Walls, index and collision shape.
    pub world: StaticWorld,
    /// The source map, for map-based worlds.
    pub source_grid: Option<OccupancyGrid>,
    /// The walls that never change (`world` also holds the closed doors and the obstacles).
    pub static_segments: Vec<Segment>,
}

fn v(p: (Real, Real)) -> Vec2 {
    Vec2::new(p.0, p.1)
}

/// The segments of one wall item.
pub fn wall_segments(wall: &WallSpec) -> Vec<Segment> {
    match wall {
        WallSpec::Segment(a, b) => vec![Segment::new(v(*a), v(*b))],
        WallSpec::Polyline { points, closed } => {
            let mut out: Vec<Segment> = points
                .windows(2)
                .map(|w| Segment::new(v(w[0]), v(w[1])))
                .collect();
            if *closed && points.len() > 2 {
                out.push(Segment::new(v(points[points.len() - 1]), v(points[0])));
            }
            out
        }
        WallSpec::Box {
            center,
            size,
            angle_deg,
        } => rectangle_segments(
            &Pose2::new(center.0, center.1, angle_deg.to_radians()),
            Vec2::new(size.0 * 0.5, size.1 * 0.5),
        )
        .to_vec(),
        WallSpec::Polygon(points) => {
            let n = points.len();
            (0..n)
                .map(|i| Segment::new(v(points[i]), v(points[(i + 1) % n])))
                .collect()
        }
    }
}
