//! `rove replay`: an MCAP of ROS 2 messages (rove's, or a bag recorded from ROS 2) into a
//! Rerun recording with the entities of a live run. Messages are decoded by schema name:
//! `tf2_msgs/msg/TFMessage` (on `/tf` and `/tf_static`), `sensor_msgs/msg/LaserScan`,
//! `nav_msgs/msg/{Odometry, OccupancyGrid, Path}`, `geometry_msgs/msg/{PoseStamped, PoseArray}`,
//! `std_msgs/msg/Float64`, `rosgraph_msgs/msg/Clock`, and `rcl_interfaces/msg/Log` (`/rosout`,
//! into the event log `events/<logger>`).
//!
//! The file is streamed (one chunk in memory at a time), zstd, lz4 and uncompressed chunks
//! alike. What cannot be used is counted, not fatal: topics of other types are listed in
//! [`ReplayStats::skipped_topics`], a message that does not decode is counted in
//! [`ReplayStats::bad_messages`], and a file that ends early (a killed recording) is replayed
//! up to its last complete chunk, with [`ReplayStats::truncated`] saying why it stopped.
//!
//! Poses come from the TF tree (`/tf` and `/tf_static`; a pose is drawn with the latest
//! transforms, a scan with the tree at its own stamp, interpolated between the transforms
//! either side of it, so a scan waits for the transform after it, up to 64 scans):
//! a robot is a frame named `base_link` or `base_footprint`, alone (a single-robot bag: the
//! robot `robot`) or under a namespace (`<robot>/base_link`); its estimate is that frame in the
//! root of its tree (`map`, or `odom` when a bag has no map frame), its truth
//! `<robot>/base_link_gt` or `/<robot>/ground_truth`. A scan is placed with its own frame
//! (`laser`, mounted on `base_link` by `/tf_static`), and belongs to the robot of its frame's
//! namespace, else of its topic's, else `robot`. Without a TF tree, odometry messages give
//! the pose. Topics without a namespace belong to the robot `robot`, except `/map` (the merged
//! map) and `/coverage`.

use crate::record::rerun_writer::{RecordingLabel, RerunConfig, RerunRecorder};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use rove_engine::grid::GridGeometry;
use rove_engine::math::{Pose2, Vec2};
use rove_engine::scan::LaserScan;
use rove_systems::record::ros2::*;
use rove_systems::record::{EventLevel, MapSnapshot, RecordEvent};
use rustc_hash::FxHashMap;
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::io::Read;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a replay failed; every message names the input file. Anything less (an unknown topic,
/// a bad message, a truncated end) is counted in [`ReplayStats`] instead.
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
    /// Damaged or truncated before its first message: nothing to replay.
    #[error("{path}: damaged or truncated MCAP, no message readable: {message}")]
    Damaged {
        /// Input.
        path: PathBuf,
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

/// A topic `rove replay` does not convert.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SkippedTopic {
    /// Its schema name (empty without a schema).
    pub schema: String,
    /// Its message encoding.
    pub encoding: String,
    /// Messages skipped.
    pub messages: u64,
}

/// What a replay converted, and what it could not.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReplayStats {
    /// Messages converted per topic.
    pub messages_per_topic: BTreeMap<String, u64>,
    /// Topics of unsupported types, skipped.
    pub skipped_topics: BTreeMap<String, SkippedTopic>,
    /// Messages of supported types that did not decode, skipped.
    pub bad_messages: u64,
    /// The first few of them: `message N on TOPIC (SCHEMA): why`.
    pub bad_examples: Vec<String>,
    /// Scans placed at the origin because no transform reached their frame.
    pub scans_without_pose: u64,
    /// Why the file ended before its end (truncated or damaged), when it did.
    pub truncated: Option<String>,
    /// Robots found.
    pub robots: Vec<String>,
}

impl ReplayStats {
    /// Messages skipped in all (unknown topics and bad messages).
    pub fn skipped(&self) -> u64 {
        self.skipped_topics
            .values()
            .map(|t| t.messages)
            .sum::<u64>()
            + self.bad_messages
    }
}

/// The schemas `rove replay` converts.
pub const SUPPORTED: [&str; 10] = [
    Clock::SCHEMA_NAME,
    LogMsg::SCHEMA_NAME,
    TfMessage::SCHEMA_NAME,
    LaserScanMsg::SCHEMA_NAME,
    OdometryMsg::SCHEMA_NAME,
    OccupancyGridMsg::SCHEMA_NAME,
    PathMsg::SCHEMA_NAME,
    PoseStamped::SCHEMA_NAME,
    PoseArray::SCHEMA_NAME,
    Float64::SCHEMA_NAME,
];

/// Bad messages quoted in [`ReplayStats::bad_examples`].
const BAD_EXAMPLES: usize = 5;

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

/// The last path element of a frame name (`r0/base_link` -> `base_link`).
fn leaf_of(frame: &str) -> &str {
    frame.rsplit('/').next().unwrap_or(frame)
}

/// The robot a frame or topic without a namespace belongs to.
const DEFAULT_ROBOT: &str = "robot";

/// A frame's transforms to its parent: `/tf_static`'s one, or `/tf`'s recent ones, by stamp.
#[derive(Debug)]
struct Edge {
    parent: String,
    /// (stamp in ns, parent_from_child), oldest first; one entry without a stamp when static.
    history: VecDeque<(u64, Pose2)>,
    is_static: bool,
}

/// `parent_from_child` at `t` within `(ta, a)` .. `(tb, b)`: translation and heading linear in
/// time (the heading the short way round).
fn interpolate((ta, a): (u64, Pose2), (tb, b): (u64, Pose2), t: u64) -> Pose2 {
    if tb <= ta {
        return b;
    }
    let f = ((t.saturating_sub(ta)) as f64 / (tb - ta) as f64).clamp(0.0, 1.0) as f32;
    let dtheta = rove_engine::math::wrap_angle(b.theta - a.theta);
    Pose2::new(
        a.x + (b.x - a.x) * f,
        a.y + (b.y - a.y) * f,
        a.theta + dtheta * f,
    )
}

/// The TF tree from `/tf` and `/tf_static` (frame names without a leading `/`): every frame's
/// transforms to its parent, the recent ones by stamp, so that a scan is placed with the tree
/// at its own stamp, interpolated between the transforms either side of it.
#[derive(Debug, Default)]
struct TfTree {
    edges: FxHashMap<String, Edge>,
}

impl TfTree {
    /// The longest chain followed to a root (a loop in a broken tree ends there).
    const MAX_DEPTH: usize = 64;
    /// Transforms kept per frame: 6.4 s of a 40 Hz `/tf`.
    const HISTORY: usize = 256;

    /// Adds `parent_from_child` at `stamp_ns` (`None`: a static transform, valid at any time).
    fn set(&mut self, parent: &str, child: &str, stamp_ns: Option<u64>, parent_from_child: Pose2) {
        let parent = parent.trim_start_matches('/');
        let child = child.trim_start_matches('/');
        if parent == child {
            return;
        }
        // (A look-up first: the frames of a bag are few, its transforms many.)
        if !self.edges.contains_key(child) {
            self.edges.insert(
                child.to_string(),
                Edge {
                    parent: parent.to_string(),
                    history: VecDeque::new(),
                    is_static: false,
                },
            );
        }
        let edge = self.edges.get_mut(child).expect("inserted above");
        if edge.parent != parent || edge.is_static != stamp_ns.is_none() {
            // Re-parented, or static after dynamic (or back): the history no longer applies.
            edge.parent = parent.to_string();
            edge.history.clear();
        }
        edge.is_static = stamp_ns.is_none();
        let stamp = stamp_ns.unwrap_or(0);
        if edge.is_static {
            edge.history.clear();
        }
        // Stamps out of order are put in their place (bags from several publishers); most come
        // in order, after the newest.
        let at = match edge.history.back() {
            Some((newest, _)) if *newest < stamp => edge.history.len(),
            _ => edge.history.partition_point(|(t, _)| *t <= stamp),
        };
        if at > 0 && edge.history[at - 1].0 == stamp {
            edge.history[at - 1].1 = parent_from_child;
        } else {
            edge.history.insert(at, (stamp, parent_from_child));
        }
        while edge.history.len() > Self::HISTORY {
            edge.history.pop_front();
        }
    }

    /// `parent_from_child` of `edge` at `stamp` (the newest with `None`), and whether the
    /// history reaches that far (a later transform exists, or the edge is static).
    fn edge_at(edge: &Edge, stamp: Option<u64>) -> Option<(Pose2, bool)> {
        let newest = *edge.history.back()?;
        let Some(t) = stamp.filter(|_| !edge.is_static) else {
            return Some((newest.1, true));
        };
        // (The first transform at or after `t`, searched from the newest: a scan waits for
        // the next transform or two, not for older ones.)
        let after = edge
            .history
            .iter()
            .rev()
            .position(|(s, _)| *s < t)
            .map_or(0, |from_back| edge.history.len() - from_back);
        Some(match after {
            0 => (edge.history[0].1, true),
            n if n == edge.history.len() => (newest.1, false),
            n => (interpolate(edge.history[n - 1], edge.history[n], t), true),
        })
    }

    /// `root_from_frame` at `stamp` (the newest transforms with `None`) and whether every
    /// transform of the chain reaches `stamp`; `None` for a frame the tree does not know, or a
    /// root itself.
    fn in_root_at(&self, frame: &str, stamp: Option<u64>) -> Option<(Pose2, bool)> {
        let mut frame = frame.trim_start_matches('/');
        let mut root_from_frame = Pose2::IDENTITY;
        let mut covered = true;
        let mut depth = 0;
        while let Some(edge) = self.edges.get(frame) {
            let (parent_from_frame, reached) = Self::edge_at(edge, stamp)?;
            root_from_frame = parent_from_frame * root_from_frame;
            covered &= reached;
            frame = &edge.parent;
            depth += 1;
            if depth > Self::MAX_DEPTH {
                return None;
            }
        }
        (depth > 0).then_some((root_from_frame, covered))
    }

    /// `root_from_parent` and `parent_from_frame` of `frame` with the newest transforms (a
    /// robot's `map_from_odom` and `odom_from_base_link`; the first is the identity when the
    /// parent is the root).
    fn split_at_parent(&self, frame: &str) -> Option<(Pose2, Pose2)> {
        let edge = self.edges.get(frame.trim_start_matches('/'))?;
        let (parent_from_frame, _) = Self::edge_at(edge, None)?;
        let root_from_parent = self.in_root(&edge.parent).unwrap_or(Pose2::IDENTITY);
        Some((root_from_parent, parent_from_frame))
    }

    /// `root_from_frame` with the newest transforms.
    fn in_root(&self, frame: &str) -> Option<Pose2> {
        self.in_root_at(frame, None).map(|(pose, _)| pose)
    }
}

/// A scan waiting for the transforms after its stamp, to be placed in between.
struct PendingScan {
    robot: String,
    frame: String,
    stamp_ns: u64,
    time_secs: f64,
    scan: LaserScan,
}

/// Scans that may wait for later transforms; past that, the oldest is placed with what is there.
const MAX_PENDING_SCANS: usize = 64;

/// A robot found in the bag.
#[derive(Debug, Default)]
struct RobotFrames {
    /// Its body frame in the TF tree (`base_link`, `r0/base_link`), once seen.
    base: Option<String>,
    /// Its ground-truth frame in the TF tree (`r0/base_link_gt`), once seen.
    truth_frame: Option<String>,
    /// The latest truth from a `ground_truth` topic.
    truth: Option<Pose2>,
    /// Its index in the recorder, once it has one.
    index: Option<usize>,
}

/// The map of a message (its cells moved, not copied), or why its cells do not fit its size.
fn map_snapshot(m: OccupancyGridMsg) -> Result<MapSnapshot, String> {
    let origin = m.origin.to_pose2();
    let geometry = GridGeometry::new(
        Vec2::new(origin.x, origin.y),
        m.resolution,
        m.width,
        m.height,
    );
    if m.data.len() != geometry.len() {
        return Err(format!(
            "{} cells for {} x {}",
            m.data.len(),
            m.width,
            m.height
        ));
    }
    Ok(MapSnapshot {
        geometry,
        occupancy_percent: m.data,
    })
}

/// A channel of the file, as the replay sees it.
#[derive(Clone)]
struct ChannelInfo {
    id: u16,
    topic: String,
    /// Its schema name as written.
    raw_schema: String,
    /// The same in `pkg/msg/Name` form.
    schema: String,
    /// Its message encoding.
    encoding: String,
    /// Whether it is CDR of a schema in [`SUPPORTED`].
    supported: bool,
    /// Its messages converted so far.
    converted: u64,
}

impl ChannelInfo {
    fn of(channel: &mcap::Channel<'_>) -> Self {
        let raw_schema = channel
            .schema
            .as_ref()
            .map_or(String::new(), |s| s.name.clone());
        let schema = canonical_schema(&raw_schema);
        Self {
            id: channel.id,
            topic: channel.topic.clone(),
            supported: channel.message_encoding == "cdr" && SUPPORTED.contains(&schema.as_str()),
            raw_schema,
            schema,
            encoding: channel.message_encoding.clone(),
            converted: 0,
        }
    }
}

/// Messages read ahead: the channels first seen among them, each message's channel, log time
/// and the end of its bytes in `data`, and the error that ended the file after them, if one did.
#[derive(Default)]
struct Batch {
    channels: Vec<ChannelInfo>,
    messages: Vec<(u16, u64, usize)>,
    data: Vec<u8>,
    error: Option<mcap::McapError>,
}

/// Bytes of messages per [`Batch`].
const BATCH_BYTES: usize = 1 << 20;

/// Reads `stream` to its end into batches sent to `batches` (reusing those that come back on
/// `recycled`); stops early when the replay stops taking them.
fn read_ahead<R: Read>(
    mut stream: MessageStream<R>,
    batches: std::sync::mpsc::SyncSender<Batch>,
    recycled: std::sync::mpsc::Receiver<Batch>,
) {
    let mut announced = std::collections::HashSet::new();
    loop {
        let mut batch = recycled.try_recv().unwrap_or_default();
        batch.channels.clear();
        batch.messages.clear();
        batch.data.clear();
        let mut ended = false;
        while batch.data.len() < BATCH_BYTES && batch.messages.len() < 8192 {
            match stream.next() {
                None => {
                    ended = true;
                    break;
                }
                Some(Err(e)) => {
                    batch.error = Some(e);
                    ended = true;
                    break;
                }
                Some(Ok((channel, log_time, data))) => {
                    if announced.insert(channel.id) {
                        batch.channels.push(channel.clone());
                    }
                    batch.data.extend_from_slice(data);
                    batch
                        .messages
                        .push((channel.id, log_time, batch.data.len()));
                }
            }
        }
        if batches.send(batch).is_err() || ended {
            return;
        }
    }
}

/// The messages of an MCAP file in file order, each with its channel and its bytes in one
/// reused buffer (`mcap::io::MessageReader` allocates a `Vec` for every message: a third of a
/// replay's allocations). The same checks: schemas and channels as
/// `mcap`'s own `ChannelAccumulator` links them, a message of an unknown channel is an error,
/// the summary after the data end is parsed but not linked again, and nothing is yielded
/// after the first error.
struct MessageStream<R> {
    source: R,
    reader: LinearReader,
    linker: mcap::read::ChannelAccumulator<'static>,
    channels: HashMap<u16, ChannelInfo>,
    /// The current message's bytes.
    data: Vec<u8>,
    past_data_end: bool,
    done: bool,
}

impl<R: Read> MessageStream<R> {
    fn new(source: R, options: LinearReaderOptions) -> Self {
        Self {
            source,
            reader: LinearReader::new_with_options(options.with_emit_chunks(false)),
            linker: mcap::read::ChannelAccumulator::default(),
            channels: HashMap::new(),
            data: Vec::new(),
            past_data_end: false,
            done: false,
        }
    }

    /// The next message: its channel, log time (ns) and bytes; `None` at the end, and after
    /// an error.
    #[allow(clippy::type_complexity)]
    fn next(&mut self) -> Option<mcap::McapResult<(&mut ChannelInfo, u64, &[u8])>> {
        use mcap::records::{Record, op};
        if self.done {
            return None;
        }
        // Every way out but a message ends the stream.
        self.done = true;
        loop {
            let (opcode, data) = match self.reader.next_event()? {
                Err(e) => return Some(Err(e)),
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    // `Read` says retry on `Interrupted`; notifying zero bytes means the end.
                    let read = loop {
                        match self.source.read(self.reader.insert(need)) {
                            Ok(n) => break n,
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                            Err(e) => return Some(Err(e.into())),
                        }
                    };
                    self.reader.notify_read(read);
                    continue;
                }
                Ok(LinearReadEvent::Record { opcode, data }) => (opcode, data),
            };
            if opcode == op::DATA_END {
                // The summary follows (a chunk cannot hold a data end: its CRC is checked).
                self.past_data_end = true;
                continue;
            }
            let record = match mcap::parse_record(opcode, data) {
                Ok(record) => record,
                Err(e) => return Some(Err(e)),
            };
            if self.past_data_end {
                continue;
            }
            match record {
                Record::Schema { header, data } => {
                    if let Err(e) = self.linker.add_schema_from_slice(header, &data) {
                        return Some(Err(e));
                    }
                }
                Record::Channel(channel) => {
                    let id = channel.id;
                    if let Err(e) = self.linker.add_channel(channel) {
                        return Some(Err(e));
                    }
                    if !self.channels.contains_key(&id)
                        && let Some(linked) = self.linker.get(id)
                    {
                        self.channels.insert(id, ChannelInfo::of(&linked));
                    }
                }
                Record::Message { header, data } => {
                    if !self.channels.contains_key(&header.channel_id) {
                        return Some(Err(mcap::McapError::UnknownChannel(
                            header.sequence,
                            header.channel_id,
                        )));
                    }
                    // (Into the one buffer: the borrow checker cannot hand out the reader's
                    // bytes from inside this loop.)
                    self.data.clear();
                    self.data.extend_from_slice(&data);
                    let channel = self.channels.get_mut(&header.channel_id)?;
                    self.done = false;
                    return Some(Ok((channel, header.log_time, &self.data)));
                }
                _ => {}
            }
        }
    }
}

/// What rove's own recordings say about themselves (the `rove` metadata record).
#[derive(Debug, Default)]
struct RoveMetadata {
    values: BTreeMap<String, String>,
}

/// The longest record, or decompressed chunk, a replay accepts: 512 MiB (a 10,000 x 10,000
/// map is 100 MB; rove's chunks are about a megabyte).
pub const MAX_RECORD_BYTES: usize = 512 << 20;

/// Reads the metadata records before the first chunk or message (where rove writes its own):
/// a few kilobytes of the file at most.
fn leading_metadata(path: &Path) -> RoveMetadata {
    let mut found = RoveMetadata::default();
    let Ok(mut file) = std::fs::File::open(path) else {
        return found;
    };
    // No record can be longer than the file: a damaged length is an error, not an allocation.
    let file_len = file.metadata().map_or(0, |m| m.len());
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_skip_end_magic(true)
            .with_record_length_limit(usize::try_from(file_len).unwrap_or(usize::MAX)),
    );
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                // Best effort: a read error ends the metadata like the end of the file.
                let read = file.read(reader.insert(need)).unwrap_or(0);
                reader.notify_read(read);
            }
            Ok(LinearReadEvent::Record { opcode, data }) => match opcode {
                mcap::records::op::METADATA => {
                    if let Ok(mcap::records::Record::Metadata(m)) = mcap::parse_record(opcode, data)
                        && m.name == "rove"
                    {
                        found.values.extend(m.metadata);
                    }
                }
                mcap::records::op::CHUNK
                | mcap::records::op::MESSAGE
                | mcap::records::op::DATA_END => break,
                _ => {}
            },
            Err(_) => break,
        }
    }
    found
}

/// The replay's state: the recorder, the TF tree and the robots.
struct Replayer {
    rec: RerunRecorder,
    tf: TfTree,
    robots: FxHashMap<String, RobotFrames>,
    /// The robots' names in order (the recorder logs them in this order).
    robot_names: Vec<String>,
    half_extents: HashMap<String, Vec2>,
    dt_secs: f64,
    stats: ReplayStats,
    /// The last `/<robot>/slam/trajectory`, drawn with the loop closures that follow it.
    slam_trajectory: Vec<Vec2>,
    /// Scans whose stamp the TF tree has not reached yet, oldest first.
    pending_scans: VecDeque<PendingScan>,
}

/// A message that does not decode.
struct Bad(String);

impl From<rove_systems::record::cdr::CdrError> for Bad {
    fn from(e: rove_systems::record::cdr::CdrError) -> Self {
        Bad(e.to_string())
    }
}

/// A failure of one message: a bad message (counted) or a failed write (fatal).
enum MessageError {
    Bad(Bad),
    Write(rove_systems::record::RecordError),
}

impl From<rove_systems::record::cdr::CdrError> for MessageError {
    fn from(e: rove_systems::record::cdr::CdrError) -> Self {
        MessageError::Bad(e.into())
    }
}

impl From<rove_systems::record::RecordError> for MessageError {
    fn from(e: rove_systems::record::RecordError) -> Self {
        MessageError::Write(e)
    }
}

impl Replayer {
    fn robot_index(&mut self, name: &str) -> usize {
        if let Some(i) = self.robots.get(name).and_then(|f| f.index) {
            return i;
        }
        self.frames_mut(name);
        let frames = self.robots.get_mut(name).expect("added above");
        Self::recorder_index(&mut self.rec, &self.half_extents, name, frames)
    }

    /// The recorder's index of robot `name` with frames `frames`, registering it when new.
    fn recorder_index(
        rec: &mut RerunRecorder,
        half_extents: &HashMap<String, Vec2>,
        name: &str,
        frames: &mut RobotFrames,
    ) -> usize {
        *frames
            .index
            .get_or_insert_with(|| rec.robot(name, half_extents.get(name).copied()))
    }

    /// The frames of robot `name`, added when new.
    fn frames_mut(&mut self, name: &str) -> &mut RobotFrames {
        if !self.robots.contains_key(name) {
            self.robots.insert(name.to_string(), RobotFrames::default());
            let at = self.robot_names.partition_point(|n| n.as_str() < name);
            self.robot_names.insert(at, name.to_string());
        }
        self.robots.get_mut(name).expect("inserted above")
    }

    /// The robot's estimate and truth from the TF tree `tf` (and its truth topic).
    fn poses_of(tf: &TfTree, frames: &RobotFrames) -> (Option<Pose2>, Option<Pose2>) {
        let estimate = frames.base.as_deref().and_then(|b| tf.in_root(b));
        let truth = frames
            .truth_frame
            .as_deref()
            .and_then(|f| tf.in_root(f))
            .or(frames.truth);
        (estimate, truth)
    }

    fn on_tf(&mut self, data: &[u8], time_secs: f64, is_static: bool) -> Result<(), MessageError> {
        for t in transforms_of(data)? {
            let child = t.child.trim_start_matches('/');
            let stamp = (!is_static).then(|| t.stamp.as_nanos());
            self.tf.set(t.parent, child, stamp, t.transform.to_pose2());
            let robot = namespace_of(child).unwrap_or(DEFAULT_ROBOT);
            match leaf_of(child) {
                "base_link" | "base_footprint" => {
                    let frames = self.frames_mut(robot);
                    // base_link wins over base_footprint when a bag has both.
                    if frames.base.as_deref() != Some(child)
                        && (frames.base.is_none() || leaf_of(child) == "base_link")
                    {
                        frames.base = Some(child.to_string());
                    }
                }
                "base_link_gt" => {
                    let frames = self.frames_mut(robot);
                    if frames.truth_frame.as_deref() != Some(child) {
                        frames.truth_frame = Some(child.to_string());
                    }
                }
                _ => {}
            }
        }
        for name in &self.robot_names {
            let frames = self.robots.get_mut(name).expect("every name has frames");
            let (estimate, truth) = Self::poses_of(&self.tf, frames);
            if let Some(estimate) = estimate {
                let i = Self::recorder_index(&mut self.rec, &self.half_extents, name, frames);
                self.rec.log_pose(i, time_secs, estimate, truth)?;
                if let Some((map_from_odom, odom_from_base)) = frames
                    .base
                    .as_deref()
                    .and_then(|b| self.tf.split_at_parent(b))
                {
                    self.rec.log_frames(i, map_from_odom, odom_from_base, truth);
                }
            }
        }
        self.place_scans(false)
    }

    /// Logs the waiting scans whose stamp the TF tree now reaches, in order (all of them with
    /// `all`, at the end: with the newest transforms); a scan whose frame the tree never
    /// reaches is drawn at the origin and counted.
    fn place_scans(&mut self, all: bool) -> Result<(), MessageError> {
        while let Some(p) = self.pending_scans.front() {
            let overfull = self.pending_scans.len() > MAX_PENDING_SCANS;
            let at = match self.tf.in_root_at(&p.frame, Some(p.stamp_ns)) {
                Some((pose, true)) => pose,
                Some((pose, false)) if all || overfull => pose,
                None if all || overfull => {
                    self.stats.scans_without_pose += 1;
                    Pose2::IDENTITY
                }
                _ => break,
            };
            let p = self.pending_scans.pop_front().expect("front() was Some");
            let i = self.robot_index(&p.robot);
            // At the scan's own time (a buffered row, not a change of the stream's time).
            let tick = (p.time_secs / self.dt_secs).round() as u64;
            self.rec.log_scan(i, (tick, p.time_secs), &p.scan, at)?;
        }
        Ok(())
    }

    fn on_message(
        &mut self,
        topic: &str,
        schema: &str,
        data: &[u8],
        time_secs: f64,
    ) -> Result<(), MessageError> {
        let topic_robot = namespace_of(topic).unwrap_or(DEFAULT_ROBOT);
        match schema {
            s if s == TfMessage::SCHEMA_NAME => {
                self.on_tf(
                    data,
                    time_secs,
                    topic.trim_start_matches('/') == "tf_static",
                )?;
            }
            s if s == LaserScanMsg::SCHEMA_NAME => {
                let msg = LaserScanMsg::from_cdr(data)?;
                let frame = msg.header.frame_id.trim_start_matches('/').to_string();
                let name = namespace_of(&frame).unwrap_or(topic_robot).to_string();
                let stamp_ns = msg.header.stamp.as_nanos();
                let scan = LaserScan {
                    angle_min_rad: msg.angle_min,
                    angle_increment_rad: msg.angle_increment,
                    range_min_m: msg.range_min,
                    range_max_m: msg.range_max,
                    ranges_m: msg.ranges,
                    stamp_secs: msg.header.stamp.as_nanos() as f64 * 1e-9,
                    stamp_tick: None,
                };
                self.robot_index(&name);
                self.pending_scans.push_back(PendingScan {
                    robot: name,
                    frame,
                    stamp_ns,
                    time_secs,
                    scan,
                });
                self.place_scans(false)?;
            }
            s if s == OdometryMsg::SCHEMA_NAME => {
                // Odometry poses reach the recording through /tf; without a tf tree, use them.
                let msg = OdometryMsg::from_cdr(data)?;
                let name = namespace_of(&msg.child_frame_id).unwrap_or(topic_robot);
                self.frames_mut(name);
                let frames = &self.robots[name];
                let tracked = frames
                    .base
                    .as_deref()
                    .is_some_and(|b| self.tf.in_root(b).is_some());
                if !tracked {
                    let truth = frames.truth;
                    let i = self.robot_index(name);
                    self.rec
                        .log_pose(i, time_secs, msg.pose.to_pose2(), truth)?;
                }
            }
            s if s == PoseStamped::SCHEMA_NAME => {
                let msg = PoseStamped::from_cdr(data)?;
                if topic.ends_with("/ground_truth") {
                    self.frames_mut(topic_robot).truth = Some(msg.pose.to_pose2());
                }
            }
            s if s == OccupancyGridMsg::SCHEMA_NAME => {
                let msg = OccupancyGridMsg::from_cdr(data)?;
                let snapshot = map_snapshot(msg).map_err(|e| MessageError::Bad(Bad(e)))?;
                let robot = namespace_of(topic).map(|_| topic_robot);
                // Rate limited as in a live run (`map_period_secs`): a bag's maps at 1 Hz were
                // most of a replay's time and of its recording's bytes.
                self.rec
                    .offer_map(robot, &std::sync::Arc::new(snapshot), time_secs)?;
            }
            s if s == PathMsg::SCHEMA_NAME && topic.ends_with("/slam/trajectory") => {
                let msg = PathMsg::from_cdr(data)?;
                self.slam_trajectory = msg
                    .poses
                    .iter()
                    .map(|p| p.pose.to_pose2().translation())
                    .collect();
            }
            s if s == PoseArray::SCHEMA_NAME && topic.ends_with("/slam/loop_closures") => {
                // Published right after the trajectory of the same graph.
                let msg = PoseArray::from_cdr(data)?;
                let ends: Vec<Vec2> = msg
                    .poses
                    .iter()
                    .map(|p| p.to_pose2().translation())
                    .collect();
                let pairs: Vec<(Vec2, Vec2)> = ends.chunks_exact(2).map(|c| (c[0], c[1])).collect();
                let i = self.robot_index(topic_robot);
                let trajectory = std::mem::take(&mut self.slam_trajectory);
                self.rec.log_slam_graph(i, &trajectory, &pairs)?;
            }
            s if s == PathMsg::SCHEMA_NAME => {
                let msg = PathMsg::from_cdr(data)?;
                let points: Vec<Vec2> = msg
                    .poses
                    .iter()
                    .map(|p| p.pose.to_pose2().translation())
                    .collect();
                let i = self.robot_index(topic_robot);
                self.rec
                    .log_plan(i, (!points.is_empty()).then_some(&points[..]))?;
            }
            s if s == PoseArray::SCHEMA_NAME => {
                let msg = PoseArray::from_cdr(data)?;
                let points: Vec<Vec2> = msg
                    .poses
                    .iter()
                    .map(|p| p.to_pose2().translation())
                    .collect();
                let i = self.robot_index(topic_robot);
                self.rec
                    .log_frontiers(i, (!points.is_empty()).then_some(&points[..]))?;
            }
            s if s == LogMsg::SCHEMA_NAME => {
                let msg = LogMsg::from_cdr(data)?;
                let level = match msg.level {
                    l if l >= LogMsg::ERROR => EventLevel::Error,
                    l if l >= LogMsg::WARN => EventLevel::Warn,
                    _ => EventLevel::Info,
                };
                // A logger name becomes one entity under `events/` (ROS names are dotted).
                let source = msg.name.trim_matches('/').replace('/', ".");
                self.rec.log_event(&RecordEvent {
                    source: if source.is_empty() {
                        "rosout".to_string()
                    } else {
                        source
                    },
                    level,
                    text: msg.msg,
                })?;
            }
            s if s == Float64::SCHEMA_NAME => {
                let msg = Float64::from_cdr(data)?;
                if topic == "/coverage" {
                    self.rec.log_coverage(msg.data)?;
                }
                // Per-robot estimate errors are recomputed from the poses by `log_pose`.
            }
            _ => {} // Clock: the log time already is the simulation time.
        }
        Ok(())
    }
}

/// Converts `mcap_path` into a Rerun recording at `rrd_path`, streaming the file, written to a
/// temporary file and renamed at the end, so a failure leaves nothing behind.
pub fn replay(mcap_path: &Path, rrd_path: &Path) -> Result<ReplayStats, ReplayError> {
    let path = mcap_path.to_path_buf();
    let read_err = |e: &dyn std::fmt::Display| ReplayError::Read {
        path: path.clone(),
        message: e.to_string(),
    };
    let mut file = std::fs::File::open(mcap_path).map_err(|e| read_err(&e))?;
    let mut magic = [0u8; 8];
    let got = file.read(&mut magic).map_err(|e| read_err(&e))?;
    if got < mcap::MAGIC.len() || magic[..] != mcap::MAGIC[..] {
        return Err(ReplayError::NotMcap { path });
    }
    drop(file);
    let meta = leading_metadata(mcap_path);
    let file_name = mcap_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut label = RecordingLabel {
        name: format!("rove replay: {file_name}"),
        properties: vec![("source", mcap_path.display().to_string())],
    };
    let get = |key: &str| meta.values.get(key).cloned();
    if let (Some(scene), Some(seed)) = (get("scene"), get("seed")) {
        let strategy = get("strategy").unwrap_or_else(|| "unknown".to_string());
        label.name = format!("rove replay: {scene} (seed {seed}, {strategy})");
        label
            .properties
            .extend([("scene", scene), ("seed", seed), ("strategy", strategy)]);
    }
    let recording_id = match get("recording_id") {
        Some(id) => format!("{id}-replay"),
        None => format!(
            "replay-{}",
            mcap_path
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("run")
        ),
    };
    let mut half_extents: HashMap<String, Vec2> = HashMap::new();
    for (key, value) in &meta.values {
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
    let dt_secs = get("dt_secs")
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|dt| *dt > 0.0)
        .unwrap_or(0.025);

    let tmp = rrd_path.with_extension(format!("rrd.tmp-{}", std::process::id()));
    let write_err = |e: &dyn std::fmt::Display| ReplayError::Write {
        path: rrd_path.to_path_buf(),
        message: e.to_string(),
    };
    let result = (|| {
        let rec = RerunRecorder::create(&tmp, &recording_id, &label, RerunConfig::default(), None)
            .map_err(|e| write_err(&e))?;
        let mut replayer = Replayer {
            rec,
            tf: TfTree::default(),
            robots: FxHashMap::default(),
            robot_names: Vec::new(),
            half_extents,
            dt_secs,
            stats: ReplayStats::default(),
            slam_trajectory: Vec::new(),
            pending_scans: VecDeque::new(),
        };
        let file = std::fs::File::open(mcap_path).map_err(|e| read_err(&e))?;
        // A chunk's messages are handed out only once the whole chunk is in and its CRC checks
        // out, so a truncated file ends at its last complete chunk.
        // A record (or a chunk's decompressed content) claiming more than the limit is damage:
        // refused before anything is allocated for it.
        let options = LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(MAX_RECORD_BYTES);
        // The file is read and decompressed on a thread of its own, a few batches ahead.
        let source = std::io::BufReader::with_capacity(1 << 20, file);
        let channels = std::thread::scope(|scope| {
            let (batches, from_reader) = std::sync::mpsc::sync_channel::<Batch>(2);
            let (recycle, recycled) = std::sync::mpsc::channel::<Batch>();
            scope.spawn(move || read_ahead(MessageStream::new(source, options), batches, recycled));
            let mut channels: HashMap<u16, ChannelInfo> = HashMap::new();
            let mut last_time_ns = None;
            // `index` counts the messages read before this one (the stream stops at an error).
            let mut index = 0u64;
            while let Ok(mut batch) = from_reader.recv() {
                channels.extend(batch.channels.drain(..).map(|c| (c.id, c)));
                let mut start = 0;
                for &(id, log_time, end) in &batch.messages {
                    let data = &batch.data[start..end];
                    start = end;
                    let channel = channels
                        .get_mut(&id)
                        .expect("a channel comes before its messages");
                    let this = index;
                    index += 1;
                    if !channel.supported {
                        let entry = replayer
                            .stats
                            .skipped_topics
                            .entry(channel.topic.clone())
                            .or_insert_with(|| SkippedTopic {
                                schema: channel.raw_schema.clone(),
                                encoding: channel.encoding.clone(),
                                messages: 0,
                            });
                        entry.messages += 1;
                        continue;
                    }
                    let time_secs = log_time as f64 * 1e-9;
                    // (A tick's messages share its time: the stream's time is set once for them.)
                    if last_time_ns != Some(log_time) {
                        last_time_ns = Some(log_time);
                        let tick = (time_secs / replayer.dt_secs).round() as u64;
                        replayer
                            .rec
                            .set_time(tick, time_secs)
                            .map_err(|e| write_err(&e))?;
                    }
                    let (topic, schema) = (channel.topic.as_str(), channel.schema.as_str());
                    match replayer.on_message(topic, schema, data, time_secs) {
                        Ok(()) => channel.converted += 1,
                        Err(MessageError::Bad(Bad(why))) => {
                            replayer.stats.bad_messages += 1;
                            if replayer.stats.bad_examples.len() < BAD_EXAMPLES {
                                replayer
                                    .stats
                                    .bad_examples
                                    .push(format!("message {this} on {topic} ({schema}): {why}"));
                            }
                        }
                        Err(MessageError::Write(e)) => return Err(write_err(&e)),
                    }
                }
                if let Some(e) = batch.error.take() {
                    if index == 0 {
                        return Err(ReplayError::Damaged {
                            path: path.clone(),
                            message: e.to_string(),
                        });
                    }
                    replayer.stats.truncated = Some(format!("{e} (after {index} messages)"));
                    break;
                }
                // (Its buffers go back to the reader; once the reader has ended, nowhere.)
                recycle.send(batch).ok();
            }
            Ok(channels)
        })?;
        for channel in channels.into_values().filter(|c| c.converted > 0) {
            *replayer
                .stats
                .messages_per_topic
                .entry(channel.topic)
                .or_insert(0) += channel.converted;
        }
        match replayer.place_scans(true) {
            Err(MessageError::Write(e)) => return Err(write_err(&e)),
            Err(MessageError::Bad(_)) | Ok(()) => {}
        }
        replayer.rec.finish().map_err(|e| write_err(&e))?;
        let mut stats = replayer.stats;
        let frames = &replayer.robots;
        stats.robots = (replayer.robot_names.iter())
            .filter(|name| frames[*name].base.is_some() || frames[*name].truth.is_some())
            .cloned()
            .collect();
        if stats.robots.is_empty() {
            stats.robots = replayer.robot_names.clone();
        }
        std::fs::rename(&tmp, rrd_path).map_err(|e| write_err(&e))?;
        Ok(stats)
    })();
    if result.is_err() {
        // Best effort: the temporary file may not exist yet.
        std::fs::remove_file(&tmp).ok();
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An MCAP of two channels (one without a schema) in small zstd chunks.
    fn small_mcap() -> Vec<u8> {
        let mut out = std::io::Cursor::new(Vec::new());
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(2000))
            .create(&mut out)
            .unwrap();
        let schema = w
            .add_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data")
            .unwrap();
        let a = w
            .add_channel(schema, "/a", "cdr", &BTreeMap::new())
            .unwrap();
        let b = w.add_channel(0, "/b", "json", &BTreeMap::new()).unwrap();
        for k in 0..300u32 {
            let header = mcap::records::MessageHeader {
                channel_id: if k % 3 == 0 { b } else { a },
                sequence: k,
                log_time: 1000 * u64::from(k / 2),
                publish_time: 0,
            };
            let data: Vec<u8> = (0..(k % 50)).map(|i| (i * k) as u8).collect();
            w.write_to_known_channel(&header, &data).unwrap();
        }
        w.finish().unwrap();
        drop(w);
        out.into_inner()
    }

    /// (topic, log time, bytes) of every message, and the error that ended the file, if any.
    type Messages = (Vec<(String, u64, Vec<u8>)>, Option<String>);

    fn read_ours(bytes: &[u8]) -> Messages {
        let options = LinearReaderOptions::default().with_prevalidate_chunk_crcs(true);
        let mut stream = MessageStream::new(bytes, options);
        let mut found = Vec::new();
        while let Some(m) = stream.next() {
            match m {
                Ok((channel, time, data)) => {
                    found.push((channel.topic.clone(), time, data.to_vec()))
                }
                Err(e) => return (found, Some(e.to_string())),
            }
        }
        (found, None)
    }

    fn read_mcaps(bytes: &[u8]) -> Messages {
        let options = LinearReaderOptions::default().with_prevalidate_chunk_crcs(true);
        let mut found = Vec::new();
        for m in mcap::io::MessageReader::new_with_options(bytes, options) {
            match m {
                Ok(m) => found.push((m.channel.topic.clone(), m.log_time, m.data.into_owned())),
                Err(e) => return (found, Some(e.to_string())),
            }
        }
        (found, None)
    }

    #[test]
    fn the_message_stream_reads_what_mcaps_own_reader_reads_whole_and_truncated() {
        let bytes = small_mcap();
        let (whole, end) = read_ours(&bytes);
        assert_eq!(whole.len(), 300);
        assert_eq!(end, None);
        assert_eq!((whole, end), read_mcaps(&bytes));
        // Cut anywhere: the same messages, up to the last complete chunk, and the same error.
        for cut in (8..bytes.len()).step_by(97) {
            let (ours, theirs) = (read_ours(&bytes[..cut]), read_mcaps(&bytes[..cut]));
            assert_eq!(ours, theirs, "cut at {cut} of {}", bytes.len());
        }
    }

    #[test]
    fn namespaces_and_schema_names() {
        assert_eq!(namespace_of("/r0/scan"), Some("r0"));
        assert_eq!(namespace_of("r0/base_link"), Some("r0"));
        assert_eq!(namespace_of("/map"), None);
        assert_eq!(namespace_of("base_link"), None);
        assert_eq!(canonical_schema("nav_msgs/Path"), "nav_msgs/msg/Path");
        assert_eq!(canonical_schema("nav_msgs/msg/Path"), "nav_msgs/msg/Path");
        assert_eq!(leaf_of("r0/base_link"), "base_link");
        assert_eq!(leaf_of("base_link"), "base_link");
    }

    #[test]
    fn a_single_robot_tf_tree_places_the_laser_through_the_static_mount() {
        let mut tf = TfTree::default();
        // /tf_static: the laser 0.3 m ahead of the body; /tf: map -> odom -> base_link.
        tf.set("base_link", "laser", None, Pose2::new(0.3, 0.0, 0.0));
        tf.set("map", "odom", Some(1), Pose2::new(1.0, 0.0, 0.0));
        tf.set(
            "/odom",
            "base_link",
            Some(1),
            Pose2::new(0.0, 2.0, std::f32::consts::FRAC_PI_2),
        );
        let laser = tf.in_root("laser").expect("the laser reaches map");
        assert!(
            (laser.x - 1.0).abs() < 1e-5 && (laser.y - 2.3).abs() < 1e-5,
            "{laser:?}"
        );
        let body = tf.in_root("base_link").expect("the body reaches map");
        assert!(
            (body.x - 1.0).abs() < 1e-5 && (body.y - 2.0).abs() < 1e-5,
            "{body:?}"
        );
        assert_eq!(tf.in_root("map"), None, "a root has no parent");
        assert_eq!(tf.in_root("camera"), None, "an unknown frame");
        // A newer transform replaces the old one; a loop ends.
        tf.set("map", "odom", Some(2), Pose2::new(0.0, 0.0, 0.0));
        let body = tf.in_root("base_link").expect("the body reaches map");
        assert!(body.x.abs() < 1e-5, "{body:?}");
        tf.set("base_link", "map", Some(3), Pose2::IDENTITY);
        assert_eq!(tf.in_root("laser"), None, "a loop in the tree");
    }

    #[test]
    fn a_scan_between_two_transforms_is_placed_in_between() {
        let mut tf = TfTree::default();
        tf.set("base_link", "laser", None, Pose2::IDENTITY);
        // The body drives along x at 1 m/s and turns from +170 to -170 degrees (through 180).
        let deg = std::f32::consts::PI / 180.0;
        tf.set(
            "map",
            "base_link",
            Some(0),
            Pose2::new(0.0, 0.0, 170.0 * deg),
        );
        // Not yet reached: the newest transform, flagged.
        let (at, reached) = tf.in_root_at("laser", Some(50_000_000)).unwrap();
        assert!(!reached && at.x.abs() < 1e-6, "{at:?} {reached}");
        tf.set(
            "map",
            "base_link",
            Some(100_000_000),
            Pose2::new(0.1, 0.0, -170.0 * deg),
        );
        let (at, reached) = tf.in_root_at("laser", Some(50_000_000)).unwrap();
        assert!(reached, "a transform after the stamp exists");
        assert!((at.x - 0.05).abs() < 1e-6, "{at:?}");
        // Half way from 170 to -170 the short way round is 180, not 0.
        assert!((at.theta.abs() - 180.0 * deg).abs() < 1e-4, "{at:?}");
        // Before the oldest transform: the oldest; the newest with no stamp.
        assert!(tf.in_root_at("laser", Some(0)).unwrap().0.x.abs() < 1e-6);
        assert!((tf.in_root("laser").unwrap().x - 0.1).abs() < 1e-6);
        // Out-of-order stamps go in their place; the history is bounded.
        tf.set(
            "map",
            "base_link",
            Some(75_000_000),
            Pose2::new(1.0, 0.0, 0.0),
        );
        let (at, _) = tf.in_root_at("laser", Some(75_000_000)).unwrap();
        assert!((at.x - 1.0).abs() < 1e-6, "{at:?}");
        for k in 0..1000u64 {
            tf.set("map", "base_link", Some(200_000_000 + k), Pose2::IDENTITY);
        }
        assert_eq!(tf.edges["base_link"].history.len(), TfTree::HISTORY);
    }
}
