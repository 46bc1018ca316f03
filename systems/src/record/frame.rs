//! The per-tick record frame, the sink trait the recorders implement, and the systems of the
//! `Record` phase that fill the frame and hand it to the sinks.

use bevy_ecs::prelude::*;
use rove_engine::components::{
    Body, BodyVelocity, EstimatedPose, GroundTruthMap, GroundTruthPose, Lidar, Odometry, Robot,
    SimClock, WorldGeometry,
};
use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
use rove_engine::math::{Pose2, Vec2};
use rove_engine::scan::LaserScan;
use rove_engine::sim::{SimPlugin, SimSystems, Simulation};
use rove_engine::world::Segment;
use std::sync::Arc;

/// A map as the recorders store it: ROS `nav_msgs/OccupancyGrid` cell values (`-1` unknown,
/// `0..=100` occupancy in percent), row-major, row 0 at the bottom (`geometry.origin_m` is the
/// lower-left corner), exactly as `OccupancyGrid` in `rove_engine::grid`.
#[derive(Clone, Debug, PartialEq)]
pub struct MapSnapshot {
    /// Placement and size.
    pub geometry: GridGeometry,
    /// Cell values, `geometry.len()` of them.
    pub occupancy_percent: Vec<i8>,
}

impl MapSnapshot {
    /// A trinary grid: unknown -1, free 0, occupied 100.
    pub fn from_grid(grid: &OccupancyGrid) -> Self {
        // Unknown and free are their discriminant minus one (checked at compile time below):
        // a select instead of a three-way match lets the compiler vectorise the loop, 16 times
        // faster on a map of 10^6 cells, converted on the simulation thread.
        const _: () = assert!(
            Occupancy::Unknown as i8 - 1 == -1 && Occupancy::Free as i8 - 1 == 0,
            "from_grid's select relies on these discriminants"
        );
        let occupancy_percent = grid
            .cells
            .iter()
            .map(|c| {
                if *c == Occupancy::Occupied {
                    100
                } else {
                    *c as i8 - 1
                }
            })
            .collect();
        Self {
            geometry: grid.geometry,
            occupancy_percent,
        }
    }

    /// The known part of `grid` as [`MapSnapshot::from_grid`] gives it: the bounding box of the
    /// known (free or occupied) cells, grown by `margin` cells on every side and rounded out to
    /// multiples of `align` cells (so that the snapshot keeps its geometry while exploration
    /// stays inside), clamped to the grid. A grid with no known cell is given whole.
    ///
    /// What it leaves out is unknown, which a map message says by not covering it: a SLAM grid
    /// sized for the whole floor was three quarters unknown cells when recorded whole at 1 Hz
    /// (96 of the office run's 164 MB of messages, before compression).
    pub fn from_grid_cropped(grid: &OccupancyGrid, margin: u32, align: u32) -> Self {
        let g = grid.geometry;
        let (w, h) = (g.width as usize, g.height as usize);
        // Unknown is 0 (checked above): a row or a column is known somewhere iff the OR of its
        // cells is not 0, which the compiler vectorises (no early exit).
        let mut columns = vec![0u8; w];
        let (mut y0, mut y1) = (usize::MAX, 0);
        for (y, row) in grid.cells.chunks_exact(w.max(1)).enumerate() {
            let mut any = 0u8;
            for (mask, c) in columns.iter_mut().zip(row) {
                *mask |= *c as u8;
                any |= *c as u8;
            }
            if any != 0 {
                y0 = y0.min(y);
                y1 = y;
            }
        }
        let x0 = columns.iter().position(|m| *m != 0);
        let x1 = columns.iter().rposition(|m| *m != 0);
        let (Some(x0), Some(x1)) = (x0, x1) else {
            return Self::from_grid(grid);
        };
        let (m, a) = (margin as usize, align.max(1) as usize);
        let lo = |v: usize| v.saturating_sub(m) / a * a;
        let hi = |v: usize, size: usize| ((v + m + 1).div_ceil(a) * a).min(size);
        let (cx0, cy0, cx1, cy1) = (lo(x0), lo(y0), hi(x1, w), hi(y1, h));
        let mut occupancy_percent = Vec::with_capacity((cx1 - cx0) * (cy1 - cy0));
        for row in grid.cells[cy0 * w..cy1 * w].chunks_exact(w) {
            occupancy_percent.extend(row[cx0..cx1].iter().map(|c| {
                if *c == Occupancy::Occupied {
                    100
                } else {
                    *c as i8 - 1
                }
            }));
        }
        Self {
            geometry: GridGeometry::new(
                g.origin_m + Vec2::new(cx0 as f32, cy0 as f32) * g.cell_m,
                g.cell_m,
                (cx1 - cx0) as u32,
                (cy1 - cy0) as u32,
            ),
            occupancy_percent,
        }
    }

    /// A probabilistic grid from log-odds (0 = never observed, shown as unknown).
    pub fn from_log_odds(geometry: GridGeometry, log_odds: &[f32]) -> Self {
        let occupancy_percent = log_odds
            .iter()
            .map(|l| {
                if *l == 0.0 || !l.is_finite() {
                    -1
                } else {
                    let p = 1.0 / (1.0 + (-l).exp());
                    (p * 100.0).round().clamp(0.0, 100.0) as i8
                }
            })
            .collect();
        Self {
            geometry,
            occupancy_percent,
        }
    }
}

/// How much a [`RecordEvent`] matters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EventLevel {
    /// Something happened as planned (an event fired, a path was reached).
    #[default]
    Info,
    /// Something went wrong and is being handled (a robot blocked, a recovery).
    Warn,
    /// Something ended the run or a part of it (a script error).
    Error,
}

/// A line of the run's event log: what happened at this tick, and who says so.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecordEvent {
    /// `script`, or the name of the robot the line is about.
    pub source: String,
    /// How much it matters.
    pub level: EventLevel,
    /// What happened, one line.
    pub text: String,
}

/// One robot's streams this tick.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RobotFrame {
    /// Index in the scene (the order of `RecordFrame::robots`).
    pub index: u32,
    /// Unique name; the ROS namespace and the Rerun entity of the robot.
    pub name: String,
    /// Half length and half width of the body, m.
    pub half_extents_m: Vec2,
    /// True when the LiDAR fired this tick and `scan` is new.
    pub scan_fresh: bool,
    /// The latest scan (in the robot frame), taken at `scan.stamp_secs`.
    pub scan: LaserScan,
    /// The robot's pose estimate at the instant of the latest scan (where its points lie in the
    /// map frame; `estimate` is one tick of motion later).
    pub scan_estimate: Pose2,
    /// Time between scans, s.
    pub scan_period_secs: f64,
    /// Wheel odometry pose in the odometry frame.
    pub odometry: Pose2,
    /// Body velocity (forward m/s, turn rad/s).
    pub velocity: BodyVelocity,
    /// The robot's own pose estimate in the map frame.
    pub estimate: Pose2,
    /// The true pose in the map frame.
    pub ground_truth: Pose2,
    /// The current planned path in the map frame, when the planner has one (set every tick).
    pub plan: Option<Vec<Vec2>>,
    /// The robot's map, when it changed and maps are due this tick (shared: every sink's copy
    /// of the frame points to the same cells).
    pub map: Option<Arc<MapSnapshot>>,
    /// The robot's current frontier targets in the map frame (set every tick it has any).
    pub frontiers: Option<Vec<Vec2>>,
    /// The SLAM back end's pose graph, on the ticks it was optimised (shared, as `map`).
    pub slam_graph: Option<Arc<SlamGraphSnapshot>>,
}

impl RobotFrame {
    /// The map -> odometry transform (`estimate` = `map_from_odom` * `odometry`): the tf split
    /// every recording writes.
    pub fn map_from_odom(&self) -> Pose2 {
        self.estimate.compose(&self.odometry.inverse())
    }
}

/// The SLAM back end's graph as recorded: the optimised keyframe poses and the accepted loop
/// closures, each as the optimised poses of its two keyframes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SlamGraphSnapshot {
    /// The keyframes' optimised poses (sensor in the map frame), in order.
    pub trajectory: Vec<Pose2>,
    /// Every accepted loop closure: the submap's anchor keyframe and the matched keyframe.
    pub loop_closures: Vec<(Pose2, Pose2)>,
}

/// Everything recorded at one tick; a resource rebuilt in the `Record` phase.
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct RecordFrame {
    /// The frame's instant in ticks completed: the end of tick `tick - 1`, after its motion
    /// (as in `traj.csv`). A fresh scan was taken at the start of that tick (its own stamp).
    pub tick: u64,
    /// Simulation time of the frame's instant, s (`tick * dt_secs`): the poses are those of
    /// this instant.
    pub time_secs: f64,
    /// Fixed step, s.
    pub dt_secs: f64,
    /// The robots in index order.
    pub robots: Vec<RobotFrame>,
    /// The merged map (or, until SLAM provides one, the ground-truth map), when it changed and
    /// maps are due this tick (shared, as `RobotFrame::map`).
    pub merged_map: Option<Arc<MapSnapshot>>,
    /// Fraction of the reachable free area mapped (0..1), when something measures it.
    pub coverage_fraction: Option<f64>,
    /// True when map producers should put their maps into the frame this tick (rate limit).
    pub maps_due: bool,
    /// The walls of the world (static walls, closed doors and obstacles where they stand), at
    /// the first frame and whenever they changed (shared, as the maps).
    pub walls: Option<Arc<Vec<Segment>>>,
    /// This tick's lines of the event log, in the order their producers run.
    pub events: Vec<RecordEvent>,
}

impl RecordFrame {
    /// The frame of robot `index`.
    pub fn robot_mut(&mut self, index: u32) -> Option<&mut RobotFrame> {
        // Robots are in index order; indices have gaps once a robot was removed.
        let slot = self.robots.binary_search_by_key(&index, |r| r.index).ok()?;
        self.robots.get_mut(slot)
    }
}

/// Why a recorder failed.
#[derive(Clone, Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct RecordError {
    /// The file being written.
    pub path: String,
    /// What went wrong.
    pub message: String,
}

/// Something that consumes record frames (an MCAP writer, a Rerun stream). The runner gets
/// its concrete type back with `(sink.as_mut() as &mut dyn Any).downcast_mut::<T>()`; wrapped
/// in a [`ThreadedSink`](super::ThreadedSink) it runs on a thread of its own.
pub trait FrameSink: std::any::Any + Send + Sync {
    /// Records one tick.
    fn record(&mut self, frame: &RecordFrame) -> Result<(), RecordError>;

    /// Records one tick given as a frame that the caller shares between its sinks; a sink that
    /// keeps the frame for later (a [`ThreadedSink`](super::ThreadedSink)) keeps this handle
    /// instead of a copy. By default, [`FrameSink::record`].
    fn record_shared(&mut self, frame: &Arc<RecordFrame>) -> Result<(), RecordError> {
        self.record(frame)
    }
}

/// How often things are recorded.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct RecordConfig {
    /// Minimum time between two map messages of one map, s. Default 1.0 (1 Hz).
    pub map_period_secs: f64,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            map_period_secs: 1.0,
        }
    }
}

/// The sinks of a run, and the first error any of them had (a failing sink is dropped; the
/// runner reports the error once at the end).
#[derive(Resource, Default)]
pub struct Recorders {
    /// The sinks, fed in order.
    pub sinks: Vec<Box<dyn FrameSink>>,
    /// The first error; later frames skip the sink that failed.
    pub error: Option<RecordError>,
    last_map_tick: Option<u64>,
}

impl Recorders {
    /// Recorders feeding these sinks.
    pub fn new(sinks: Vec<Box<dyn FrameSink>>) -> Self {
        Self {
            sinks,
            error: None,
            last_map_tick: None,
        }
    }

    /// Takes the sinks back (to finish their files).
    pub fn take_sinks(&mut self) -> Vec<Box<dyn FrameSink>> {
        std::mem::take(&mut self.sinks)
    }
}

/// The systems of recording: `NoteScanPoses` in `SimSystems::Plan`, the others inside
/// `SimSystems::Record`, in this order.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RecordSystems {
    /// `note_scan_poses`: the estimates at the instant of this tick's scans (`Plan`, after the
    /// estimate and before motion).
    NoteScanPoses,
    /// `gather_core_streams`: the frame's clock and every robot's core streams; then
    /// `gather_world_walls` and, without a [`MergedMapFeed`], `gather_ground_truth_map`.
    Core,
    /// Systems of other plugins that put their streams into the `RecordFrame` (plans, maps,
    /// coverage): after `Core`.
    Gather,
    /// `record_tick`: the sinks consume the frame.
    Write,
}

/// The estimated poses at the instant of this tick's fresh scans, by robot index.
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct ScanPoses(pub Vec<(u32, Pose2)>);

/// Notes where each robot with a fresh scan believes it is at the scan's instant (the
/// `Plan` phase: the estimate is of the tick's start until motion).
pub fn note_scan_poses(
    clock: Res<SimClock>,
    mut poses: ResMut<ScanPoses>,
    robots: Query<(&Robot, &LaserScan, &EstimatedPose)>,
) {
    poses.0.clear();
    let fresh = robots
        .iter()
        .filter(|(_, scan, _)| scan.is_fresh_at(clock.tick))
        .map(|(robot, _, estimate)| (robot.index, estimate.0));
    crate::rows::gather_into(fresh, &mut poses.0);
    poses.0.sort_by_key(|p| p.0);
}

/// Marker resource of a run whose merged map some plugin puts into the frame; without it the
/// recording carries the ground-truth map as `/map`.
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct MergedMapFeed;

/// The components `gather_core_streams` reads.
type CoreStreams = (
    &'static Robot,
    &'static Body,
    &'static Lidar,
    &'static LaserScan,
    &'static Odometry,
    &'static BodyVelocity,
    &'static EstimatedPose,
    &'static GroundTruthPose,
);

/// Fills the frame with what every run has: clock, scans, odometry, estimate, ground truth
/// (the state at the end of the tick, the frame's instant); resets the optional streams;
/// decides whether maps are due.
pub fn gather_core_streams(
    clock: Res<SimClock>,
    config: Res<RecordConfig>,
    mut recorders: ResMut<Recorders>,
    mut frame: ResMut<RecordFrame>,
    scan_poses: Res<ScanPoses>,
    robots: Query<CoreStreams>,
) {
    let frame = &mut *frame;
    // The frame's instant: the end of the tick, `clock.tick + 1` ticks completed.
    frame.tick = clock.tick + 1;
    frame.dt_secs = clock.dt_secs;
    frame.time_secs = frame.tick as f64 * clock.dt_secs;
    let period_ticks = (config.map_period_secs / clock.dt_secs).round().max(1.0) as u64;
    frame.maps_due = recorders
        .last_map_tick
        .is_none_or(|t| clock.tick >= t + period_ticks);
    if frame.maps_due {
        recorders.last_map_tick = Some(clock.tick);
    }
    frame.merged_map = None;
    frame.coverage_fraction = None;
    frame.walls = None;
    frame.events.clear();
    let mut rows = crate::rows::gather(robots.iter());
    rows.sort_by_key(|r| r.0.index);
    frame.robots.resize_with(rows.len(), RobotFrame::default);
    for (slot, (robot, body, lidar, scan, odom, velocity, estimate, truth)) in
        frame.robots.iter_mut().zip(rows)
    {
        slot.index = robot.index;
        if slot.name != robot.name {
            slot.name.clone_from(&robot.name);
        }
        slot.half_extents_m = body.0.half_extents_m();
        slot.scan_fresh = scan.is_fresh_at(clock.tick);
        if slot.scan_fresh {
            slot.scan.clone_from(scan);
            if let Ok(k) = scan_poses.0.binary_search_by_key(&robot.index, |p| p.0) {
                slot.scan_estimate = scan_poses.0[k].1;
            }
        }
        slot.scan_period_secs = lidar.period_ticks as f64 * clock.dt_secs;
        slot.odometry = odom.pose;
        slot.velocity = *velocity;
        slot.estimate = estimate.0;
        slot.ground_truth = truth.0;
        slot.plan = None;
        slot.map = None;
        slot.frontiers = None;
        slot.slam_graph = None;
    }
}

/// Until SLAM provides a merged map: the ground-truth map, once at the start and whenever it
/// changes (rate limited like every map).
pub fn gather_ground_truth_map(
    truth: Res<GroundTruthMap>,
    mut frame: ResMut<RecordFrame>,
    mut sent: Local<bool>,
) {
    if frame.maps_due && (!*sent || truth.is_changed()) {
        frame.merged_map = Some(Arc::new(MapSnapshot::from_grid(&truth.grid)));
        *sent = true;
    }
}

/// The world's walls, at the first frame and whenever a script changed them (a door, an
/// obstacle).
pub fn gather_world_walls(
    geometry: Option<Res<WorldGeometry>>,
    mut frame: ResMut<RecordFrame>,
    mut sent: Local<bool>,
) {
    if let Some(geometry) = geometry
        && (!*sent || geometry.is_changed())
    {
        frame.walls = Some(Arc::new(geometry.0.segments().to_vec()));
        *sent = true;
    }
}

/// Hands the frame to every sink (the `Record` phase, last). A sink that fails is dropped (the
/// others still get the frame) and the first error kept for the runner to report once.
///
/// The sinks share one copy of the frame (the resource is reused by the next tick's gather).
pub fn record_tick(frame: Res<RecordFrame>, mut recorders: ResMut<Recorders>) {
    let Recorders { sinks, error, .. } = &mut *recorders;
    if sinks.is_empty() {
        return;
    }
    let shared = Arc::new(frame.clone());
    sinks.retain_mut(|sink| match sink.record_shared(&shared) {
        Ok(()) => true,
        Err(err) => {
            error.get_or_insert(err);
            false
        }
    });
}

/// Recording: the frame, the config, the sinks and the systems of `SimSystems::Record`.
/// Other plugins add their streams in [`RecordSystems::Gather`]; without a
/// [`MergedMapFeed`] the ground-truth map is recorded as `/map` (in [`RecordSystems::Core`]).
pub struct RecordPlugin {
    /// The sinks, fed in order.
    pub sinks: Vec<Box<dyn FrameSink>>,
    /// How often things are recorded.
    pub config: RecordConfig,
}

impl RecordPlugin {
    /// Recording into `sinks` at the default rates.
    pub fn new(sinks: Vec<Box<dyn FrameSink>>) -> Self {
        Self {
            sinks,
            config: RecordConfig::default(),
        }
    }
}

impl SimPlugin for RecordPlugin {
    fn build(self, sim: &mut Simulation) {
        sim.world.insert_resource(RecordFrame::default());
        sim.world.insert_resource(self.config);
        sim.world.insert_resource(Recorders::new(self.sinks));
        sim.world.init_resource::<ScanPoses>();
        sim.schedule.configure_sets(
            (
                RecordSystems::Core,
                RecordSystems::Gather,
                RecordSystems::Write,
            )
                .chain()
                .in_set(SimSystems::Record),
        );
        sim.add_systems((
            note_scan_poses
                .in_set(RecordSystems::NoteScanPoses)
                .in_set(SimSystems::Plan),
            (
                gather_core_streams,
                gather_world_walls,
                gather_ground_truth_map.run_if(not(resource_exists::<MergedMapFeed>)),
            )
                .chain()
                .in_set(RecordSystems::Core),
            record_tick.in_set(RecordSystems::Write),
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup::{RunOptions, build_simulation};
    use rove_engine::scene::LoadedScene;
    use std::path::Path;
    use std::sync::Mutex;

    struct Capture(Arc<Mutex<Vec<RecordFrame>>>);
    impl FrameSink for Capture {
        fn record(&mut self, frame: &RecordFrame) -> Result<(), RecordError> {
            self.0.lock().expect("test mutex").push(frame.clone());
            Ok(())
        }
    }

    const ROOM: &str = r#"Scene(
        name: "room", seed: 3, duration_secs: 3.0,
        world: Geometry(walls: [Polyline(points: [(-4, -3), (4, -3), (4, 3), (-4, 3)], closed: true)]),
        robots: [Robot(name: "a", start: (x: -2, y: 0), waypoints: [(0, 1.5)]), Robot(name: "b", start: (x: 2, y: 0))],
    )"#;

    #[test]
    fn frames_follow_the_world_and_maps_are_rate_limited() {
        let loaded =
            LoadedScene::from_text(Path::new("room.ron"), ROOM.into()).expect("scene parses");
        let mut run = build_simulation(&loaded, &RunOptions::default()).expect("builds");
        let frames = Arc::new(Mutex::new(Vec::new()));
        run.sim
            .add_plugin(RecordPlugin::new(vec![Box::new(Capture(frames.clone()))]));
        run.sim.check_ambiguities().expect("no ambiguous systems");
        for _ in 0..80 {
            run.sim.step();
        }
        let frames = frames.lock().expect("test mutex");
        assert_eq!(frames.len(), 80, "one frame per tick");
        assert_eq!(
            frames[0]
                .robots
                .iter()
                .map(|r| r.name.as_str())
                .collect::<Vec<_>>(),
            ["a", "b"]
        );
        assert!(
            frames.iter().all(|f| f.robots[0].scan_fresh),
            "the LiDAR fires every tick at 40 Hz"
        );
        let maps: Vec<u64> = frames
            .iter()
            .filter(|f| f.merged_map.is_some())
            .map(|f| f.tick)
            .collect();
        // The room is explored: the merged SLAM map (not the ground truth) whenever maps are due.
        assert_eq!(maps, vec![1, 41], "the merged map at 1 Hz");
        let due: Vec<u64> = frames
            .iter()
            .filter(|f| f.maps_due)
            .map(|f| f.tick)
            .collect();
        assert_eq!(due, vec![1, 41], "maps are due at 1 Hz");
        let last = frames.last().expect("frames");
        let mut q = run.sim.world.query::<(&Robot, &GroundTruthPose)>();
        let truth = q
            .iter(&run.sim.world)
            .find(|(r, _)| r.index == 0)
            .expect("robot a")
            .1
            .0;
        assert_eq!(
            last.robots[0].ground_truth, truth,
            "the frame holds the world's pose"
        );
    }

    const DOOR_ROOM: &str = r#"Scene(
        name: "door_room", seed: 3, duration_secs: 3.0,
        world: Geometry(walls: [Polyline(points: [(-4, -3), (4, -3), (4, 3), (-4, 3)], closed: true)]),
        doors: [Door(name: "d", walls: [Segment((0, -3), (0, -1))], open: false)],
        robots: [Robot(name: "a", start: (x: -2, y: 0))],
        events: [Event(name: "open_d", when: At(0.5), then: [OpenDoor("d")])],
    )"#;

    #[test]
    fn walls_are_recorded_when_they_change_and_events_reach_the_log() {
        let loaded = LoadedScene::from_text(Path::new("door_room.ron"), DOOR_ROOM.into())
            .expect("scene parses");
        let mut run = build_simulation(&loaded, &RunOptions::default()).expect("builds");
        let frames = Arc::new(Mutex::new(Vec::new()));
        run.sim
            .add_plugin(RecordPlugin::new(vec![Box::new(Capture(frames.clone()))]));
        run.sim.check_ambiguities().expect("no ambiguous systems");
        for _ in 0..60 {
            run.sim.step();
        }
        let frames = frames.lock().expect("test mutex");
        let walls: Vec<(u64, usize)> = frames
            .iter()
            .filter_map(|f| f.walls.as_ref().map(|w| (f.tick, w.len())))
            .collect();
        // The room's 4 walls and the closed door at the first frame; 4 once the door opened
        // (the event fires in the tick that starts at 0.5 s: tick 20, the frame of tick 21).
        assert_eq!(
            walls,
            vec![(1, 5), (21, 4)],
            "walls at the start and when the door opens"
        );
        let script: Vec<(u64, &str)> = frames
            .iter()
            .flat_map(|f| f.events.iter().map(move |e| (f.tick, e)))
            .filter(|(_, e)| e.source == "script")
            .map(|(tick, e)| (tick, e.text.as_str()))
            .collect();
        assert_eq!(script.len(), 1, "one script line: {script:?}");
        assert_eq!(script[0].0, 21);
        assert!(
            script[0].1.contains("\"open_d\" fired") && script[0].1.contains("OpenDoor"),
            "{script:?}"
        );
        let follower: Vec<&RecordEvent> = frames
            .iter()
            .flat_map(|f| f.events.iter())
            .filter(|e| e.source == "a")
            .collect();
        assert!(
            follower.iter().any(|e| e.text.contains("-> Following")),
            "the explorer's follower starts following a path: {follower:?}"
        );
    }

    #[test]
    fn map_snapshots_use_ros_cell_values() {
        let geometry = GridGeometry::new(Vec2::ZERO, 0.05, 3, 1);
        let mut grid = OccupancyGrid::filled(geometry, Occupancy::Unknown);
        grid.cells[1] = Occupancy::Free;
        grid.cells[2] = Occupancy::Occupied;
        let snapshot = MapSnapshot::from_grid(&grid);
        assert_eq!(snapshot.occupancy_percent, [-1, 0, 100]);
        assert_eq!(snapshot.geometry, geometry);
    }

    /// The value a snapshot holds at `point_in_world`, -1 (unknown) outside it.
    fn snapshot_at(map: &MapSnapshot, point_in_world: Vec2) -> i8 {
        let g = map.geometry;
        let cell = (point_in_world - g.origin_m) / g.cell_m;
        let (x, y) = (cell.x.floor(), cell.y.floor());
        if x < 0.0 || y < 0.0 || x >= g.width as f32 || y >= g.height as f32 {
            return -1;
        }
        map.occupancy_percent[y as usize * g.width as usize + x as usize]
    }

    #[test]
    fn a_cropped_snapshot_holds_every_known_cell_at_its_world_point() {
        let geometry = GridGeometry::new(Vec2::new(-5.0, -4.0), 0.1, 100, 80);
        let mut grid = OccupancyGrid::filled(geometry, Occupancy::Unknown);
        // A free patch and a wall cell off the middle, and one known cell on the grid's edge row.
        for (x, y) in (40..47).flat_map(|x| (20..31).map(move |y| (x, y))) {
            grid.cells[y * 100 + x] = Occupancy::Free;
        }
        grid.cells[25 * 100 + 47] = Occupancy::Occupied;
        grid.cells[79 * 100 + 45] = Occupancy::Free;
        let whole = MapSnapshot::from_grid(&grid);
        let crop = MapSnapshot::from_grid_cropped(&grid, 2, 4);
        let c = crop.geometry;
        assert_eq!(
            (c.width, c.height),
            (16, 64),
            "columns 40..=47 grown by 2 and rounded out to 36..52; rows 20..=79 to 16..80 (the edge): {c:?}"
        );
        for y in 0..80 {
            for x in 0..100 {
                let centre = geometry.origin_m + (Vec2::new(x as f32, y as f32) + 0.5) * 0.1;
                assert_eq!(
                    snapshot_at(&crop, centre),
                    whole.occupancy_percent[y * 100 + x],
                    "cell ({x}, {y}) at {centre}"
                );
            }
        }
        let empty = OccupancyGrid::filled(geometry, Occupancy::Unknown);
        assert_eq!(
            MapSnapshot::from_grid_cropped(&empty, 2, 4),
            MapSnapshot::from_grid(&empty),
            "a grid with no known cell is given whole"
        );
    }

    /// Fails from tick `fail_from` on.
    struct FailsFrom(u64);
    impl FrameSink for FailsFrom {
        fn record(&mut self, frame: &RecordFrame) -> Result<(), RecordError> {
            if frame.tick >= self.0 {
                return Err(RecordError {
                    path: "broken.bin".into(),
                    message: format!("fails at tick {}", frame.tick),
                });
            }
            Ok(())
        }
    }

    #[test]
    fn a_failing_sink_is_dropped_and_the_sinks_after_it_miss_no_frame() {
        let frames = Arc::new(Mutex::new(Vec::new()));
        let mut world = World::new();
        world.insert_resource(RecordFrame::default());
        world.insert_resource(Recorders::new(vec![
            Box::new(FailsFrom(2)),
            Box::new(FailsFrom(4)),
            Box::new(Capture(frames.clone())),
        ]));
        let mut schedule = Schedule::default();
        schedule.add_systems(record_tick);
        for tick in 0..6 {
            world.resource_mut::<RecordFrame>().tick = tick;
            schedule.run(&mut world);
        }
        let ticks: Vec<u64> = frames
            .lock()
            .expect("test mutex")
            .iter()
            .map(|f| f.tick)
            .collect();
        assert_eq!(ticks, [0, 1, 2, 3, 4, 5], "the healthy sink got every tick");
        let recorders = world.resource::<Recorders>();
        assert_eq!(recorders.sinks.len(), 1, "both failing sinks were dropped");
        assert_eq!(
            recorders.error.as_ref().map(ToString::to_string).as_deref(),
            Some("broken.bin: fails at tick 2"),
            "the first error is kept"
        );
    }

    #[test]
    fn recording_adds_no_ambiguous_systems() {
        let loaded =
            LoadedScene::from_text(Path::new("room.ron"), ROOM.into()).expect("scene parses");
        let mut run = build_simulation(&loaded, &RunOptions::default()).expect("builds");
        run.sim.add_plugin(RecordPlugin::new(Vec::new()));
        run.sim.check_ambiguities().expect("no ambiguous systems");
    }
}
