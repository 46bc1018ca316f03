//! The scene file's schema: the serde types of the RON description (a [`Scene`] and what it
//! holds), with their defaults.

use crate::math::{Pose2, Real, Vec2};
use crate::world::{Segment, rectangle_segments};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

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
    /// Optional: the number of robots to run with and where the extra ones start.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crowd: Option<CrowdSpec>,
    /// Ends the run once this fraction (0..1) of the reachable free area is mapped. Default none.
    #[serde(default)]
    pub stop_at_coverage: Option<f64>,
    /// How the robots choose where to explore: the strategy and its parameters. Default
    /// `Exploration()` (every field at its default).
    #[serde(default)]
    pub exploration: ExplorationSpec,
    /// The robots' SLAM: `slam: (loop_closure: true)` adds the pose-graph back end. Default
    /// `()` (Hector alone).
    #[serde(default)]
    pub slam: SlamSpec,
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

/// How exploring robots choose their goals (`exploration: (strategy: ...)` in a scene,
/// `rove run --strategy NAME`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Strategy {
    /// Each robot to its nearest frontier by path length, no coordination (Explore-Bench's
    /// cost-based baseline).
    Nearest,
    /// Burgard et al. 2005: the best utility (gain - weight x cost) first, the gain around
    /// goals already taken discounted for the next robots.
    Greedy,
    /// The optimal one-to-one assignment of the same utilities (Kuhn-Munkres).
    #[default]
    Hungarian,
    /// The seed paper's rule: frontiers on the robot's left (anticlockwise from its heading)
    /// first, nearest first; the right side only when the left has none.
    Anticlockwise,
    /// Explore-Bench's multi-robot potential field: frontiers attract (by gain over path
    /// length), teammates repel.
    Mmpf,
    /// Frontier points found by growing a rapidly-exploring random tree over the known free
    /// space (Umari and Mukhopadhyay 2017), fed to the Hungarian assignment.
    Rrt,
}

impl Strategy {
    /// Every strategy, in the order of the docs.
    pub const ALL: [Strategy; 6] = [
        Strategy::Nearest,
        Strategy::Greedy,
        Strategy::Hungarian,
        Strategy::Anticlockwise,
        Strategy::Mmpf,
        Strategy::Rrt,
    ];

    /// The name used in scenes, on the command line and in run folders.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Nearest => "nearest",
            Strategy::Greedy => "greedy",
            Strategy::Hungarian => "hungarian",
            Strategy::Anticlockwise => "anticlockwise",
            Strategy::Mmpf => "mmpf",
            Strategy::Rrt => "rrt",
        }
    }

    /// The strategy of `name`, or an error listing the names there are.
    pub fn from_name(name: &str) -> Result<Strategy, String> {
        Strategy::ALL
            .into_iter()
            .find(|s| s.name() == name.trim())
            .ok_or_else(|| {
                let names: Vec<&str> = Strategy::ALL.iter().map(|s| s.name()).collect();
                format!(
                    "unknown strategy `{}`; the strategies are {}",
                    name.trim(),
                    names.join(", ")
                )
            })
    }
}

/// How the information gain of a frontier is estimated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GainKind {
    /// The unknown area the LiDAR would see from the frontier's goal: rays cast over the map
    /// to the gain radius, stopped by occupied cells (unknown cells are taken as see-through).
    #[default]
    Visible,
    /// The unknown area within the gain radius of the goal, walls or not.
    Disc,
    /// The frontier's length.
    FrontierLength,
}

/// The scene's `slam` section.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlamSpec {
    /// Each robot runs SLAM (default true). Off, robots dead-reckon from odometry; exploration
    /// needs it on. Off suits crowds that only wander (Stage's benchmark).
    pub enabled: bool,
    /// The pose-graph back end over Hector SLAM (loop closure). Default false: in the
    /// simulation its corrections still cost wall contacts (see the README).
    pub loop_closure: bool,
    /// The robots know where their teammates started (default true): every robot's map frame is
    /// the world frame. False: each robot maps in its own frame (its start pose is the origin)
    /// and the team finds the relative transforms by matching scans against teammates' maps;
    /// until a robot is aligned with a teammate it explores alone.
    pub known_starts: bool,
}

impl Default for SlamSpec {
    fn default() -> Self {
        Self {
            enabled: true,
            loop_closure: false,
            known_starts: true,
        }
    }
}

/// The scene's `exploration` section: the strategy and its parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExplorationSpec {
    /// The goal choice. Default `hungarian`.
    pub strategy: Strategy,
    /// How a frontier's information gain is estimated. Default `visible`.
    pub gain: GainKind,
    /// The radius of the gain estimate, metres. Default none: the first robot's LiDAR range.
    pub gain_radius_m: Option<Real>,
    /// Gain (m^2 of unknown area) given up per metre of path. Default 0.5.
    pub cost_weight_per_m: Real,
    /// Hysteresis: a robot keeps its goal unless another is better by this much utility
    /// (m^2). Default 2.0.
    pub hysteresis: Real,
    /// `mmpf`: a teammate closer than this to a frontier repels from it, metres. Default none:
    /// twice the gain radius.
    pub repulsion_radius_m: Option<Real>,
    /// `mmpf`: the repulsion of a teammate at a frontier, metres of path it is worth. Default 5.
    pub repulsion_m: Real,
    /// `rrt`: tree growth steps per goal round. Default 400.
    pub rrt_iterations: u32,
    /// `rrt`: the tree's step length, metres. Default 0.5.
    pub rrt_step_m: Real,
}

impl Default for ExplorationSpec {
    fn default() -> Self {
        Self {
            strategy: Strategy::Hungarian,
            gain: GainKind::Visible,
            gain_radius_m: None,
            cost_weight_per_m: 0.5,
            hysteresis: 2.0,
            repulsion_radius_m: None,
            repulsion_m: 5.0,
            rrt_iterations: 400,
            rrt_step_m: 0.5,
        }
    }
}

/// What robots without a waypoint tour do.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Behaviour {
    /// Explore autonomously (frontier exploration on their own SLAM map).
    #[default]
    Explore,
    /// Stand still.
    Idle,
    /// Wander as Stage's benchmark robots do: drive ahead, turn away for a random while when
    /// something is close ahead or the robot is blocked (no planning, no exploration).
    Wander,
}

/// How many robots a scene runs with by default and where the copies of its first robot start.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Crowd", deny_unknown_fields)]
pub struct CrowdSpec {
    /// Robots in the run (the scene's own, then copies of the first); `--robots N` overrides it.
    pub robots: usize,
    /// Where the copies start. Default `Near`.
    #[serde(default)]
    pub placement: Placement,
}

/// Where the copies of the first robot start (for `crowd` and `--robots N`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Placement {
    /// On the free cells nearest the first robot, in order of distance (deterministic).
    #[default]
    Near,
    /// At uniformly random free poses (position and heading) of the area reachable from the
    /// first robot, drawn from the scene seed's placement stream, clear of walls and robots.
    Random,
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
        /// Simplify the walls' outline to within this many pixels (Douglas-Peucker): pixel
        /// staircases along slanted walls become slanted walls, which costs the ray casting far
        /// fewer segments. Default 0: the exact pixel outline.
        #[serde(default)]
        simplify_px: Real,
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
    /// Sets the exploration clearance (path inflation, goal distance field and frontier goal
    /// clearance: `ExplorationSettings::clearance_m`), metres.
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

/// A scene's `(x, y)` pair, metres, as a [`Vec2`].
pub(super) fn v(p: (Real, Real)) -> Vec2 {
    Vec2::new(p.0, p.1)
}
