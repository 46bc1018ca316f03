//! The ROS 2 messages rove records: plain structs, their CDR encoding and decoding, and their
//! `ros2msg` definitions in the concatenated form rosbag2 stores in MCAP schemas (the main
//! `.msg` text, then each dependency after a line of 80 `=` and `MSG: pkg/Name`).

use crate::record::cdr::{CdrError, CdrReader, CdrWriter};
use rove_engine::math::Pose2;

const SEPARATOR: &str =
    "================================================================================";

const TIME: (&str, &str) = ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n");
const HEADER: (&str, &str) = (
    "std_msgs/Header",
    "builtin_interfaces/Time stamp\nstring frame_id\n",
);
const POINT: (&str, &str) = ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n");
const VECTOR3: (&str, &str) = ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n");
const QUATERNION: (&str, &str) = (
    "geometry_msgs/Quaternion",
    "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
);
const POSE: (&str, &str) = (
    "geometry_msgs/Pose",
    "Point position\nQuaternion orientation\n",
);
const POSE_STAMPED: (&str, &str) = (
    "geometry_msgs/PoseStamped",
    "std_msgs/Header header\nPose pose\n",
);
const TRANSFORM: (&str, &str) = (
    "geometry_msgs/Transform",
    "Vector3 translation\nQuaternion rotation\n",
);
const TRANSFORM_STAMPED: (&str, &str) = (
    "geometry_msgs/TransformStamped",
    "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
);
const POSE_WITH_COVARIANCE: (&str, &str) = (
    "geometry_msgs/PoseWithCovariance",
    "Pose pose\nfloat64[36] covariance\n",
);
const TWIST: (&str, &str) = ("geometry_msgs/Twist", "Vector3  linear\nVector3  angular\n");
const TWIST_WITH_COVARIANCE: (&str, &str) = (
    "geometry_msgs/TwistWithCovariance",
    "Twist twist\nfloat64[36] covariance\n",
);
const MAP_META_DATA: (&str, &str) = (
    "nav_msgs/MapMetaData",
    "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\ngeometry_msgs/Pose origin\n",
);

fn definition(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = main.to_string();
    for (name, text) in deps {
        s.push_str(SEPARATOR);
        s.push_str("\nMSG: ");
        s.push_str(name);
        s.push('\n');
        s.push_str(text);
    }
    s
}

/// A ROS 2 message type rove records.
pub trait Ros2Message: Sized {
    /// The schema name as rosbag2 writes it, e.g. `sensor_msgs/msg/LaserScan`.
    const SCHEMA_NAME: &'static str;
    /// The concatenated `ros2msg` definition.
    fn definition() -> String;
    /// Appends the message's fields (after the encapsulation header).
    fn encode(&self, w: &mut CdrWriter);
    /// Reads the message's fields (after the encapsulation header).
    fn decode(r: &mut CdrReader) -> Result<Self, CdrError>;

    /// The whole CDR message, header included.
    fn to_cdr(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        self.encode(&mut w);
        w.into_bytes()
    }

    /// Decodes a whole CDR message, header included.
    fn from_cdr(bytes: &[u8]) -> Result<Self, CdrError> {
        Self::decode(&mut CdrReader::new(bytes)?)
    }
}

/// `builtin_interfaces/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds in the second.
    pub nanosec: u32,
}

impl Time {
    /// A time from nanoseconds.
    pub fn from_nanos(nanos: u64) -> Self {
        Self {
            sec: (nanos / 1_000_000_000) as i32,
            nanosec: (nanos % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds (negative times clamp to zero).
    pub fn as_nanos(&self) -> u64 {
        (self.sec.max(0) as u64) * 1_000_000_000 + self.nanosec as u64
    }

    fn encode(&self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }

    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            sec: r.i32()?,
            nanosec: r.u32()?,
        })
    }
}

/// Simulation seconds to integer nanoseconds, rounded (the MCAP log time of a tick).
pub fn secs_to_nanos(secs: f64) -> u64 {
    (secs.max(0.0) * 1e9).round() as u64
}

/// `std_msgs/Header`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Header {
    /// Stamp.
    pub stamp: Time,
    /// Frame of the data.
    pub frame_id: String,
}

impl Header {
    /// A header from a stamp in nanoseconds and a frame.
    pub fn new(stamp_nanos: u64, frame_id: impl Into<String>) -> Self {
        Self {
            stamp: Time::from_nanos(stamp_nanos),
            frame_id: frame_id.into(),
        }
    }

    fn encode(&self, w: &mut CdrWriter) {
        self.stamp.encode(w);
        w.string(&self.frame_id);
    }

    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            stamp: Time::decode(r)?,
            frame_id: r.string()?,
        })
    }
}

/// `geometry_msgs/Pose` (also the layout of a `Transform`): position and unit quaternion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// x, y, z, metres.
    pub position: [f64; 3],
    /// x, y, z, w.
    pub orientation: [f64; 4],
}

impl Default for Pose {
    fn default() -> Self {
        Self {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
        }
    }
}

impl Pose {
    /// The 3D pose of a planar pose (z = 0, rotation about z).
    pub fn from_pose2(pose: &Pose2) -> Self {
        let half = pose.theta as f64 * 0.5;
        Self {
            position: [pose.x as f64, pose.y as f64, 0.0],
            orientation: [0.0, 0.0, half.sin(), half.cos()],
        }
    }

    /// The planar part: x, y and the yaw of the quaternion.
    pub fn to_pose2(&self) -> Pose2 {
        let [x, y, z, w] = self.orientation;
        let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
        Pose2::new(self.position[0] as f32, self.position[1] as f32, yaw as f32)
    }

    fn encode(&self, w: &mut CdrWriter) {
        for v in self.position.iter().chain(&self.orientation) {
            w.f64(*v);
        }
    }

    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            position: r.f64_array()?,
            orientation: r.f64_array()?,
        })
    }
}

/// `rosgraph_msgs/msg/Clock`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Clock {
    /// The simulation time.
    pub clock: Time,
}

impl Ros2Message for Clock {
    const SCHEMA_NAME: &'static str = "rosgraph_msgs/msg/Clock";
    fn definition() -> String {
        definition("builtin_interfaces/Time clock\n", &[TIME])
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.clock.encode(w);
    }
    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            clock: Time::decode(r)?,
        })
    }
}

/// `rcl_interfaces/msg/Log`: a line of a node's log, as ROS 2 publishes it on `/rosout`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LogMsg {
    /// When it was logged.
    pub stamp: Time,
    /// Severity: [`LogMsg::DEBUG`], [`LogMsg::INFO`], [`LogMsg::WARN`], [`LogMsg::ERROR`] or
    /// [`LogMsg::FATAL`].
    pub level: u8,
    /// The logger's name (rove: `script` or the robot's name).
    pub name: String,
    /// The text.
    pub msg: String,
    /// Source file (empty in rove).
    pub file: String,
    /// Function (empty in rove).
    pub function: String,
    /// Source line (0 in rove).
    pub line: u32,
}

impl LogMsg {
    /// Severity of pedantic information.
    pub const DEBUG: u8 = 10;
    /// Severity of what happened as planned.
    pub const INFO: u8 = 20;
    /// Severity of what went wrong and is being handled.
    pub const WARN: u8 = 30;
    /// Severity of a failure.
    pub const ERROR: u8 = 40;
    /// Severity of a failure that ends everything.
    pub const FATAL: u8 = 50;
}

impl Ros2Message for LogMsg {
    const SCHEMA_NAME: &'static str = "rcl_interfaces/msg/Log";
    fn definition() -> String {
        definition(
            "byte DEBUG=10\nbyte INFO=20\nbyte WARN=30\nbyte ERROR=40\nbyte FATAL=50\n\
             builtin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\n\
             string function\nuint32 line\n",
            &[TIME],
        )
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.stamp.encode(w);
        w.u8(self.level);
        w.string(&self.name);
        w.string(&self.msg);
        w.string(&self.file);
        w.string(&self.function);
        w.u32(self.line);
    }
    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            stamp: Time::decode(r)?,
            level: r.u8()?,
            name: r.string()?,
            msg: r.string()?,
            file: r.string()?,
            function: r.string()?,
            line: r.u32()?,
        })
    }
}

/// `std_msgs/msg/Float64`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Float64 {
    /// The value.
    pub data: f64,
}

impl Ros2Message for Float64 {
    const SCHEMA_NAME: &'static str = "std_msgs/msg/Float64";
    fn definition() -> String {
        definition("float64 data\n", &[])
    }
    fn encode(&self, w: &mut CdrWriter) {
        w.f64(self.data);
    }
    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self { data: r.f64()? })
    }
}

/// `geometry_msgs/msg/TransformStamped`: `child_frame_id` expressed in `header.frame_id`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// Child frame.
    pub child_frame_id: String,
    /// `parent_from_child`.
    pub transform: Pose,
}

impl TransformStamped {
    fn encode_fields(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.string(&self.child_frame_id);
        self.transform.encode(w);
    }
    fn decode_fields(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::decode(r)?,
            child_frame_id: r.string()?,
            transform: Pose::decode(r)?,
        })
    }
}

/// A [`TransformStamped`] with its frame names borrowed from the message bytes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransformRef<'a> {
    /// Stamp.
    pub stamp: Time,
    /// Parent frame.
    pub parent: &'a str,
    /// Child frame.
    pub child: &'a str,
    /// `parent_from_child`.
    pub transform: Pose,
}

/// The transforms of a CDR `tf2_msgs/msg/TFMessage`, without copying their frame names (a
/// replayed `/tf` of 100 robots has 300 a tick). Checks what [`TfMessage::from_cdr`] checks.
pub fn transforms_of(bytes: &[u8]) -> Result<Vec<TransformRef<'_>>, CdrError> {
    let r = &mut CdrReader::new(bytes)?;
    let n = r.sequence_len()?;
    let mut transforms = Vec::with_capacity(n);
    for _ in 0..n {
        let stamp = Time::decode(r)?;
        let parent = r.str()?;
        let child = r.str()?;
        transforms.push(TransformRef {
            stamp,
            parent,
            child,
            transform: Pose::decode(r)?,
        });
    }
    Ok(transforms)
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

impl Ros2Message for TfMessage {
    const SCHEMA_NAME: &'static str = "tf2_msgs/msg/TFMessage";
    fn definition() -> String {
        definition(
            "geometry_msgs/TransformStamped[] transforms\n",
            &[
                TRANSFORM_STAMPED,
                HEADER,
                TIME,
                TRANSFORM,
                VECTOR3,
                QUATERNION,
            ],
        )
    }
    fn encode(&self, w: &mut CdrWriter) {
        w.sequence_len(self.transforms.len());
        for t in &self.transforms {
            t.encode_fields(w);
        }
    }
    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        let n = r.sequence_len()?;
        Ok(Self {
            transforms: (0..n)
                .map(|_| TransformStamped::decode_fields(r))
                .collect::<Result<_, _>>()?,
        })
    }
}

/// `sensor_msgs/msg/LaserScan`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LaserScanMsg {
    /// Stamp (time of the first beam) and sensor frame.
    pub header: Header,
    /// First beam angle, rad.
    pub angle_min: f32,
    /// Last beam angle, rad.
    pub angle_max: f32,
    /// Angle between beams, rad.
    pub angle_increment: f32,
    /// Time between beams, s (0: the simulator's scan is instantaneous).
    pub time_increment: f32,
    /// Time between scans, s.
    pub scan_time: f32,
    /// Minimum range, m.
    pub range_min: f32,
    /// Maximum range, m.
    pub range_max: f32,
    /// Ranges, m; `+inf` for no return.
    pub ranges: Vec<f32>,
    /// Intensities (empty: not simulated).
    pub intensities: Vec<f32>,
}

impl Ros2Message for LaserScanMsg {
    const SCHEMA_NAME: &'static str = "sensor_msgs/msg/LaserScan";
    fn definition() -> String {
        definition(
            "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\nfloat32 time_increment\n\
             float32 scan_time\nfloat32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities\n",
            &[HEADER, TIME],
        )
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        for v in [
            self.angle_min,
            self.angle_max,
            self.angle_increment,
            self.time_increment,
            self.scan_time,
            self.range_min,
            self.range_max,
        ] {
            w.f32(v);
        }
        w.f32_sequence(&self.ranges);
        w.f32_sequence(&self.intensities);
    }
    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::decode(r)?,
            angle_min: r.f32()?,
            angle_max: r.f32()?,
            angle_increment: r.f32()?,
            time_increment: r.f32()?,
            scan_time: r.f32()?,
            range_min: r.f32()?,
            range_max: r.f32()?,
            ranges: r.f32_sequence()?,
            intensities: r.f32_sequence()?,
        })
    }
}

/// `nav_msgs/msg/Odometry`.
#[derive(Clone, Debug, PartialEq)]
pub struct OdometryMsg {
    /// Stamp and the odometry frame.
    pub header: Header,
    /// The body frame.
    pub child_frame_id: String,
    /// Pose of the body in the odometry frame.
    pub pose: Pose,
    /// Row-major 6x6 covariance of (x, y, z, roll, pitch, yaw).
    pub pose_covariance: [f64; 36],
    /// Linear velocity in the body frame, m/s.
    pub linear: [f64; 3],
    /// Angular velocity in the body frame, rad/s.
    pub angular: [f64; 3],
    /// Row-major 6x6 covariance of the twist.
    pub twist_covariance: [f64; 36],
}

impl Default for OdometryMsg {
    fn default() -> Self {
        Self {
            header: Header::default(),
            child_frame_id: String::new(),
            pose: Pose::default(),
            pose_covariance: [0.0; 36],
            linear: [0.0; 3],
            angular: [0.0; 3],
            twist_covariance: [0.0; 36],
        }
    }
}

impl Ros2Message for OdometryMsg {
    const SCHEMA_NAME: &'static str = "nav_msgs/msg/Odometry";
    fn definition() -> String {
        definition(
            "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
            &[
                HEADER,
                TIME,
                POSE_WITH_COVARIANCE,
                POSE,
                POINT,
                QUATERNION,
                TWIST_WITH_COVARIANCE,
                TWIST,
                VECTOR3,
            ],
        )
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.string(&self.child_frame_id);
        self.pose.encode(w);
        for v in self
            .pose_covariance
            .iter()
            .chain(&self.linear)
            .chain(&self.angular)
            .chain(&self.twist_covariance)
        {
            w.f64(*v);
        }
    }
    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::decode(r)?,
            child_frame_id: r.string()?,
            pose: Pose::decode(r)?,
            pose_covariance: r.f64_array()?,
            linear: r.f64_array()?,
            angular: r.f64_array()?,
            twist_covariance: r.f64_array()?,
        })
    }
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PoseStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

impl Ros2Message for PoseStamped {
    const SCHEMA_NAME: &'static str = "geometry_msgs/msg/PoseStamped";
    fn definition() -> String {
        definition(
            "std_msgs/Header header\nPose pose\n",
            &[HEADER, TIME, POSE, POINT, QUATERNION],
        )
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        self.pose.encode(w);
    }
    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::decode(r)?,
            pose: Pose::decode(r)?,
        })
    }
}

/// `nav_msgs/msg/Path`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PathMsg {
    /// Stamp and frame.
    pub header: Header,
    /// The poses along the path.
    pub poses: Vec<PoseStamped>,
}

impl Ros2Message for PathMsg {
    const SCHEMA_NAME: &'static str = "nav_msgs/msg/Path";
    fn definition() -> String {
        definition(
            "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
            &[HEADER, TIME, POSE_STAMPED, POSE, POINT, QUATERNION],
        )
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.sequence_len(self.poses.len());
        for p in &self.poses {
            p.encode(w);
        }
    }
    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        let header = Header::decode(r)?;
        let n = r.sequence_len()?;
        Ok(Self {
            header,
            poses: (0..n)
                .map(|_| PoseStamped::decode(r))
                .collect::<Result<_, _>>()?,
        })
    }
}

/// `geometry_msgs/msg/PoseArray` (rove's frontiers: one pose per frontier target).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PoseArray {
    /// Stamp and frame.
    pub header: Header,
    /// The poses.
    pub poses: Vec<Pose>,
}

impl Ros2Message for PoseArray {
    const SCHEMA_NAME: &'static str = "geometry_msgs/msg/PoseArray";
    fn definition() -> String {
        definition(
            "std_msgs/Header header\nPose[] poses\n",
            &[HEADER, TIME, POSE, POINT, QUATERNION],
        )
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.sequence_len(self.poses.len());
        for p in &self.poses {
            p.encode(w);
        }
    }
    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        let header = Header::decode(r)?;
        let n = r.sequence_len()?;
        Ok(Self {
            header,
            poses: (0..n).map(|_| Pose::decode(r)).collect::<Result<_, _>>()?,
        })
    }
}

/// `nav_msgs/msg/OccupancyGrid`: row-major cells, row 0 at `origin` (the lower-left corner);
/// `-1` unknown, `0..=100` occupancy probability in percent.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OccupancyGridMsg {
    /// Stamp and frame.
    pub header: Header,
    /// When the map was loaded (rove: when it was made).
    pub map_load_time: Time,
    /// Cell side, m.
    pub resolution: f32,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Pose of the lower-left corner of cell (0, 0).
    pub origin: Pose,
    /// The cells.
    pub data: Vec<i8>,
}

impl Ros2Message for OccupancyGridMsg {
    const SCHEMA_NAME: &'static str = "nav_msgs/msg/OccupancyGrid";
    fn definition() -> String {
        definition(
            "std_msgs/Header header\nMapMetaData info\nint8[] data\n",
            &[HEADER, TIME, MAP_META_DATA, POSE, POINT, QUATERNION],
        )
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        self.map_load_time.encode(w);
        w.f32(self.resolution);
        w.u32(self.width);
        w.u32(self.height);
        self.origin.encode(w);
        w.i8_sequence(&self.data);
    }
    fn decode(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::decode(r)?,
            map_load_time: Time::decode(r)?,
            resolution: r.f32()?,
            width: r.u32()?,
            height: r.u32()?,
            origin: Pose::decode(r)?,
            data: r.i8_sequence()?,
        })
    }
}

/// The schema name and definition of every message type rove records, in a fixed order.
pub fn all_definitions() -> Vec<(&'static str, String)> {
    vec![
        (Clock::SCHEMA_NAME, Clock::definition()),
        (TfMessage::SCHEMA_NAME, TfMessage::definition()),
        (LaserScanMsg::SCHEMA_NAME, LaserScanMsg::definition()),
        (OdometryMsg::SCHEMA_NAME, OdometryMsg::definition()),
        (
            OccupancyGridMsg::SCHEMA_NAME,
            OccupancyGridMsg::definition(),
        ),
        (PathMsg::SCHEMA_NAME, PathMsg::definition()),
        (PoseStamped::SCHEMA_NAME, PoseStamped::definition()),
        (PoseArray::SCHEMA_NAME, PoseArray::definition()),
        (Float64::SCHEMA_NAME, Float64::definition()),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<M: Ros2Message + PartialEq + std::fmt::Debug>(m: M) {
        let bytes = m.to_cdr();
        assert_eq!(
            M::from_cdr(&bytes).as_ref(),
            Ok(&m),
            "{} round trips",
            M::SCHEMA_NAME
        );
    }

    #[test]
    fn every_message_round_trips() {
        let h = Header::new(1_500_000_000, "r/base_link");
        round_trip(Clock {
            clock: Time::from_nanos(2_000_000_001),
        });
        round_trip(Float64 { data: 0.25 });
        round_trip(LogMsg {
            stamp: Time::from_nanos(3_000_000_000),
            level: LogMsg::WARN,
            name: "husky".into(),
            msg: "follower: Following -> Blocked".into(),
            ..Default::default()
        });
        round_trip(TfMessage {
            transforms: vec![TransformStamped {
                header: h.clone(),
                child_frame_id: "r/odom".into(),
                transform: Pose::default(),
            }],
        });
        round_trip(LaserScanMsg {
            header: h.clone(),
            ranges: vec![1.0, f32::INFINITY],
            range_max: 30.0,
            ..Default::default()
        });
        round_trip(OdometryMsg {
            header: h.clone(),
            child_frame_id: "c".into(),
            linear: [0.5, 0.0, 0.0],
            ..Default::default()
        });
        round_trip(PathMsg {
            header: h.clone(),
            poses: vec![PoseStamped {
                header: h.clone(),
                pose: Pose::default(),
            }],
        });
        round_trip(PoseArray {
            header: h.clone(),
            poses: vec![Pose::default(); 2],
        });
        round_trip(OccupancyGridMsg {
            header: h,
            resolution: 0.05,
            width: 2,
            height: 1,
            data: vec![-1, 100],
            ..Default::default()
        });
    }

    #[test]
    fn a_header_encodes_like_rclcpp() {
        // std_msgs/Header{stamp: {sec: 1, nanosec: 2}, frame_id: "map"} as ROS 2 serialises it.
        let mut w = CdrWriter::new();
        Header::new(1_000_000_002, "map").encode(&mut w);
        assert_eq!(
            w.bytes(),
            &[
                0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 4, 0, 0, 0, b'm', b'a', b'p', 0
            ]
        );
    }

    #[test]
    fn planar_pose_survives_the_quaternion() {
        let p = Pose2::new(1.0, -2.0, 2.5);
        let q = Pose::from_pose2(&p).to_pose2();
        assert!(
            (q.theta - p.theta).abs() < 1e-6 && q.x == p.x && q.y == p.y,
            "{q:?}"
        );
        assert!(TfMessage::definition().contains("\nMSG: geometry_msgs/Quaternion\n"));
    }
}
