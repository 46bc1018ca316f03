//! `McapRecorder`: a run as an MCAP file of ROS 2 messages (profile `ros2`, CDR encoding,
//! `ros2msg` schemas, rosbag2's `offered_qos_profiles`), zstd-compressed chunks with message
//! indexes and a summary, so that Foxglove opens it and `ros2 bag play` plays it.
//!
//! Deterministic: no wall-clock time anywhere, single-threaded zstd at a fixed level, chunks
//! cut by a byte count (not by time), channels created in a fixed order; the same run gives
//! the same bytes. Fault tolerant: every finished chunk is flushed to the OS at once, so a
//! killed run leaves a file that a streaming reader reads up to its last complete chunk.

use rove_engine::math::{Pose2, Vec2};
use rove_systems::record::cdr::CdrWriter;
use rove_systems::record::ros2::*;
use rove_systems::record::{EventLevel, FrameSink, MapSnapshot, RecordError, RecordFrame};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, PoisonError};

/// Settings of the MCAP writer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct McapConfig {
    /// Uncompressed bytes after which a chunk is finished and flushed. Default 1 MiB.
    pub chunk_bytes: u64,
    /// zstd level. Default 2: on the 5-minute office run's scans at the default resolution
    /// it gives 24.1 MB against 28.0 MB at level 1 and 23.9 MB at level 3, which takes 2.8x
    /// longer.
    pub zstd_level: u32,
    /// The scans' ranges are recorded rounded to this many metres, 0 for the exact `f32`.
    /// Default 1/1024 m (0.98 mm; a Hokuyo UTM-30LX reports whole millimetres): the exact
    /// ranges carry range noise in every mantissa bit and do not compress (46.1 MB of the
    /// 5-minute office run's 48 MB), rounded to a power of two their low bits are zero (24.1
    /// MB). The SLAM of the run itself sees the exact ranges.
    pub scan_resolution_m: f32,
}

impl Default for McapConfig {
    fn default() -> Self {
        Self {
            chunk_bytes: 1024 * 1024,
            zstd_level: 2,
            scan_resolution_m: 1.0 / 1024.0,
        }
    }
}

/// What was recorded: messages per topic and chunks written.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct McapStats {
    /// Messages per topic.
    pub messages_per_topic: BTreeMap<String, u64>,
    /// All messages.
    pub messages: u64,
    /// Chunks flushed to the file.
    pub chunks: u64,
    /// File size, bytes (after `finish`).
    pub file_bytes: u64,
}

/// The QoS YAML rosbag2 stores per topic (Humble's numeric form, which later releases read too).
pub fn offered_qos_profiles(transient_local: bool) -> String {
    format!(
        "- history: 3\n  depth: 0\n  reliability: 1\n  durability: {}\n  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n  avoid_ros_namespace_conventions: false",
        if transient_local { 1 } else { 2 }
    )
}

/// The value of a mutex that is never locked (see `McapWriter::writer`): no lock, no poison.
fn unlocked<T>(m: &mut Mutex<T>) -> &mut T {
    m.get_mut().unwrap_or_else(PoisonError::into_inner)
}

/// Writes ROS 2 messages into an MCAP file.
pub struct McapWriter {
    path: PathBuf,
    /// In a mutex only to be `Sync` (a sink is a resource): with the `lz4` feature of `mcap`
    /// (for `rove replay`) the writer holds an lz4 encoder, which is `Send` but not `Sync`. It is
    /// never locked: every access goes through `get_mut`.
    writer: Option<Mutex<mcap::Writer<BufWriter<File>>>>,
    config: McapConfig,
    schemas: HashMap<&'static str, u16>,
    channels: HashMap<String, (u16, u32)>,
    cdr: CdrWriter,
    bytes_since_flush: u64,
    stats: McapStats,
}

impl McapWriter {
    /// Creates (truncates) the file and writes the header and `metadata` (a `rove` record).
    pub fn create(
        path: &Path,
        config: McapConfig,
        metadata: BTreeMap<String, String>,
    ) -> Result<Self, RecordError> {
        let err = |e: &dyn std::fmt::Display| RecordError {
            path: path.display().to_string(),
            message: e.to_string(),
        };
        let file = File::create(path).map_err(|e| err(&e))?;
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(config.zstd_level)
            .compression_threads(0)
            .chunk_size(None)
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|e| err(&e))?;
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "rove".into(),
                metadata,
            })
            .map_err(|e| err(&e))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer: Some(Mutex::new(writer)),
            config,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            cdr: CdrWriter::new(),
            bytes_since_flush: 0,
            stats: McapStats::default(),
        })
    }

    fn error(&self, e: impl std::fmt::Display) -> RecordError {
        RecordError {
            path: self.path.display().to_string(),
            message: e.to_string(),
        }
    }

    /// Publishes one message on `topic` at `stamp_nanos` (log and publish time).
    pub fn publish<M: Ros2Message>(
        &mut self,
        topic: &str,
        stamp_nanos: u64,
        message: &M,
    ) -> Result<(), RecordError> {
        self.cdr.reset();
        message.encode(&mut self.cdr);
        let Some(writer) = self.writer.as_mut().map(unlocked) else {
            return Err(self.error("the MCAP file is already finished"));
        };
        let (channel_id, sequence) = match self.channels.get_mut(topic) {
            Some(c) => {
                c.1 += 1;
                *c
            }
            None => {
                let schema_id = match self.schemas.get(M::SCHEMA_NAME) {
                    Some(id) => *id,
                    None => {
                        let id = writer
                            .add_schema(M::SCHEMA_NAME, "ros2msg", M::definition().as_bytes())
                            .map_err(|e| mcap_error(&self.path, &e))?;
                        self.schemas.insert(M::SCHEMA_NAME, id);
                        id
                    }
                };
                // Latched, as ROS publishes them: maps and the static transforms.
                let transient_local =
                    M::SCHEMA_NAME == OccupancyGridMsg::SCHEMA_NAME || topic == "/tf_static";
                let metadata = BTreeMap::from([(
                    "offered_qos_profiles".to_string(),
                    offered_qos_profiles(transient_local),
                )]);
                let id = writer
                    .add_channel(schema_id, topic, "cdr", &metadata)
                    .map_err(|e| mcap_error(&self.path, &e))?;
                self.channels.insert(topic.to_string(), (id, 0));
                (id, 0)
            }
        };
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: stamp_nanos,
            publish_time: stamp_nanos,
        };
        writer
            .write_to_known_channel(&header, self.cdr.bytes())
            .map_err(|e| mcap_error(&self.path, &e))?;
        *self
            .stats
            .messages_per_topic
            .entry(topic.to_string())
            .or_insert(0) += 1;
        self.stats.messages += 1;
        self.bytes_since_flush += self.cdr.bytes().len() as u64 + 31;
        Ok(())
    }

    /// Finishes the chunk and flushes it to the OS once enough bytes are pending.
    pub fn flush_if_full(&mut self) -> Result<(), RecordError> {
        if self.bytes_since_flush >= self.config.chunk_bytes {
            self.flush()?;
        }
        Ok(())
    }

    /// Finishes the current chunk and flushes it to the OS.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        if self.bytes_since_flush == 0 {
            return Ok(());
        }
        if let Some(w) = self.writer.as_mut().map(unlocked) {
            w.flush().map_err(|e| mcap_error(&self.path, &e))?;
        }
        self.bytes_since_flush = 0;
        self.stats.chunks += 1;
        Ok(())
    }

    /// Writes the last chunk, the summary and the footer; returns what was recorded.
    pub fn finish(&mut self) -> Result<McapStats, RecordError> {
        self.flush()?;
        if let Some(w) = self.writer.take() {
            let mut w = w.into_inner().unwrap_or_else(PoisonError::into_inner);
            w.finish().map_err(|e| mcap_error(&self.path, &e))?;
            let mut inner = w.into_inner();
            std::io::Write::flush(&mut inner).map_err(|e| self.error(e))?;
            let file = inner.into_inner().map_err(|e| self.error(e))?;
            file.sync_all().map_err(|e| self.error(e))?;
        }
        self.stats.file_bytes = std::fs::metadata(&self.path).map(|m| m.len()).unwrap_or(0);
        Ok(self.stats.clone())
    }

    /// What was recorded so far.
    pub fn stats(&self) -> &McapStats {
        &self.stats
    }
}

/// Topic and frame names of one robot.
#[derive(Clone, Debug)]
struct RobotTopics {
    scan: String,
    odom: String,
    map: String,
    plan: String,
    frontiers: String,
    slam_trajectory: String,
    loop_closures: String,
    ground_truth: String,
    estimate_error: String,
    odom_frame: String,
    base_frame: String,
    base_gt_frame: String,
    laser_frame: String,
}

impl RobotTopics {
    fn new(name: &str) -> Self {
        Self {
            scan: format!("/{name}/scan"),
            odom: format!("/{name}/odom"),
            map: format!("/{name}/map"),
            plan: format!("/{name}/plan"),
            frontiers: format!("/{name}/frontiers"),
            slam_trajectory: format!("/{name}/slam/trajectory"),
            loop_closures: format!("/{name}/slam/loop_closures"),
            ground_truth: format!("/{name}/ground_truth"),
            estimate_error: format!("/{name}/estimate_error"),
            odom_frame: format!("{name}/odom"),
            base_frame: format!("{name}/base_link"),
            base_gt_frame: format!("{name}/base_link_gt"),
            laser_frame: format!("{name}/laser"),
        }
    }
}

/// The frame of the world map.
pub const MAP_FRAME: &str = "map";

/// A `FrameSink` that writes every tick as ROS 2 messages:
/// `/clock`, `/tf` (map -> <robot>/odom -> <robot>/base_link, and map -> <robot>/base_link_gt),
/// `/tf_static` (<robot>/base_link -> <robot>/laser, the LiDAR's mount at the body's centre,
/// once per robot, when it first appears; the scans are in the laser frame),
/// `/<robot>/scan`, `/<robot>/odom`, `/<robot>/ground_truth`, `/<robot>/estimate_error`,
/// `/<robot>/plan` and `/<robot>/frontiers` (on change), `/<robot>/map` and `/map` (when given,
/// rate limited by the frame), `/coverage` (on change), `/rosout` (the frame's event log: the
/// logger is `script` or the robot's name), and with loop closure, whenever the back end
/// optimised its graph, `/<robot>/slam/trajectory` (`nav_msgs/Path`: the optimised keyframe
/// poses) and `/<robot>/slam/loop_closures` (`geometry_msgs/PoseArray`: the two ends of every
/// accepted closure, one pair after the other).
pub struct McapRecorder {
    writer: McapWriter,
    topics: Vec<RobotTopics>,
    last_plan: Vec<Option<Vec<Vec2>>>,
    last_frontiers: Vec<Option<Vec<Vec2>>>,
    last_coverage: Option<f64>,
    scan_msg: LaserScanMsg,
}

/// `ranges` rounded to multiples of `resolution_m` into `out` (copied when it is 0); infinite
/// ranges (no return) stay infinite.
fn quantise_ranges(ranges: &[f32], resolution_m: f32, out: &mut Vec<f32>) {
    out.clear();
    if resolution_m > 0.0 {
        let per_m = 1.0 / resolution_m;
        out.extend(ranges.iter().map(|r| (r * per_m).round() * resolution_m));
    } else {
        out.extend_from_slice(ranges);
    }
}

/// An error of the MCAP writer on `path`, with the I/O error behind it (such as "No space
/// left on device"), which the writer's own message leaves out.
fn mcap_error(path: &Path, e: &mcap::McapError) -> RecordError {
    let message = match e {
        mcap::McapError::Io(io) => format!("{e}: {io}"),
        _ => e.to_string(),
    };
    RecordError {
        path: path.display().to_string(),
        message,
    }
}

impl McapRecorder {
    /// A recorder writing to `path`; `metadata` goes into the file's `rove` metadata record.
    pub fn create(
        path: &Path,
        config: McapConfig,
        metadata: BTreeMap<String, String>,
    ) -> Result<Self, RecordError> {
        Ok(Self {
            writer: McapWriter::create(path, config, metadata)?,
            topics: Vec::new(),
            last_plan: Vec::new(),
            last_frontiers: Vec::new(),
            last_coverage: None,
            scan_msg: LaserScanMsg::default(),
        })
    }

    /// Finishes the file; returns what was recorded.
    pub fn finish(&mut self) -> Result<McapStats, RecordError> {
        self.writer.finish()
    }

    /// What was recorded so far.
    pub fn stats(&self) -> &McapStats {
        self.writer.stats()
    }

    fn map_msg(map: &MapSnapshot, stamp: u64) -> OccupancyGridMsg {
        let g = map.geometry;
        OccupancyGridMsg {
            header: Header::new(stamp, MAP_FRAME),
            map_load_time: Time::from_nanos(stamp),
            resolution: g.cell_m,
            width: g.width,
            height: g.height,
            origin: Pose::from_pose2(&Pose2::new(g.origin_m.x, g.origin_m.y, 0.0)),
            data: map.occupancy_percent.clone(),
        }
    }

    fn points_to_path(points: &[Vec2], stamp: u64) -> PathMsg {
        let header = Header::new(stamp, MAP_FRAME);
        let poses = points
            .iter()
            .enumerate()
            .map(|(i, p)| {
                // Heading along the path (towards the next point; the last keeps the previous).
                let next = points.get(i + 1).or(if i > 0 { Some(p) } else { None });
                let prev = if i > 0 { points[i - 1] } else { *p };
                let dir = match next {
                    Some(n) if *n != *p => *n - *p,
                    _ => *p - prev,
                };
                let theta = if dir == Vec2::ZERO {
                    0.0
                } else {
                    dir.y.atan2(dir.x)
                };
                PoseStamped {
                    header: header.clone(),
                    pose: Pose::from_pose2(&Pose2::new(p.x, p.y, theta)),
                }
            })
            .collect();
        PathMsg { header, poses }
    }

    fn record_frame(&mut self, frame: &RecordFrame) -> Result<(), RecordError> {
        let stamp = secs_to_nanos(frame.time_secs);
        // Topics by robot index: robots spawned during the run get theirs when they first
        // appear, removed robots keep theirs (indices are never reused).
        // The static transforms of robots seen for the first time, at the frame's earliest
        // instant (its scans'), so that log times never go back.
        let first_stamp = frame
            .robots
            .iter()
            .filter(|r| r.scan_fresh)
            .map(|r| secs_to_nanos(r.scan.stamp_secs))
            .fold(stamp, u64::min);
        let mut mounts = TfMessage::default();
        for r in &frame.robots {
            while self.topics.len() <= r.index as usize {
                let topics = RobotTopics::new(&r.name);
                mounts.transforms.push(TransformStamped {
                    header: Header::new(first_stamp, topics.base_frame.clone()),
                    child_frame_id: topics.laser_frame.clone(),
                    transform: Pose::from_pose2(&Pose2::IDENTITY),
                });
                self.topics.push(topics);
                self.last_plan.push(None);
                self.last_frontiers.push(None);
            }
        }
        if !mounts.transforms.is_empty() {
            self.writer.publish("/tf_static", first_stamp, &mounts)?;
        }
        // Scans first, at their own instant (the start of the tick: the previous frame's
        // instant), then the state at the end of the tick: log times never go back.
        for r in &frame.robots {
            let t = &self.topics[r.index as usize];
            if r.scan_fresh {
                let s = &r.scan;
                let scan_stamp = secs_to_nanos(s.stamp_secs);
                let m = &mut self.scan_msg;
                m.header = Header::new(scan_stamp, t.laser_frame.clone());
                m.angle_min = s.angle_min_rad;
                m.angle_max = s.angle_max_rad();
                m.angle_increment = s.angle_increment_rad;
                m.time_increment = 0.0;
                m.scan_time = r.scan_period_secs as f32;
                m.range_min = s.range_min_m;
                m.range_max = s.range_max_m;
                quantise_ranges(
                    &s.ranges_m,
                    self.writer.config.scan_resolution_m,
                    &mut m.ranges,
                );
                let msg = std::mem::take(&mut self.scan_msg);
                let result = self.writer.publish(&t.scan, scan_stamp, &msg);
                self.scan_msg = msg;
                result?;
            }
        }
        self.writer.publish(
            "/clock",
            stamp,
            &Clock {
                clock: Time::from_nanos(stamp),
            },
        )?;
        if let Some(map) = &frame.merged_map {
            self.writer
                .publish("/map", stamp, &Self::map_msg(map, stamp))?;
        }
        for event in &frame.events {
            let level = match event.level {
                EventLevel::Info => LogMsg::INFO,
                EventLevel::Warn => LogMsg::WARN,
                EventLevel::Error => LogMsg::ERROR,
            };
            let log = LogMsg {
                stamp: Time::from_nanos(stamp),
                level,
                name: event.source.clone(),
                msg: event.text.clone(),
                ..LogMsg::default()
            };
            self.writer.publish("/rosout", stamp, &log)?;
        }
        let mut tf = TfMessage::default();
        for r in &frame.robots {
            let t = &self.topics[r.index as usize];
            let map_from_odom = r.map_from_odom();
            tf.transforms.push(TransformStamped {
                header: Header::new(stamp, MAP_FRAME),
                child_frame_id: t.odom_frame.clone(),
                transform: Pose::from_pose2(&map_from_odom),
            });
            tf.transforms.push(TransformStamped {
                header: Header::new(stamp, t.odom_frame.clone()),
                child_frame_id: t.base_frame.clone(),
                transform: Pose::from_pose2(&r.odometry),
            });
            tf.transforms.push(TransformStamped {
                header: Header::new(stamp, MAP_FRAME),
                child_frame_id: t.base_gt_frame.clone(),
                transform: Pose::from_pose2(&r.ground_truth),
            });
        }
        self.writer.publish("/tf", stamp, &tf)?;
        for r in &frame.robots {
            let i = r.index as usize;
            let t = &self.topics[i];
            let mut odom = OdometryMsg {
                header: Header::new(stamp, t.odom_frame.clone()),
                child_frame_id: t.base_frame.clone(),
                pose: Pose::from_pose2(&r.odometry),
                linear: [r.velocity.v_mps as f64, 0.0, 0.0],
                angular: [0.0, 0.0, r.velocity.omega_rps as f64],
                ..Default::default()
            };
            // Unknown covariance as ROS marks it: -1 on the diagonal's first entry.
            odom.pose_covariance[0] = -1.0;
            odom.twist_covariance[0] = -1.0;
            self.writer.publish(&t.odom, stamp, &odom)?;
            let gt = PoseStamped {
                header: Header::new(stamp, MAP_FRAME),
                pose: Pose::from_pose2(&r.ground_truth),
            };
            self.writer.publish(&t.ground_truth, stamp, &gt)?;
            let error_m = (r.estimate.translation() - r.ground_truth.translation()).length() as f64;
            self.writer
                .publish(&t.estimate_error, stamp, &Float64 { data: error_m })?;
            if r.plan != self.last_plan[i] {
                let path = Self::points_to_path(r.plan.as_deref().unwrap_or(&[]), stamp);
                self.writer.publish(&t.plan, stamp, &path)?;
                self.last_plan[i].clone_from(&r.plan);
            }
            if r.frontiers != self.last_frontiers[i] {
                let poses = r
                    .frontiers
                    .iter()
                    .flatten()
                    .map(|p| Pose::from_pose2(&Pose2::new(p.x, p.y, 0.0)))
                    .collect();
                self.writer.publish(
                    &t.frontiers,
                    stamp,
                    &PoseArray {
                        header: Header::new(stamp, MAP_FRAME),
                        poses,
                    },
                )?;
                self.last_frontiers[i].clone_from(&r.frontiers);
            }
            if let Some(map) = &r.map {
                self.writer
                    .publish(&t.map, stamp, &Self::map_msg(map, stamp))?;
            }
            if let Some(graph) = &r.slam_graph {
                let header = Header::new(stamp, MAP_FRAME);
                let poses = graph
                    .trajectory
                    .iter()
                    .map(|p| PoseStamped {
                        header: header.clone(),
                        pose: Pose::from_pose2(p),
                    })
                    .collect();
                self.writer.publish(
                    &t.slam_trajectory,
                    stamp,
                    &PathMsg {
                        header: header.clone(),
                        poses,
                    },
                )?;
                let ends = graph
                    .loop_closures
                    .iter()
                    .flat_map(|(a, b)| [Pose::from_pose2(a), Pose::from_pose2(b)])
                    .collect();
                self.writer.publish(
                    &t.loop_closures,
                    stamp,
                    &PoseArray {
                        header,
                        poses: ends,
                    },
                )?;
            }
        }
        if let Some(c) = frame.coverage_fraction
            && self.last_coverage != Some(c)
        {
            self.writer
                .publish("/coverage", stamp, &Float64 { data: c })?;
            self.last_coverage = Some(c);
        }
        self.writer.flush_if_full()
    }
}

impl FrameSink for McapRecorder {
    fn record(&mut self, frame: &RecordFrame) -> Result<(), RecordError> {
        self.record_frame(frame)
    }
}

#[cfg(test)]
mod tests {
    use super::quantise_ranges;

    #[test]
    fn ranges_are_rounded_to_the_resolution_and_infinity_stays() {
        let ranges = [0.1234567, 4.000_244, 29.999_9, f32::INFINITY, 0.0];
        let mut out = Vec::new();
        quantise_ranges(&ranges, 1.0 / 1024.0, &mut out);
        assert_eq!(out.len(), ranges.len());
        for (r, q) in ranges.iter().zip(&out).take(3) {
            assert!((r - q).abs() <= 0.5 / 1024.0 + 1e-7, "{r} -> {q}");
            // A multiple of a power of two: the mantissa's low bits are zero (what compresses).
            assert_eq!(q * 1024.0, (q * 1024.0).round());
        }
        assert_eq!(out[3], f32::INFINITY);
        assert_eq!(out[4], 0.0);
        quantise_ranges(&ranges, 0.0, &mut out);
        assert_eq!(out, ranges, "resolution 0 records the exact ranges");
    }
}
