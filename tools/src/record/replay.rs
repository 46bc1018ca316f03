//! `rove replay`: an MCAP of ROS 2 messages (rove's, or one recorded from ROS 2) into a Rerun
//! recording with the entities of a live run. Messages are decoded by schema name:
//! `tf2_msgs/msg/TFMessage`, `sensor_msgs/msg/LaserScan`, `nav_msgs/msg/{Odometry, OccupancyGrid,
//! Path}`, `geometry_msgs/msg/{PoseStamped, PoseArray}`, `std_msgs/msg/Float64`,
//! `rosgraph_msgs/msg/Clock`.
//!
//! Robots are named by their topic namespace (`/<robot>/scan`); topics without one belong to
//! the robot `robot`, except `/map` (the merged map) and `/coverage`. Poses come from `/tf`:
//! `map -> <robot>/odom -> <robot>/base_link` is the estimate, `map -> <robot>/base_link_gt`
//! or `/<robot>/ground_truth` the truth.

use crate::record::rerun_writer::{MapTarget, RecordingLabel, RerunConfig, RerunRecorder};
use rove_engine::grid::GridGeometry;
use rove_engine::math::{Pose2, Vec2};
use rove_engine::scan::LaserScan;
use rove_systems::record::MapSnapshot;
use rove_systems::record::ros2::*;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a replay failed; every message names the input file.
#[derive(Debug, Error)]
pub enum ReplayError {
    /// The file could not be read.
    #[error("{path}: cannot read: {message}")]
    Read {
        /// Input.
        path: PathBuf,
        /// Cause.
        message: String,
    },
    /// Not an MCAP file at all.
    #[error("{path}: not an MCAP file (no MCAP magic at the start)")]
    NotMcap {
        /// Input.
        path: PathBuf,
    },
    /// Truncated or damaged.
    #[error("{path}: damaged or truncated MCAP after {messages} messages: {message}")]
    Damaged {
        /// Input.
        path: PathBuf,
        /// Messages read before the damage.
        messages: u64,
        /// Cause.
        message: String,
    },
    /// A channel whose schema is not one of the supported ROS 2 types.
    #[error(
        "{path}: topic {topic} has unsupported schema \"{schema}\" (encoding {encoding}); supported: {supported}; pass --skip-unknown to ignore it"
    )]
    UnknownSchema {
        /// Input.
        path: PathBuf,
        /// Topic.
        topic: String,
        /// Schema name.
        schema: String,
        /// Message encoding.
        encoding: String,
        /// The supported schema names.
        supported: String,
    },
    /// A message that does not decode as its schema says.
    #[error("{path}: message {index} on {topic} ({schema}) does not decode: {message}")]
    BadMessage {
        /// Input.
        path: PathBuf,
        /// Topic.
        topic: String,
        /// Schema name.
        schema: String,
        /// Index of the message in the file.
        index: u64,
        /// Cause.
        message: String,
    },
    /// The output could not be written.
    #[error("{path}: cannot write: {message}")]
    Write {
        /// Output.
        path: PathBuf,
        /// Cause.
        message: String,
    },
}

/// What a replay converted.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReplayStats {
    /// Messages read per topic.
    pub messages_per_topic: BTreeMap<String, u64>,
    /// Messages skipped (unknown schema with `skip_unknown`).
    pub skipped: u64,
    /// Robots found.
    pub robots: Vec<String>,
}

const SUPPORTED: [&str; 9] = [
    Clock::SCHEMA_NAME,
    TfMessage::SCHEMA_NAME,
    LaserScanMsg::SCHEMA_NAME,
    OdometryMsg::SCHEMA_NAME,
    OccupancyGridMsg::SCHEMA_NAME,
    PathMsg::SCHEMA_NAME,
    PoseStamped::SCHEMA_NAME,
    PoseArray::SCHEMA_NAME,
    Float64::SCHEMA_NAME,
];

/// Schema names are written `pkg/msg/Name` by rosbag2 and sometimes `pkg/Name`.
fn canonical_schema(name: &str) -> String {
    let parts: Vec<&str> = name.split('/').collect();
    if parts.len() == 2 {
        format!("{}/msg/{}", parts[0], parts[1])
    } else {
        name.to_string()
    }
}

/// The robot a topic or frame belongs to: its first path element when there are two or more.
fn namespace_of(name: &str) -> Option<&str> {
    let trimmed = name.trim_start_matches('/');
    let (ns, rest) = trimmed.split_once('/')?;
    if ns.is_empty() || rest.is_empty() {
        None
    } else {
        Some(ns)
    }
}

#[derive(Default)]
struct RobotTf {
    map_from_odom: Option<Pose2>,
    odom_from_base: Option<Pose2>,
    truth: Option<Pose2>,
}

impl RobotTf {
    fn estimate(&self) -> Option<Pose2> {
        match (self.map_from_odom, self.odom_from_base) {
            (Some(a), Some(b)) => Some(a * b),
            (None, Some(b)) => Some(b),
            _ => None,
        }
    }
}

fn map_snapshot(m: &OccupancyGridMsg) -> MapSnapshot {
    let origin = m.origin.to_pose2();
    MapSnapshot {
        geometry: GridGeometry::new(
            Vec2::new(origin.x, origin.y),
            m.resolution,
            m.width,
            m.height,
        ),
        occupancy_percent: m.data.clone(),
    }
}

/// Converts `mcap_path` into a Rerun recording at `rrd_path`, written to a temporary file and
/// renamed at the end, so a failure leaves nothing behind.
pub fn replay(
    mcap_path: &Path,
    rrd_path: &Path,
    skip_unknown: bool,
) -> Result<ReplayStats, ReplayError> {
    let path = mcap_path.to_path_buf();
    let bytes = std::fs::read(mcap_path).map_err(|e| ReplayError::Read {
        path: path.clone(),
        message: e.to_string(),
    })?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(ReplayError::NotMcap { path });
    }
    // Check the whole file before writing anything: schemas known, stream complete.
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| ReplayError::Damaged {
        path: path.clone(),
        messages: 0,
        message: e.to_string(),
    })?;
    for (messages, m) in (0u64..).zip(stream) {
        let m = m.map_err(|e| ReplayError::Damaged {
            path: path.clone(),
            messages,
            message: e.to_string(),
        })?;
        let schema = m
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.as_str())
            .unwrap_or("");
        let supported = m.channel.message_encoding == "cdr"
            && SUPPORTED.contains(&canonical_schema(schema).as_str());
        if !supported && !skip_unknown {
            return Err(ReplayError::UnknownSchema {
                path,
                topic: m.channel.topic.clone(),
                schema: schema.to_string(),
                encoding: m.channel.message_encoding.clone(),
                supported: SUPPORTED.join(", "),
            });
        }
    }
    let mut dt_secs = 0.025;
    let mut half_extents: HashMap<String, Vec2> = HashMap::new();
    let mut recording_id = format!(
        "replay-{}",
        mcap_path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("run")
    );
    let file_name = mcap_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut label = RecordingLabel {
        name: format!("rove replay: {file_name}"),
        properties: vec![("source", mcap_path.display().to_string())],
    };
    if let Ok(Some(summary)) = mcap::Summary::read(&bytes) {
        for index in summary.metadata_indexes.iter().filter(|i| i.name == "rove") {
            if let Ok(meta) = mcap::read::metadata(&bytes, index) {
                let get = |key: &str| meta.metadata.get(key).cloned();
                if let (Some(scene), Some(seed)) = (get("scene"), get("seed")) {
                    let strategy = get("strategy").unwrap_or_else(|| "unknown".to_string());
                    label.name = format!("rove replay: {scene} (seed {seed}, {strategy})");
                    label.properties.extend([
                        ("scene", scene),
                        ("seed", seed),
                        ("strategy", strategy),
                    ]);
                }
                if let Some(dt) = meta.metadata.get("dt_secs").and_then(|v| v.parse().ok()) {
                    dt_secs = dt;
                }
                if let Some(id) = meta.metadata.get("recording_id") {
                    recording_id = format!("{id}-replay");
                }
                for (key, value) in &meta.metadata {
                    if let Some(name) = key
                        .strip_prefix("robot.")
                        .and_then(|k| k.strip_suffix(".half_extents_m"))
                    {
                        let v: Vec<f32> = value
                            .split(',')
                            .filter_map(|s| s.trim().parse().ok())
                            .collect();
                        if v.len() == 2 {
                            half_extents.insert(name.to_string(), Vec2::new(v[0], v[1]));
                        }
                    }
                }
            }
        }
    }

    let tmp = rrd_path.with_extension(format!("rrd.tmp-{}", std::process::id()));
    let write_err = |e: &dyn std::fmt::Display| ReplayError::Write {
        path: rrd_path.to_path_buf(),
        message: e.to_string(),
    };
    let result = (|| {
        let mut rec = RerunRecorder::create(&tmp, &recording_id, &label, RerunConfig::default())
            .map_err(|e| write_err(&e))?;
        let mut tfs: HashMap<String, RobotTf> = HashMap::new();
        let mut stats = ReplayStats::default();
        let stream = mcap::MessageStream::new(&bytes).map_err(|e| ReplayError::Damaged {
            path: path.clone(),
            messages: 0,
            message: e.to_string(),
        })?;
        for (index, m) in (0u64..).zip(stream) {
            let m = m.map_err(|e| ReplayError::Damaged {
                path: path.clone(),
                messages: index,
                message: e.to_string(),
            })?;
            let schema = canonical_schema(
                m.channel
                    .schema
                    .as_ref()
                    .map(|s| s.name.as_str())
                    .unwrap_or(""),
            );
            if m.channel.message_encoding != "cdr" || !SUPPORTED.contains(&schema.as_str()) {
                stats.skipped += 1;
                continue;
            }
            let topic = m.channel.topic.as_str();
            *stats
                .messages_per_topic
                .entry(topic.to_string())
                .or_insert(0) += 1;
            let time_secs = m.log_time as f64 * 1e-9;
            let tick = (time_secs / dt_secs).round() as u64;
            rec.set_time(tick, time_secs);
            let robot_name = namespace_of(topic).unwrap_or("robot").to_string();
            let bad = |e: rove_systems::record::cdr::CdrError| ReplayError::BadMessage {
                path: path.clone(),
                topic: topic.to_string(),
                schema: schema.clone(),
                index,
                message: e.to_string(),
            };
            let data = &m.data[..];
            let mut rec_err = |e: rove_systems::record::RecordError| write_err(&e);
            match schema.as_str() {
                s if s == TfMessage::SCHEMA_NAME => {
                    let tf = TfMessage::from_cdr(data).map_err(bad)?;
                    let mut touched: Vec<String> = Vec::new();
                    for t in &tf.transforms {
                        let child = t.child_frame_id.trim_start_matches('/');
                        let parent = t.header.frame_id.trim_start_matches('/');
                        let Some(name) = namespace_of(child).map(str::to_string) else {
                            continue;
                        };
                        let pose = t.transform.to_pose2();
                        let entry = tfs.entry(name.clone()).or_default();
                        if child.ends_with("/base_link_gt") {
                            entry.truth = Some(pose);
                        } else if child.ends_with("/base_link")
                            || child.ends_with("/base_footprint")
                        {
                            entry.odom_from_base = Some(pose);
                        } else if child.ends_with("/odom") && namespace_of(parent).is_none() {
                            entry.map_from_odom = Some(pose);
                        }
                        if !touched.contains(&name) {
                            touched.push(name);
                        }
                    }
                    for name in touched {
                        let state = &tfs[&name];
                        if let Some(est) = state.estimate() {
                            let i = rec.robot(&name, half_extents.get(&name).copied());
                            rec.log_pose(i, time_secs, est, state.truth)
                                .map_err(&mut rec_err)?;
                        }
                    }
                }
                s if s == LaserScanMsg::SCHEMA_NAME => {
                    let msg = LaserScanMsg::from_cdr(data).map_err(bad)?;
                    let name = namespace_of(&msg.header.frame_id)
                        .unwrap_or(&robot_name)
                        .to_string();
                    let scan = LaserScan {
                        angle_min_rad: msg.angle_min,
                        angle_increment_rad: msg.angle_increment,
                        range_min_m: msg.range_min,
                        range_max_m: msg.range_max,
                        ranges_m: msg.ranges,
                        stamp_secs: msg.header.stamp.as_nanos() as f64 * 1e-9,
                        stamp_tick: None,
                    };
                    let at = tfs
                        .get(&name)
                        .and_then(RobotTf::estimate)
                        .unwrap_or(Pose2::IDENTITY);
                    let i = rec.robot(&name, half_extents.get(&name).copied());
                    rec.log_scan(i, time_secs, &scan, at)
                        .map_err(&mut rec_err)?;
                }
                s if s == OdometryMsg::SCHEMA_NAME => {
                    // Odometry poses reach the recording through /tf; without a tf tree, use them.
                    let msg = OdometryMsg::from_cdr(data).map_err(bad)?;
                    let entry = tfs.entry(robot_name.clone()).or_default();
                    if entry.odom_from_base.is_none() {
                        let i = rec.robot(&robot_name, half_extents.get(&robot_name).copied());
                        rec.log_pose(i, time_secs, msg.pose.to_pose2(), entry.truth)
                            .map_err(&mut rec_err)?;
                    }
                }
                s if s == PoseStamped::SCHEMA_NAME => {
                    let msg = PoseStamped::from_cdr(data).map_err(bad)?;
                    if topic.ends_with("/ground_truth") {
                        tfs.entry(robot_name.clone()).or_default().truth =
                            Some(msg.pose.to_pose2());
                    }
                }
                s if s == OccupancyGridMsg::SCHEMA_NAME => {
                    let msg = OccupancyGridMsg::from_cdr(data).map_err(bad)?;
                    let snapshot = map_snapshot(&msg);
                    let target = if namespace_of(topic).is_none() {
                        MapTarget::Merged
                    } else {
                        MapTarget::Robot(&robot_name)
                    };
                    rec.log_map(target, &snapshot).map_err(&mut rec_err)?;
                }
                s if s == PathMsg::SCHEMA_NAME => {
                    let msg = PathMsg::from_cdr(data).map_err(bad)?;
                    let points: Vec<Vec2> = msg
                        .poses
                        .iter()
                        .map(|p| p.pose.to_pose2().translation())
                        .collect();
                    let i = rec.robot(&robot_name, half_extents.get(&robot_name).copied());
                    rec.log_plan(
                        i,
                        if points.is_empty() {
                            None
                        } else {
                            Some(&points)
                        },
                    )
                    .map_err(&mut rec_err)?;
                }
                s if s == PoseArray::SCHEMA_NAME => {
                    let msg = PoseArray::from_cdr(data).map_err(bad)?;
                    let points: Vec<Vec2> = msg
                        .poses
                        .iter()
                        .map(|p| p.to_pose2().translation())
                        .collect();
                    let i = rec.robot(&robot_name, half_extents.get(&robot_name).copied());
                    rec.log_frontiers(
                        i,
                        if points.is_empty() {
                            None
                        } else {
                            Some(&points)
                        },
                    )
                    .map_err(&mut rec_err)?;
                }
                s if s == Float64::SCHEMA_NAME => {
                    let msg = Float64::from_cdr(data).map_err(bad)?;
                    if topic == "/coverage" {
                        rec.log_coverage(msg.data).map_err(&mut rec_err)?;
                    }
                    // Per-robot estimate errors are recomputed from the poses by `log_pose`.
                }
                _ => {} // Clock: the log time already is the simulation time.
            }
        }
        rec.finish().map_err(|e| write_err(&e))?;
        let mut names: Vec<String> = tfs.keys().cloned().collect();
        names.sort();
        stats.robots = names;
        std::fs::rename(&tmp, rrd_path).map_err(|e| write_err(&e))?;
        Ok(stats)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn namespaces_and_schema_names() {
        assert_eq!(namespace_of("/r0/scan"), Some("r0"));
        assert_eq!(namespace_of("r0/base_link"), Some("r0"));
        assert_eq!(namespace_of("/map"), None);
        assert_eq!(namespace_of("base_link"), None);
        assert_eq!(canonical_schema("nav_msgs/Path"), "nav_msgs/msg/Path");
        assert_eq!(canonical_schema("nav_msgs/msg/Path"), "nav_msgs/msg/Path");
    }
}
