//! `RerunRecorder`: a run as a Rerun `.rrd` recording, with `tick` (sequence) and `sim_time`
//! (duration) timelines and no wall-clock timeline.
//!
//! Entities (the same from a live run and from `rove replay`):
//! - `world/map`: the merged map (a `GridMap`, ROS cell values, rviz colours);
//! - `world/robots/<name>/map`: the robot's own map;
//! - `world/robots/<name>/footprint` and `footprint_gt`: the body at the estimated and the true pose;
//! - `world/robots/<name>/scan`: the LiDAR hits in the world frame (at the estimated pose), 5 Hz;
//! - `world/robots/<name>/path/estimate/<k>` and `path/ground_truth/<k>`: the trajectories, as
//!   segments of at most 100 points so a long run stays linear in size;
//! - `world/robots/<name>/plan` and `frontiers`;
//! - `world/walls`: the walls, closed doors and obstacles, whenever they change (live runs only:
//!   the MCAP has no such topic);
//! - `events/script` and `events/<name>`: the event log (`TextLog`): script events, the path
//!   followers' state changes and recoveries (in the MCAP: `/rosout`, replayed from there);
//! - `metrics/coverage` and `metrics/estimate_error_m/<name>`: scalars, in two plots, with
//!   series names that carry their units ([`COVERAGE_SERIES`], [`POSITION_ERROR_SERIES`]).
//!
//! The recording is named (`RecordingLabel::name`, what the viewer's recordings list shows)
//! and carries the run's scene, seed and strategy as properties (`__properties/run`).
//!
//! Everything is 3D at z = 0 (`Points3D`, `LineStrips3D`) because `GridMap` is placed in 3D
//! space; the blueprint ([`blueprint`](super::blueprint)) shows `world` from straight above,
//! fitted to the world's bounds, beside the two plots of `metrics` and the event log. It is sent
//! with the first frame (whose walls give the bounds), or with the first merged map when the
//! recorder is fed piecewise (`rove replay`).
//!
//! A recording can also stream live to a viewer ([`LiveView`]) while it is written: the file
//! gets exactly the bytes it gets without one.
//! Rerun keeps the current time per thread. The recorder logs on the thread that calls it (in
//! `rove run`, the worker of a `ThreadedSink`), and `finish`, which may run on another thread,
//! first sets the time of the last frame again.

use super::blueprint::{self, Bounds};
pub use super::blueprint::{COVERAGE_SERIES, POSITION_ERROR_SERIES};
use rerun::RecordingStream;
use rerun::sink::{GrpcSink, LogSink, SinkFlushError};
use rove_engine::math::{Pose2, Vec2};
use rove_engine::scan::LaserScan;
use rove_engine::world::Segment;
use rove_systems::record::{
    EventLevel, FrameSink, MapSnapshot, RecordError, RecordEvent, RecordFrame,
};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Settings of the Rerun recorder.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RerunConfig {
    /// Minimum time between two logs of poses and scalars of one robot, s. Default 0.1 (10 Hz).
    pub visual_period_secs: f64,
    /// Minimum time between two logged scans of one robot, s. Default 0.2 (5 Hz).
    pub scan_period_secs: f64,
    /// Minimum time between two logs of one map (merged or a robot's), s. Default 2: a map is
    /// a fifth of a recording's bytes at 1 Hz. A map held back is logged when the next one is
    /// due, or at the end, so the recording ends with the final maps.
    pub map_period_secs: f64,
    /// Every how many hits of a scan one is logged. Default 2 (0.5 degrees apart with the
    /// 1081-beam LiDAR, 4.4 cm at 5 m: finer than the 5 cm map). The scans are most of a
    /// recording's bytes (f32 positions barely compress): at 10 Hz and every hit they made 30 of
    /// the 5-minute office run's 38 MB. The .rrd is for watching; the MCAP keeps every scan,
    /// every beam, at the LiDAR's rate.
    pub scan_hit_stride: usize,
    /// Minimum time between two logs of the growing trajectory segment, s. Default 1. Every log
    /// rewrites the whole segment, so the trail costs points x logs per point: 100-point
    /// segments logged every second cost a quarter of 200-point ones logged every half second.
    pub trail_period_secs: f64,
    /// Points per trajectory segment. Default 100.
    pub trail_segment_points: usize,
    /// Shortest step between two points of a trajectory, m. Default 0.2: a pose closer than
    /// that to the trail's last point adds none (the footprint shows where the robot is). A
    /// trail point at every 10 Hz pose was 5 cm apart for a Pioneer, and the trails half of
    /// a 100-robot recording's chunks.
    pub trail_min_step_m: f32,
    /// Simulated time between two flushes of the recording, s. Default 2. A flush sends what
    /// was logged since the last one as chunks (one per entity) to the file and the live view,
    /// which therefore lags by as much; the footprints, scans and scalars are kept by the
    /// recorder until then and sent as columns (see [`RowBuffer`]). With more than
    /// `ROBOTS_PER_FLUSH_PERIOD` robots the period grows in proportion (20 s for 100 robots):
    /// every chunk costs the file bytes and the SDK memory until the file's footer is written,
    /// and `rove replay` of a 1 GB, 100-robot MCAP with 2 s chunks ran at 10.8 MB/s and peaked
    /// at 2.17 GB (a 2.08 GB .rrd), with 20 s chunks 22 MB/s and 0.62 GB (1.33 GB).
    pub flush_period_secs: f64,
}

/// Robots per `flush_period_secs`: a recording of more flushes proportionally less often.
const ROBOTS_PER_FLUSH_PERIOD: usize = 10;

impl Default for RerunConfig {
    fn default() -> Self {
        Self {
            visual_period_secs: 0.1,
            scan_period_secs: 0.2,
            scan_hit_stride: 2,
            map_period_secs: 2.0,
            trail_period_secs: 1.0,
            trail_segment_points: 100,
            trail_min_step_m: 0.2,
            flush_period_secs: 2.0,
        }
    }
}

/// Where a map goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapTarget<'a> {
    /// The merged (or ground-truth) map, `world/map`.
    Merged,
    /// A robot's own map, `world/robots/<name>/map`.
    Robot(&'a str),
}

impl<'a> MapTarget<'a> {
    /// The map of `robot`, or the merged map for `None`.
    pub fn of(robot: Option<&'a str>) -> Self {
        robot.map_or(MapTarget::Merged, MapTarget::Robot)
    }
}

fn due(last: Option<f64>, now: f64, period: f64) -> bool {
    // A microsecond of slack: stamps that went through nanoseconds (a replayed bag) land a
    // nanosecond either side of a period's end.
    last.is_none_or(|l| now >= l + period - 1e-6)
}

/// A radius in screen points: lines and points keep their size at any zoom, so a robot, its
/// scan and its plan stay legible over a whole floor's map.
fn ui_points(points: f32) -> rerun::components::Radius {
    rerun::components::Radius::new_ui_points(points)
}

fn p3(p: Vec2) -> [f32; 3] {
    [p.x, p.y, 0.0]
}

struct Trail {
    prefix: String,
    segment: u32,
    points: Vec<[f32; 3]>,
    last_log_secs: Option<f64>,
    dirty: bool,
}

impl Trail {
    fn new(prefix: String) -> Self {
        Self {
            prefix,
            segment: 0,
            points: Vec::new(),
            last_log_secs: None,
            dirty: false,
        }
    }
}

/// Rows of one entity kept until the next flush, then sent as one chunk with `send_columns`.
/// A row logged with `log` costs far more than its data: the serialisation of each component,
/// a message to Rerun's batcher thread (and its wake-up) and the batcher's concatenation; the
/// footprints, scans and scalars at 5 to 10 Hz were most of the recorder's time that way.
/// The chunks are the same ones the batcher would cut at a flush, in a fixed order.
struct RowBuffer<T> {
    ticks: Vec<i64>,
    times_secs: Vec<f64>,
    /// Instances per row.
    lengths: Vec<usize>,
    values: Vec<T>,
}

impl<T> Default for RowBuffer<T> {
    fn default() -> Self {
        Self {
            ticks: Vec::new(),
            times_secs: Vec::new(),
            lengths: Vec::new(),
            values: Vec::new(),
        }
    }
}

impl<T> RowBuffer<T> {
    /// Adds a row of `values` at `time` (tick, seconds).
    fn push(&mut self, time: (u64, f64), values: impl IntoIterator<Item = T>) {
        let before = self.values.len();
        self.values.extend(values);
        self.ticks.push(time.0 as i64);
        self.times_secs.push(time.1);
        self.lengths.push(self.values.len() - before);
    }

    /// The `tick` and `sim_time` columns of the rows; empties them.
    fn take_times(&mut self) -> [rerun::TimeColumn; 2] {
        [
            rerun::TimeColumn::new_sequence("tick", take_sized(&mut self.ticks)),
            rerun::TimeColumn::new_duration_secs("sim_time", take_sized(&mut self.times_secs)),
        ]
    }
}

/// The contents of `v`, leaving it empty with room for as many: the next flush period's rows
/// are about as many, and a buffer grown from nothing again copies itself as it doubles (a
/// tenth of a 100-robot replay was spent so).
fn take_sized<T>(v: &mut Vec<T>) -> Vec<T> {
    let room = v.len();
    std::mem::replace(v, Vec::with_capacity(room))
}

/// Sends the rows of `buffer` (if any) as one chunk of `entity`, with the columns `columns`
/// makes of all the rows' values and their lengths.
fn send_rows<T, C>(
    rec: &RecordingStream,
    entity: &str,
    buffer: &mut RowBuffer<T>,
    columns: impl FnOnce(Vec<T>, Vec<usize>) -> rerun::SerializationResult<C>,
) -> rerun::RecordingStreamResult<()>
where
    C: IntoIterator<Item = rerun::SerializedComponentColumn>,
{
    if buffer.lengths.is_empty() {
        return Ok(());
    }
    let times = buffer.take_times();
    let (values, lengths) = (
        take_sized(&mut buffer.values),
        take_sized(&mut buffer.lengths),
    );
    rec.send_columns(entity, times, columns(values, lengths)?)
}

/// `points` as the `Points3D:positions` batch, the floats moved into the arrow array as they
/// are: `Points3D::with_positions` converts point by point, through optional values, and was
/// a tenth of a replay's main thread. The same array (its data type is `Position3D`'s own).
fn positions_batch(points: Vec<[f32; 3]>) -> rerun::SerializedComponentBatch {
    use rerun::external::arrow::array::{FixedSizeListArray, Float32Array};
    use rerun::external::arrow::datatypes::DataType;
    let DataType::FixedSizeList(field, 3) =
        <rerun::components::Position3D as rerun::Loggable>::arrow_datatype()
    else {
        unreachable!("a Position3D is a fixed-size list of three floats");
    };
    let values = Arc::new(Float32Array::from(points.into_flattened()));
    rerun::SerializedComponentBatch::new(
        Arc::new(FixedSizeListArray::new(field, 3, values, None)),
        rerun::Points3D::descriptor_positions(),
    )
}

/// A robot's rows kept until the next flush.
#[derive(Default)]
struct RobotRows {
    /// The body outline and nose at the estimated pose (two strips a row).
    footprint: RowBuffer<Vec<[f32; 3]>>,
    /// The same at the true pose.
    footprint_gt: RowBuffer<Vec<[f32; 3]>>,
    /// The position error, m (one a row).
    estimate_error_m: RowBuffer<f64>,
    /// The logged hits of a scan in the world frame.
    scan: RowBuffer<[f32; 3]>,
    /// The transform tree, as ROS's tf: `map_from_odom` (`<robot>/odom`),
    /// `odom_from_base_link` (`<robot>/odom/base_link`) and the truth `map_from_base_link_gt`
    /// (`<robot>/base_link_gt`), one a row.
    map_from_odom: RowBuffer<Pose2>,
    odom_from_base: RowBuffer<Pose2>,
    map_from_truth: RowBuffer<Pose2>,
}

/// The columns of a `Transform3D` per row, one pose a row (a rotation about z).
fn transform_columns(
    poses: Vec<Pose2>,
    lengths: Vec<usize>,
) -> rerun::SerializationResult<impl IntoIterator<Item = rerun::SerializedComponentColumn>> {
    let rotations = poses.iter().map(|p| {
        let (s, c) = (0.5 * p.theta).sin_cos();
        rerun::components::RotationQuat(rerun::datatypes::Quaternion::from_xyzw([0.0, 0.0, s, c]))
    });
    rerun::Transform3D::update_fields()
        .with_many_translation(poses.iter().map(|p| [p.x, p.y, 0.0]))
        .with_many_quaternion(rotations)
        .columns(lengths)
}

struct RobotViz {
    name: String,
    rows: RobotRows,
    /// Whether the colours and radii of the buffered entities were logged (static, once).
    styled: bool,
    half_extents_m: Vec2,
    last_pose_secs: Option<f64>,
    last_scan_secs: Option<f64>,
    last_frames_secs: Option<f64>,
    estimate: Trail,
    ground_truth: Trail,
    last_plan: Option<Vec<Vec2>>,
    last_frontiers: Option<Vec<Vec2>>,
    /// Whether the error series' name and colour were logged.
    error_series_named: bool,
}

/// Logs a run into a Rerun recording.
pub struct RerunRecorder {
    path: PathBuf,
    rec: RecordingStream,
    config: RerunConfig,
    robots: Vec<RobotViz>,
    by_name: HashMap<String, usize>,
    last_coverage: Option<f64>,
    /// The coverage fractions since the last flush.
    coverage: RowBuffer<f64>,
    /// When the recording was last flushed (`flush_period_secs`).
    last_flush_secs: Option<f64>,
    /// The tick and time of the last `set_time`, for `finish` to log at.
    time: Option<(u64, f64)>,
    recording_id: String,
    blueprint_sent: bool,
    /// When each map (by robot; `None`: the merged map) was last logged, and the newest one
    /// held back since.
    maps: BTreeMap<Option<String>, HeldMap>,
    live: Option<std::sync::Arc<LiveSink>>,
}

/// A map's rate limit: when it was last logged, and the newest one not logged since.
#[derive(Default)]
struct HeldMap {
    last_secs: Option<f64>,
    held: Option<Arc<MapSnapshot>>,
}

/// A viewer that receives the recording while it is written: its gRPC proxy URL
/// (`rerun+http://127.0.0.1:9876/proxy`, what `rerun` prints when it starts).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LiveView {
    /// The viewer's gRPC proxy URL.
    pub url: String,
}

/// The live half of a recording's sinks: rerun's gRPC sink, except that it never fails the run.
/// A viewer that is closed, or never answers, costs the live view, not the file: sends to a lost
/// connection are dropped (rerun's client does so), and a flush that fails or times out is
/// reported once, as a warning, instead of as the recording's error.
pub struct LiveSink {
    inner: GrpcSink,
    url: String,
    warning: std::sync::Mutex<Option<String>>,
}

impl LiveSink {
    /// The longest the end of a run waits for the viewer to take the rest of the stream.
    const FLUSH_SECS: u64 = 10;

    /// What went wrong with the live view, if anything (taken once).
    pub fn take_warning(&self) -> Option<String> {
        self.warning
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take()
    }
}

/// [`LiveSink`] as a sink of the stream (the recorder keeps the other handle, for warnings).
struct LiveHandle(std::sync::Arc<LiveSink>);

impl LogSink for LiveHandle {
    fn send(&self, msg: rerun::log::LogMsg) {
        self.0.inner.send(msg);
    }

    fn flush_blocking(&self, timeout: std::time::Duration) -> Result<(), SinkFlushError> {
        let timeout = timeout.min(std::time::Duration::from_secs(LiveSink::FLUSH_SECS));
        if let Err(e) = self.0.inner.flush_blocking(timeout) {
            self.0
                .warning
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .get_or_insert_with(|| {
                    format!(
                        "the live viewer at {} did not take the whole stream: {e}",
                        self.0.url
                    )
                });
        }
        Ok(())
    }
}

/// The colour of a robot's footprint and trail at its estimated pose (blue).
const FOOTPRINT_COLOR: [u8; 3] = [40, 120, 255];
/// The colour of a robot's footprint and trail at its true pose (grey).
const FOOTPRINT_GT_COLOR: [u8; 3] = [120, 120, 120];
/// The entities of a robot's transform tree (under `world/robots/<name>`, whose frame is the
/// map's): `odom/base_link/laser`, and `base_link_gt`, as the MCAP's `/tf` names its frames.
const ODOM: &str = "odom";
const BASE_LINK: &str = "base_link";
const LASER: &str = "laser";
const BASE_LINK_GT: &str = "base_link_gt";

/// Length of the axes drawn at a robot's body frame, m.
const AXES_M: f32 = 0.4;

/// The colour of the scan hits (red).
const SCAN_COLOR: [u8; 3] = [255, 60, 40];

/// Scalar columns, one value a row.
fn scalars(
    values: Vec<f64>,
    lengths: Vec<usize>,
) -> rerun::SerializationResult<impl Iterator<Item = rerun::SerializedComponentColumn>> {
    rerun::Scalars::update_fields()
        .with_scalars(values)
        .columns(lengths)
}

/// The colour of the coverage line (green; the errors use [`ERROR_COLORS`]).
const COVERAGE_COLOR: [u8; 3] = [40, 170, 60];
/// Position error colours, by robot in order of appearance (none of them green).
const ERROR_COLORS: [[u8; 3]; 6] = [
    [220, 50, 40],
    [40, 100, 230],
    [160, 60, 200],
    [230, 140, 20],
    [20, 170, 190],
    [120, 80, 40],
];

/// What a recording says about itself in the viewer: the name its recordings list shows and
/// the properties of the run (under the recording's `__properties/run`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RecordingLabel {
    /// The name the viewer lists, e.g. `rove: office (seed 1, nearest)`.
    pub name: String,
    /// Text properties, in order: scene, seed, strategy, robots.
    pub properties: Vec<(&'static str, String)>,
}

impl RerunRecorder {
    /// A recording saved to `path`, with a fixed recording id (derive it from scene and seed so
    /// equal runs give equal recordings); with `live`, also streamed to that viewer.
    pub fn create(
        path: &Path,
        recording_id: &str,
        label: &RecordingLabel,
        config: RerunConfig,
        live: Option<&LiveView>,
    ) -> Result<Self, RecordError> {
        let err = |e: &dyn std::fmt::Display| RecordError {
            path: path.display().to_string(),
            message: e.to_string(),
        };
        // Chunks are cut by size only, never by wall-clock time, so the same run gives the same
        // chunks (the default batcher also flushes every 200 ms of wall time).
        let batcher = rerun::log::ChunkBatcherConfig {
            flush_tick: std::time::Duration::MAX,
            ..rerun::log::ChunkBatcherConfig::DEFAULT
        };
        let builder = rerun::RecordingStreamBuilder::new("rove")
            .recording_id(recording_id.to_string())
            .batcher_config(batcher);
        let (rec, live) = match live {
            None => (builder.save(path).map_err(|e| err(&e))?, None),
            Some(view) => {
                let uri = view.url.parse().map_err(|e| RecordError {
                    path: view.url.clone(),
                    message: format!(
                        "not a Rerun viewer URL ({e}); expected one like rerun+http://127.0.0.1:9876/proxy"
                    ),
                })?;
                let live = std::sync::Arc::new(LiveSink {
                    inner: GrpcSink::new(uri),
                    url: view.url.clone(),
                    warning: std::sync::Mutex::new(None),
                });
                let file = rerun::sink::FileSink::new(path).map_err(|e| err(&e))?;
                let sinks: Vec<Box<dyn LogSink>> =
                    vec![Box::new(file), Box::new(LiveHandle(live.clone()))];
                (builder.set_sinks(sinks).map_err(|e| err(&e))?, Some(live))
            }
        };
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        let describe = || {
            rec.send_recording_name(label.name.clone())?;
            if !label.properties.is_empty() {
                let values = label.properties.iter().fold(
                    rerun::AnyValues::default(),
                    |values, (key, value)| {
                        values.with_component::<rerun::components::Text>(*key, [value.clone()])
                    },
                );
                rec.send_property("run", &values)?;
            }
            rec.log_static(
                "metrics/coverage",
                &rerun::SeriesLines::new()
                    .with_names([COVERAGE_SERIES])
                    .with_colors([COVERAGE_COLOR]),
            )
        };
        describe().map_err(|e| err(&e))?;
        Ok(Self {
            path: path.to_path_buf(),
            rec,
            config,
            robots: Vec::new(),
            by_name: HashMap::new(),
            last_coverage: None,
            coverage: RowBuffer::default(),
            last_flush_secs: None,
            time: None,
            recording_id: recording_id.to_string(),
            blueprint_sent: false,
            maps: BTreeMap::new(),
            live,
        })
    }

    /// Sends the blueprint, once: its map view is fitted to `bounds` when they are known.
    pub fn send_blueprint(&mut self, bounds: Option<Bounds>) -> Result<(), RecordError> {
        if self.blueprint_sent {
            return Ok(());
        }
        self.blueprint_sent = true;
        blueprint::send(&self.rec, &self.recording_id, bounds).map_err(|e| self.error(e))
    }

    /// What went wrong with the live view (a viewer closed mid-run), if anything.
    pub fn live_warning(&self) -> Option<String> {
        self.live.as_ref().and_then(|l| l.take_warning())
    }

    fn error(&self, e: impl std::fmt::Display) -> RecordError {
        RecordError {
            path: self.path.display().to_string(),
            message: e.to_string(),
        }
    }

    /// Sets the time of everything logged next (on this thread, and by `finish`); first flushes
    /// the recording when `flush_period_secs` passed since the last flush.
    pub fn set_time(&mut self, tick: u64, time_secs: f64) -> Result<(), RecordError> {
        let robots_share = self.robots.len().div_ceil(ROBOTS_PER_FLUSH_PERIOD).max(1);
        if due(
            self.last_flush_secs,
            time_secs,
            self.config.flush_period_secs * robots_share as f64,
        ) {
            if self.last_flush_secs.is_some() {
                self.flush()?;
            }
            self.last_flush_secs = Some(time_secs);
        }
        self.time = Some((tick, time_secs));
        self.rec.set_time_sequence("tick", tick as i64);
        self.rec.set_duration_secs("sim_time", time_secs);
        Ok(())
    }

    /// The time of the next row: the time last set.
    fn now(&self) -> (u64, f64) {
        self.time.unwrap_or((0, 0.0))
    }

    /// Sends the buffered rows (robot by robot, in order, then the coverage) and flushes the
    /// batcher, so that everything logged so far goes to the file and the live view as chunks.
    /// The flush command travels in order with the rows, so it need not wait for the file.
    fn flush(&mut self) -> Result<(), RecordError> {
        let rec = &self.rec;
        let result = (|| {
            for r in &mut self.robots {
                let base = format!("world/robots/{}", r.name);
                if !r.styled && !r.rows.footprint.lengths.is_empty() {
                    rec.log_static(
                        format!("{base}/footprint"),
                        &rerun::LineStrips3D::update_fields()
                            .with_colors([FOOTPRINT_COLOR])
                            .with_radii([ui_points(1.5)]),
                    )?;
                    rec.log_static(
                        format!("{base}/footprint_gt"),
                        &rerun::LineStrips3D::update_fields()
                            .with_colors([FOOTPRINT_GT_COLOR])
                            .with_radii([ui_points(1.0)]),
                    )?;
                    rec.log_static(
                        format!("{base}/scan"),
                        &rerun::Points3D::update_fields()
                            .with_colors([SCAN_COLOR])
                            .with_radii([ui_points(1.5)]),
                    )?;
                    // The body frame's axes (x ahead), and the LiDAR's mount at its centre.
                    rec.log_static(
                        format!("{base}/{ODOM}/{BASE_LINK}"),
                        &rerun::TransformAxes3D::new(AXES_M),
                    )?;
                    rec.log_static(
                        format!("{base}/{ODOM}/{BASE_LINK}/{LASER}"),
                        &rerun::Transform3D::from_translation([0.0, 0.0, 0.0]),
                    )?;
                    r.styled = true;
                }
                send_rows(
                    rec,
                    &format!("{base}/{ODOM}"),
                    &mut r.rows.map_from_odom,
                    transform_columns,
                )?;
                send_rows(
                    rec,
                    &format!("{base}/{ODOM}/{BASE_LINK}"),
                    &mut r.rows.odom_from_base,
                    transform_columns,
                )?;
                send_rows(
                    rec,
                    &format!("{base}/{BASE_LINK_GT}"),
                    &mut r.rows.map_from_truth,
                    transform_columns,
                )?;
                let strips = |strips: Vec<Vec<[f32; 3]>>, lengths: Vec<usize>| {
                    rerun::LineStrips3D::update_fields()
                        .with_strips(strips)
                        .columns(lengths)
                };
                send_rows(
                    rec,
                    &format!("{base}/footprint"),
                    &mut r.rows.footprint,
                    strips,
                )?;
                send_rows(
                    rec,
                    &format!("{base}/footprint_gt"),
                    &mut r.rows.footprint_gt,
                    strips,
                )?;
                send_rows(
                    rec,
                    &format!("{base}/scan"),
                    &mut r.rows.scan,
                    |hits, lengths| {
                        let mut points = rerun::Points3D::update_fields();
                        points.positions = Some(positions_batch(hits));
                        points.columns(lengths)
                    },
                )?;
                send_rows(
                    rec,
                    &format!("metrics/estimate_error_m/{}", r.name),
                    &mut r.rows.estimate_error_m,
                    scalars,
                )?;
            }
            send_rows(rec, "metrics/coverage", &mut self.coverage, scalars)
        })();
        result.map_err(|e| self.error(e))?;
        self.rec.flush_async().map_err(|e| self.error(e))
    }

    /// The index of robot `name`, registering it (with its half extents, 0.3 x 0.2 m if unknown).
    pub fn robot(&mut self, name: &str, half_extents_m: Option<Vec2>) -> usize {
        if let Some(i) = self.by_name.get(name) {
            if let Some(h) = half_extents_m {
                self.robots[*i].half_extents_m = h;
            }
            return *i;
        }
        let base = format!("world/robots/{name}");
        self.robots.push(RobotViz {
            name: name.to_string(),
            rows: RobotRows::default(),
            styled: false,
            half_extents_m: half_extents_m.unwrap_or(Vec2::new(0.3, 0.2)),
            last_pose_secs: None,
            last_scan_secs: None,
            last_frames_secs: None,
            estimate: Trail::new(format!("{base}/path/estimate")),
            ground_truth: Trail::new(format!("{base}/path/ground_truth")),
            last_plan: None,
            last_frontiers: None,
            error_series_named: false,
        });
        self.by_name.insert(name.to_string(), self.robots.len() - 1);
        self.robots.len() - 1
    }

    fn footprint(pose: &Pose2, half: Vec2) -> Vec<Vec<[f32; 3]>> {
        let corners = [
            Vec2::new(half.x, half.y),
            Vec2::new(-half.x, half.y),
            Vec2::new(-half.x, -half.y),
            Vec2::new(half.x, -half.y),
        ];
        let mut outline: Vec<[f32; 3]> = corners.iter().map(|c| p3(*pose * *c)).collect();
        outline.push(outline[0]);
        let nose = vec![p3(pose.translation()), p3(*pose * Vec2::new(half.x, 0.0))];
        vec![outline, nose]
    }

    fn log_trail(
        rec: &RecordingStream,
        trail: &mut Trail,
        now: f64,
        color: [u8; 3],
        force: bool,
    ) -> rerun::RecordingStreamResult<()> {
        if trail.dirty && (force || due(trail.last_log_secs, now, 0.0)) {
            rec.log(
                format!("{}/{:04}", trail.prefix, trail.segment),
                &rerun::LineStrips3D::new([trail.points.clone()])
                    .with_colors([color])
                    .with_radii([ui_points(1.0)]),
            )?;
            trail.dirty = false;
            trail.last_log_secs = Some(now);
        }
        Ok(())
    }

    fn push_trail(
        rec: &RecordingStream,
        config: &RerunConfig,
        trail: &mut Trail,
        point: [f32; 3],
        now: f64,
        color: [u8; 3],
    ) -> rerun::RecordingStreamResult<()> {
        let step_m = config.trail_min_step_m;
        let far_enough = trail.points.last().is_none_or(|last| {
            let (dx, dy) = (point[0] - last[0], point[1] - last[1]);
            dx * dx + dy * dy >= step_m * step_m
        });
        if far_enough {
            trail.points.push(point);
            trail.dirty = true;
        }
        if trail.points.len() >= config.trail_segment_points {
            Self::log_trail(rec, trail, now, color, true)?;
            trail.segment += 1;
            trail.points = vec![point];
        } else if due(trail.last_log_secs, now, config.trail_period_secs) {
            Self::log_trail(rec, trail, now, color, true)?;
        }
        Ok(())
    }

    /// Logs a robot's estimated (and, when known, true) pose: footprints, trajectories and the
    /// estimate error; at most every `visual_period_secs`.
    pub fn log_pose(
        &mut self,
        robot: usize,
        time_secs: f64,
        estimate: Pose2,
        truth: Option<Pose2>,
    ) -> Result<(), RecordError> {
        let r = &mut self.robots[robot];
        if !due(r.last_pose_secs, time_secs, self.config.visual_period_secs) {
            return Ok(());
        }
        r.last_pose_secs = Some(time_secs);
        let now = self.time.unwrap_or((0, time_secs));
        r.rows
            .footprint
            .push(now, Self::footprint(&estimate, r.half_extents_m));
        let result = (|| {
            Self::push_trail(
                &self.rec,
                &self.config,
                &mut r.estimate,
                p3(estimate.translation()),
                time_secs,
                FOOTPRINT_COLOR,
            )?;
            if let Some(t) = truth {
                r.rows
                    .footprint_gt
                    .push(now, Self::footprint(&t, r.half_extents_m));
                Self::push_trail(
                    &self.rec,
                    &self.config,
                    &mut r.ground_truth,
                    p3(t.translation()),
                    time_secs,
                    FOOTPRINT_GT_COLOR,
                )?;
                let error_m = (estimate.translation() - t.translation()).length() as f64;
                if !r.error_series_named {
                    // The legend names the unit and the robot, once (static).
                    self.rec.log_static(
                        format!("metrics/estimate_error_m/{}", r.name),
                        &rerun::SeriesLines::new()
                            .with_names([format!("{POSITION_ERROR_SERIES} {}", r.name)])
                            .with_colors([ERROR_COLORS[robot % ERROR_COLORS.len()]]),
                    )?;
                    r.error_series_named = true;
                }
                r.rows.estimate_error_m.push(now, [error_m]);
            }
            Ok::<(), rerun::RecordingStreamError>(())
        })();
        result.map_err(|e| self.error(e))
    }

    /// Logs a robot's transform tree: `map_from_odom` and `odom_from_base` (the odometry),
    /// and the true pose when known; at the pose rate (`visual_period_secs`), at the time
    /// last set.
    pub fn log_frames(
        &mut self,
        robot: usize,
        map_from_odom: Pose2,
        odom_from_base: Pose2,
        truth: Option<Pose2>,
    ) {
        let now = self.now();
        let r = &mut self.robots[robot];
        if !due(r.last_frames_secs, now.1, self.config.visual_period_secs) {
            return;
        }
        r.last_frames_secs = Some(now.1);
        r.rows.map_from_odom.push(now, [map_from_odom]);
        r.rows.odom_from_base.push(now, [odom_from_base]);
        if let Some(t) = truth {
            r.rows.map_from_truth.push(now, [t]);
        }
    }

    /// Logs a scan's hits (every `scan_hit_stride`-th) in the world frame, placed with
    /// `map_from_robot`, at `time` (tick, seconds; a replayed scan's own, which may be
    /// earlier than the time last set); at most every `scan_period_secs`.
    pub fn log_scan(
        &mut self,
        robot: usize,
        time: (u64, f64),
        scan: &LaserScan,
        map_from_robot: Pose2,
    ) -> Result<(), RecordError> {
        let r = &mut self.robots[robot];
        if !due(r.last_scan_secs, time.1, self.config.scan_period_secs) {
            return Ok(());
        }
        r.last_scan_secs = Some(time.1);
        // (The hits picked first, then placed: each placed hit costs a sine and a cosine.)
        r.rows.scan.push(
            time,
            scan.hit_indices()
                .step_by(self.config.scan_hit_stride.max(1))
                .map(|i| p3(map_from_robot * scan.hit_in_robot(i))),
        );
        Ok(())
    }

    /// Logs a robot's planned path when it changed (`None` clears it).
    pub fn log_plan(&mut self, robot: usize, plan: Option<&[Vec2]>) -> Result<(), RecordError> {
        let r = &mut self.robots[robot];
        if r.last_plan.as_deref() == plan {
            return Ok(());
        }
        r.last_plan = plan.map(<[Vec2]>::to_vec);
        let strip: Vec<[f32; 3]> = plan.unwrap_or(&[]).iter().map(|p| p3(*p)).collect();
        let entity = format!("world/robots/{}/plan", r.name);
        self.rec
            .log(
                entity,
                &rerun::LineStrips3D::new([strip])
                    .with_colors([[40, 200, 80]])
                    .with_radii([ui_points(1.5)]),
            )
            .map_err(|e| self.error(e))
    }

    /// Logs a robot's frontier targets when they changed (`None` clears them).
    pub fn log_frontiers(
        &mut self,
        robot: usize,
        frontiers: Option<&[Vec2]>,
    ) -> Result<(), RecordError> {
        let r = &mut self.robots[robot];
        if r.last_frontiers.as_deref() == frontiers {
            return Ok(());
        }
        r.last_frontiers = frontiers.map(<[Vec2]>::to_vec);
        let points: Vec<[f32; 3]> = frontiers.unwrap_or(&[]).iter().map(|p| p3(*p)).collect();
        let entity = format!("world/robots/{}/frontiers", r.name);
        self.rec
            .log(
                entity,
                &rerun::Points3D::new(points)
                    .with_colors([[250, 200, 0]])
                    .with_radii([ui_points(3.0)]),
            )
            .map_err(|e| self.error(e))
    }

    /// Logs a robot's SLAM graph: the optimised keyframe trajectory and one line per loop
    /// closure between the poses it joins.
    pub fn log_slam_graph(
        &mut self,
        robot: usize,
        trajectory: &[Vec2],
        loop_closures: &[(Vec2, Vec2)],
    ) -> Result<(), RecordError> {
        let name = &self.robots[robot].name;
        let base = format!("world/robots/{name}/slam");
        let strip: Vec<[f32; 3]> = trajectory.iter().map(|p| p3(*p)).collect();
        self.rec
            .log(
                format!("{base}/trajectory"),
                &rerun::LineStrips3D::new([strip])
                    .with_colors([[120, 120, 255]])
                    .with_radii([ui_points(1.0)]),
            )
            .map_err(|e| self.error(e))?;
        let lines: Vec<[[f32; 3]; 2]> = loop_closures
            .iter()
            .map(|(a, b)| [p3(*a), p3(*b)])
            .collect();
        self.rec
            .log(
                format!("{base}/loop_closures"),
                &rerun::LineStrips3D::new(lines)
                    .with_colors([[255, 0, 200]])
                    .with_radii([ui_points(1.5)]),
            )
            .map_err(|e| self.error(e))
    }

    /// Logs a map of `robot` (`None`: the merged map) at most every `map_period_secs`; one that
    /// comes sooner is held back until the next is due or the recording ends.
    pub fn offer_map(
        &mut self,
        robot: Option<&str>,
        map: &Arc<MapSnapshot>,
        time_secs: f64,
    ) -> Result<(), RecordError> {
        let slot = self.maps.entry(robot.map(str::to_string)).or_default();
        if !due(slot.last_secs, time_secs, self.config.map_period_secs) {
            slot.held = Some(map.clone());
            return Ok(());
        }
        slot.last_secs = Some(time_secs);
        slot.held = None;
        self.log_map(MapTarget::of(robot), map)
    }

    /// Logs a map.
    pub fn log_map(&mut self, target: MapTarget, map: &MapSnapshot) -> Result<(), RecordError> {
        let g = map.geometry;
        if matches!(target, MapTarget::Merged) {
            self.send_blueprint(Bounds::around([g.origin_m, g.origin_m + g.size_m()]))?;
        }
        let data = grid_map_image(map);
        let format = rerun::components::ImageFormat::from_color_model(
            [g.width, g.height],
            rerun::ColorModel::L,
            rerun::ChannelDatatype::U8,
        );
        let (entity, z, order) = match target {
            MapTarget::Merged => ("world/map".to_string(), -0.02, 0.0),
            MapTarget::Robot(name) => (format!("world/robots/{name}/map"), -0.01, 1.0),
        };
        let grid = rerun::GridMap::new(data, format, g.cell_m)
            .with_translation([g.origin_m.x, g.origin_m.y, z])
            .with_colormap(rerun::components::Colormap::RvizMap)
            .with_draw_order(order)
            .with_opacity(if matches!(target, MapTarget::Merged) {
                1.0
            } else {
                0.6
            });
        // The batcher keeps a map's row until the next flush (`flush_period_secs`), or until
        // the entity's rows reach its byte budget; both cut the chunks at the same rows in every
        // run (the batcher has no wall-clock flush, see `create`).
        self.rec.log(entity, &grid).map_err(|e| self.error(e))
    }

    /// Logs the world's walls (the whole set, each time it changed).
    pub fn log_walls(&mut self, walls: &[Segment]) -> Result<(), RecordError> {
        let strips = walls.iter().map(|w| [p3(w.a), p3(w.b)]);
        self.rec
            .log(
                "world/walls",
                &rerun::LineStrips3D::new(strips)
                    .with_colors([[30, 30, 30]])
                    .with_radii([ui_points(1.0)]),
            )
            .map_err(|e| self.error(e))
    }

    /// Logs a line of the event log at `events/<source>`.
    pub fn log_event(&mut self, event: &RecordEvent) -> Result<(), RecordError> {
        let level = match event.level {
            EventLevel::Info => rerun::TextLogLevel::INFO,
            EventLevel::Warn => rerun::TextLogLevel::WARN,
            EventLevel::Error => rerun::TextLogLevel::ERROR,
        };
        self.rec
            .log(
                format!("events/{}", event.source),
                &rerun::TextLog::new(event.text.as_str()).with_level(level),
            )
            .map_err(|e| self.error(e))
    }

    /// Logs the coverage fraction when it changed.
    pub fn log_coverage(&mut self, fraction: f64) -> Result<(), RecordError> {
        if self.last_coverage == Some(fraction) {
            return Ok(());
        }
        self.last_coverage = Some(fraction);
        let now = self.now();
        self.coverage.push(now, [fraction]);
        Ok(())
    }

    /// Logs the last trajectory points (at the time last set) and flushes the file.
    pub fn finish(&mut self) -> Result<(), RecordError> {
        if let Some((tick, time_secs)) = self.time {
            self.set_time(tick, time_secs)?;
        }
        self.send_blueprint(None)?;
        let held: Vec<(Option<String>, Arc<MapSnapshot>)> = self
            .maps
            .iter_mut()
            .filter_map(|(robot, slot)| slot.held.take().map(|m| (robot.clone(), m)))
            .collect();
        for (robot, map) in held {
            self.log_map(MapTarget::of(robot.as_deref()), &map)?;
        }
        let result = (|| {
            for r in &mut self.robots {
                let now = r.last_pose_secs.unwrap_or(0.0);
                Self::log_trail(&self.rec, &mut r.estimate, now, FOOTPRINT_COLOR, true)?;
                Self::log_trail(
                    &self.rec,
                    &mut r.ground_truth,
                    now,
                    FOOTPRINT_GT_COLOR,
                    true,
                )?;
            }
            Ok::<(), rerun::RecordingStreamError>(())
        })();
        result.map_err(|e| self.error(e))?;
        self.flush()?;
        // rerun 0.36's file sink never answers a flush once a write has failed (a full disk,
        // a file size limit): its writer thread is gone, and the flush would wait for it for
        // ever. So the flush waits a second at a time, and gives up once the file has not
        // grown for STALLED_SECS of them.
        const STALLED_SECS: u32 = 5;
        let (mut last_len, mut stalled) = (None, 0);
        loop {
            match self
                .rec
                .flush_with_timeout(std::time::Duration::from_secs(1))
            {
                Ok(()) => break,
                Err(rerun::sink::SinkFlushError::Timeout) => {
                    let len = std::fs::metadata(&self.path).map(|m| m.len()).ok();
                    stalled = if len == last_len { stalled + 1 } else { 0 };
                    last_len = len;
                    if stalled >= STALLED_SECS {
                        // Dropping the stream would wait for its stuck thread: leave it.
                        std::mem::forget(self.rec.clone());
                        let why = no_space_left(&self.path)
                            .unwrap_or_else(|| "a write failed (a file size limit?)".into());
                        return Err(self.error(format!(
                            "the Rerun file writer stopped: {why}; free some space and run again"
                        )));
                    }
                }
                Err(e) => return Err(self.error(e)),
            }
        }
        self.rec.disconnect();
        Ok(())
    }
}

/// The bytes of `map` as `rerun::GridMap` draws them. The viewer puts the image's lower-left
/// corner (its last row, as image rows go down) at the translation and image row 0 at the top,
/// `height * cell_size` above it (`re_view_spatial`'s grid map visualizer, 0.36), while a
/// `MapSnapshot` has row 0 at the bottom, at the origin: so the rows are written in reverse,
/// top row first. Cell values are ROS's as bytes: -1 (unknown) becomes 255, as the rviz
/// colormap expects.
pub fn grid_map_image(map: &MapSnapshot) -> Vec<u8> {
    let width = map.geometry.width as usize;
    if width == 0 {
        return Vec::new();
    }
    // Row by row: a flattened iterator does not vectorise, a row's cast does.
    let mut image = Vec::with_capacity(map.occupancy_percent.len());
    for row in map.occupancy_percent.rchunks_exact(width) {
        image.extend(row.iter().map(|v| *v as u8));
    }
    image
}

/// Why nothing more can be written next to `path`, if so: the disk is full (a probe file
/// beside it cannot take a few kilobytes).
fn no_space_left(path: &Path) -> Option<String> {
    use std::io::Write;
    let probe = path.with_extension("space-probe");
    let result = std::fs::File::create(&probe).and_then(|mut f| {
        f.write_all(&[0u8; 16 * 1024])?;
        f.sync_all()
    });
    std::fs::remove_file(&probe).ok();
    match result {
        Err(e) if e.kind() == std::io::ErrorKind::StorageFull => Some(e.to_string()),
        _ => None,
    }
}

impl FrameSink for RerunRecorder {
    fn record(&mut self, frame: &RecordFrame) -> Result<(), RecordError> {
        self.set_time(frame.tick, frame.time_secs)?;
        if !self.blueprint_sent {
            // The first frame carries the walls; a world without walls is fitted to its map.
            let wall_bounds = frame
                .walls
                .as_ref()
                .and_then(|w| Bounds::around(w.iter().flat_map(|s| [s.a, s.b])));
            if wall_bounds.is_some() || frame.merged_map.is_none() {
                self.send_blueprint(wall_bounds)?;
            }
        }
        if let Some(walls) = &frame.walls {
            self.log_walls(walls)?;
        }
        for event in &frame.events {
            self.log_event(event)?;
        }
        if let Some(map) = &frame.merged_map {
            self.offer_map(None, map, frame.time_secs)?;
        }
        for r in &frame.robots {
            let i = self.robot(&r.name, Some(r.half_extents_m));
            self.log_pose(i, frame.time_secs, r.estimate, Some(r.ground_truth))?;
            self.log_frames(i, r.map_from_odom(), r.odometry, Some(r.ground_truth));
            if r.scan_fresh {
                self.log_scan(i, (frame.tick, frame.time_secs), &r.scan, r.scan_estimate)?;
            }
            self.log_plan(i, r.plan.as_deref())?;
            self.log_frontiers(i, r.frontiers.as_deref())?;
            // A lone robot's map is the merged map: drawn once.
            let lone = frame.robots.len() == 1 && frame.merged_map.is_some();
            if let Some(map) = r.map.as_ref().filter(|_| !lone) {
                self.offer_map(Some(&r.name), map, frame.time_secs)?;
            }
            if let Some(graph) = &r.slam_graph {
                let trajectory: Vec<Vec2> =
                    graph.trajectory.iter().map(Pose2::translation).collect();
                let closures: Vec<(Vec2, Vec2)> = graph
                    .loop_closures
                    .iter()
                    .map(|(a, b)| (a.translation(), b.translation()))
                    .collect();
                self.log_slam_graph(i, &trajectory, &closures)?;
            }
        }
        if let Some(c) = frame.coverage_fraction {
            self.log_coverage(c)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rove_engine::grid::Occupancy;

    #[test]
    fn positions_go_into_the_array_rerun_itself_makes() {
        let points: Vec<[f32; 3]> = (0..7)
            .map(|i| [i as f32 * 0.5, -(i as f32), 0.25 * i as f32])
            .collect();
        let ours = positions_batch(points.clone());
        let theirs = rerun::Points3D::update_fields()
            .with_positions(points)
            .positions
            .expect("positions serialise");
        assert_eq!(ours, theirs);
        assert_eq!(positions_batch(Vec::new()), {
            let none: [[f32; 3]; 0] = [];
            rerun::Points3D::update_fields()
                .with_positions(none)
                .positions
                .unwrap()
        });
    }

    /// The cell value the viewer draws at `point_in_world` for a grid map logged as
    /// `log_map` logs it: lower-left corner at `origin_m`, image row 0 at the top,
    /// `height * cell_m` above the corner (the placement of rerun 0.36's grid map visualizer).
    fn drawn_at(map: &MapSnapshot, image: &[u8], point_in_world: Vec2) -> Option<u8> {
        let g = map.geometry;
        let u = ((point_in_world.x - g.origin_m.x) / g.cell_m).floor();
        let top_m = g.origin_m.y + g.height as f32 * g.cell_m;
        let v = ((top_m - point_in_world.y) / g.cell_m).floor();
        if u < 0.0 || v < 0.0 || u >= g.width as f32 || v >= g.height as f32 {
            return None;
        }
        image
            .get(v as usize * g.width as usize + u as usize)
            .copied()
    }

    /// Whether the viewer draws an occupied cell within one cell of `point_in_world` (a point
    /// on a wall may lie on a cell border).
    fn drawn_occupied_near(map: &MapSnapshot, image: &[u8], point_in_world: Vec2) -> bool {
        let c = map.geometry.cell_m;
        (-1..=1).any(|dy| {
            (-1..=1).any(|dx| {
                let p = point_in_world + Vec2::new(dx as f32 * c, dy as f32 * c);
                drawn_at(map, image, p) == Some(100)
            })
        })
    }

    #[test]
    fn map_image_draws_the_office_walls_at_their_world_position() {
        let loaded = crate::scene_arg::load_scene(None).expect("the embedded office parses");
        let built = loaded.build_world().expect("the embedded office builds");
        let grid = built.world.rasterize(0.05, 1.0);
        let map = MapSnapshot::from_grid(&grid);
        let image = grid_map_image(&map);
        assert_eq!(image.len(), map.occupancy_percent.len());
        // Every ground-truth wall, sampled every 10 cm, is drawn occupied where it is.
        let mut samples = 0;
        for s in &built.static_segments {
            let steps = ((s.b - s.a).length() / 0.1).ceil().max(1.0) as usize;
            for k in 0..=steps {
                let p = s.a + (s.b - s.a) * (k as f32 / steps as f32);
                assert!(
                    drawn_occupied_near(&map, &image, p),
                    "the wall point ({:.2}, {:.2}) is not drawn occupied",
                    p.x,
                    p.y
                );
                samples += 1;
            }
        }
        assert!(samples > 500, "only {samples} wall samples");
        // The north-east partition (y = 11.5, x 5.5..10) has no mirror image across the map's
        // middle row (y = 5): an upside-down map would draw a wall at (7.5, -1.5), where the
        // east room is free.
        assert!(drawn_occupied_near(&map, &image, Vec2::new(7.5, 11.5)));
        for p in [
            Vec2::new(7.5, -1.5),
            Vec2::new(0.0, 0.0),
            Vec2::new(-6.5, -4.0),
        ] {
            assert_eq!(grid.at_world(p), Occupancy::Free, "test point {p} is free");
            assert_eq!(
                drawn_at(&map, &image, p),
                Some(0),
                "the free point {p} is not drawn free"
            );
        }
    }

    #[test]
    fn map_image_reverses_rows_and_keeps_unknown_as_255() {
        let geometry = rove_engine::grid::GridGeometry::new(Vec2::ZERO, 1.0, 2, 3);
        let map = MapSnapshot {
            geometry,
            // Row 0 (bottom): unknown, free; row 1: free, occupied; row 2 (top): occupied, free.
            occupancy_percent: vec![-1, 0, 0, 100, 100, 0],
        };
        assert_eq!(grid_map_image(&map), vec![100, 0, 0, 100, 255, 0]);
    }
}
