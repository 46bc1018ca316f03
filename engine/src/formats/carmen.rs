//! CARMEN laser logs (`FLASER`, `ROBOTLASER1`, `ODOM` lines).
//!
//! A CARMEN log is a text file with one message per line. This reader understands the three
//! messages a 2D SLAM needs and skips everything else (comments starting with `#`, `PARAM`, `SYNC`,
//! `TRUEPOS`, `RAWLASER*`, `NEWLASER`, ...):
//!
//! - `FLASER n r1..rn x y theta odom_x odom_y odom_theta ipc_timestamp hostname logger_timestamp`:
//!   `n` beams over (about) 180 degrees starting at -90 degrees; `x y theta` is the laser pose and
//!   `odom_*` the robot's odometry pose, both in the odometry frame.
//! - `ROBOTLASER1 laser_type start_angle field_of_view angular_resolution maximum_range accuracy
//!   remission_mode num_readings [ranges] num_remissions [remissions] laser_pose_x laser_pose_y
//!   laser_pose_theta robot_pose_x robot_pose_y robot_pose_theta tv rv forward_safety_dist
//!   side_safety_dist turn_axis ipc_timestamp hostname logger_timestamp`.
//! - `ODOM x y theta tv rv accel ipc_timestamp hostname logger_timestamp`.
//!
//! Records come out in **file order**, which is the order the robot moved in; the timestamps of
//! some logs are not monotonic, so do not sort by them. A malformed line of a known message is a
//! [`CarmenError::Malformed`] naming the file, the 1-based line number and what is wrong, unless
//! [`CarmenOptions::skip_bad_lines`] is set, in which case it is counted and skipped.

use crate::math::{Pose2, Real};
use crate::scan::LaserScan;
use std::io::{BufRead, Read};
use std::path::{Path, PathBuf};

/// Ranges at or above this many metres are "no return" in `FLASER` messages, whose header carries
/// no maximum range (SICK scanners report 81.91 m for "nothing seen").
pub const FLASER_MAX_RANGE_M: Real = 80.0;

/// Errors of the CARMEN reader.
#[derive(Debug, thiserror::Error)]
pub enum CarmenError {
    /// The file could not be opened or read.
    #[error("{path}: cannot read CARMEN log: {source}")]
    Io {
        /// The log file.
        path: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// A line is not UTF-8 text (a binary or corrupted file).
    #[error("{path}:{line}: not valid UTF-8 text; is this a CARMEN text log?")]
    NotUtf8 {
        /// The log file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
    },
    /// A line is longer than [`MAX_LINE_BYTES`] (a corrupted or binary file).
    #[error("{path}:{line}: line longer than {MAX_LINE_BYTES} bytes; is this a CARMEN text log?")]
    LineTooLong {
        /// The log file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
    },
    /// A `FLASER`, `ROBOTLASER1` or `ODOM` line could not be parsed.
    #[error("{path}:{line}: malformed {message_type} line: {reason}")]
    Malformed {
        /// The log file (or `<input>` for in-memory readers).
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// The message type of the line (`FLASER`, ...).
        message_type: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// Options of the CARMEN reader.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CarmenOptions {
    /// Count and skip malformed lines instead of failing on the first one. Default `false`.
    pub skip_bad_lines: bool,
}

/// Which message a laser record came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LaserMessage {
    /// An old-style `FLASER` front laser message.
    Flaser,
    /// A `ROBOTLASER1` message.
    RobotLaser1,
}

/// One laser message of a CARMEN log.
#[derive(Clone, Debug, PartialEq)]
pub struct LaserRecord {
    /// The message type it came from.
    pub message: LaserMessage,
    /// Angle of the first beam in the laser frame, radians.
    pub start_angle_rad: Real,
    /// Angle between consecutive beams, radians.
    pub angular_resolution_rad: Real,
    /// Ranges at or above this are "no return", metres.
    pub max_range_m: Real,
    /// The raw ranges as logged, metres.
    pub ranges_m: Vec<Real>,
    /// Pose of the laser in the odometry frame.
    pub odom_from_laser: Pose2,
    /// Pose of the robot in the odometry frame.
    pub odom_from_robot: Pose2,
    /// The IPC timestamp, seconds (the one Kümmerle relations use for MIT CSAIL).
    pub ipc_stamp_secs: f64,
    /// The logger timestamp, seconds.
    pub logger_stamp_secs: f64,
    /// 1-based line number in the file.
    pub line: usize,
}

impl LaserRecord {
    /// The scan as a [`LaserScan`] in the laser frame, stamped with the IPC timestamp. Ranges at or
    /// above `max_range_m`, non-finite or negative ones become `INFINITY` (no return).
    pub fn to_laser_scan(&self) -> LaserScan {
        let max = self.max_range_m;
        LaserScan {
            angle_min_rad: self.start_angle_rad,
            angle_increment_rad: self.angular_resolution_rad,
            range_min_m: 0.0,
            range_max_m: max,
            ranges_m: self
                .ranges_m
                .iter()
                .map(|&r| {
                    if r.is_finite() && r >= 0.0 && r < max {
                        r
                    } else {
                        Real::INFINITY
                    }
                })
                .collect(),
            stamp_secs: self.ipc_stamp_secs,
            stamp_tick: None,
        }
    }
}

/// One `ODOM` message of a CARMEN log.
#[derive(Clone, Debug, PartialEq)]
pub struct OdometryRecord {
    /// Pose of the robot in the odometry frame.
    pub odom_from_robot: Pose2,
    /// Translational velocity, metres per second.
    pub tv_mps: Real,
    /// Rotational velocity, radians per second.
    pub rv_radps: Real,
    /// Acceleration, metres per second squared.
    pub accel_mps2: Real,
    /// The IPC timestamp, seconds.
    pub ipc_stamp_secs: f64,
    /// The logger timestamp, seconds.
    pub logger_stamp_secs: f64,
    /// 1-based line number in the file.
    pub line: usize,
}

/// One record of a CARMEN log.
#[derive(Clone, Debug, PartialEq)]
pub enum CarmenRecord {
    /// A laser scan (`FLASER` or `ROBOTLASER1`).
    Laser(LaserRecord),
    /// An odometry reading (`ODOM`).
    Odometry(OdometryRecord),
}

/// The field of view CARMEN assigns to an old-style `FLASER` message of `num_beams` beams
/// (`carmen_laser_get_fov`): 180 and 360 beams are 1 and 0.5 degree scans that stop one step
/// short of 180 degrees; anything else spans 180 degrees.
fn flaser_fov_rad(num_beams: usize) -> f64 {
    use std::f64::consts::PI;
    match num_beams {
        180 => PI / 180.0 * 179.0,
        360 => PI / 180.0 * 179.5,
        _ => PI,
    }
}

/// Splits a line into whitespace-separated fields and parses them on demand, naming the field that
/// failed.
struct Fields<'a> {
    tokens: std::str::SplitAsciiWhitespace<'a>,
    position: usize,
}

impl<'a> Fields<'a> {
    fn new(rest: &'a str) -> Self {
        Self {
            tokens: rest.split_ascii_whitespace(),
            position: 1,
        }
    }

    fn next_str(&mut self, what: &str) -> Result<&'a str, String> {
        self.position += 1;
        self.tokens
            .next()
            .ok_or_else(|| format!("line ends before field {} ({what})", self.position))
    }

    fn next_f64(&mut self, what: &str) -> Result<f64, String> {
        let token = self.next_str(what)?;
        token.parse::<f64>().map_err(|_| {
            format!(
                "field {} ({what}) is not a number: {token:?}",
                self.position
            )
        })
    }

    /// A number that must be finite (poses, angles, stamps).
    fn next_finite(&mut self, what: &str) -> Result<f64, String> {
        let value = self.next_f64(what)?;
        if value.is_finite() {
            Ok(value)
        } else {
            Err(format!(
                "field {} ({what}) is not finite: {value}",
                self.position
            ))
        }
    }

    fn next_count(&mut self, what: &str, max: usize) -> Result<usize, String> {
        let token = self.next_str(what)?;
        let count = token.parse::<usize>().map_err(|_| {
            format!(
                "field {} ({what}) is not a non-negative integer: {token:?}",
                self.position
            )
        })?;
        if count > max {
            return Err(format!(
                "field {} ({what}) = {count} exceeds the limit {max}",
                self.position
            ));
        }
        Ok(count)
    }

    fn next_pose(&mut self, what: &str) -> Result<Pose2, String> {
        let x = self.next_finite(what)?;
        let y = self.next_finite(what)?;
        let theta = self.next_finite(what)?;
        Ok(Pose2::new(x as Real, y as Real, theta as Real))
    }

    fn end(&mut self) -> Result<(), String> {
        match self.tokens.next() {
            None => Ok(()),
            Some(extra) => Err(format!(
                "unexpected extra field {} ({extra:?})",
                self.position + 1
            )),
        }
    }
}

/// The longest line read, bytes: 16 MiB, room for [`MAX_BEAMS`] ranges and as many remissions
/// at 80 characters each. A longer line is an error, not an unbounded allocation.
pub const MAX_LINE_BYTES: usize = 16 << 20;

/// The largest beam count accepted, against corrupted counts that would allocate gigabytes.
const MAX_BEAMS: usize = 100_000;

/// The hostname and logger timestamp that end every message.
fn parse_tail(fields: &mut Fields<'_>) -> Result<(f64, f64), String> {
    let ipc = fields.next_finite("ipc_timestamp")?;
    fields.next_str("hostname")?;
    let logger = fields.next_finite("logger_timestamp")?;
    fields.end()?;
    Ok((ipc, logger))
}

fn parse_ranges(fields: &mut Fields<'_>, count: usize) -> Result<Vec<Real>, String> {
    let mut ranges = Vec::with_capacity(count);
    for _ in 0..count {
        let r = fields.next_f64("range")?;
        if r.is_nan() {
            return Err(format!("field {} (range) is NaN", fields.position));
        }
        ranges.push(r as Real);
    }
    Ok(ranges)
}

fn parse_flaser(rest: &str, line: usize) -> Result<CarmenRecord, String> {
    let mut fields = Fields::new(rest);
    let n = fields.next_count("num_readings", MAX_BEAMS)?;
    if n < 2 {
        return Err(format!("num_readings = {n}: a scan needs at least 2 beams"));
    }
    let ranges_m = parse_ranges(&mut fields, n)?;
    let odom_from_laser = fields.next_pose("laser pose")?;
    let odom_from_robot = fields.next_pose("odometry pose")?;
    let (ipc_stamp_secs, logger_stamp_secs) = parse_tail(&mut fields)?;
    let fov = flaser_fov_rad(n);
    Ok(CarmenRecord::Laser(LaserRecord {
        message: LaserMessage::Flaser,
        start_angle_rad: (-std::f64::consts::FRAC_PI_2) as Real,
        angular_resolution_rad: (fov / (n - 1) as f64) as Real,
        max_range_m: FLASER_MAX_RANGE_M,
        ranges_m,
        odom_from_laser,
        odom_from_robot,
        ipc_stamp_secs,
        logger_stamp_secs,
        line,
    }))
}

fn parse_robotlaser1(rest: &str, line: usize) -> Result<CarmenRecord, String> {
    let mut fields = Fields::new(rest);
    fields.next_str("laser_type")?;
    let start_angle = fields.next_finite("start_angle")?;
    let fov = fields.next_finite("field_of_view")?;
    let resolution = fields.next_finite("angular_resolution")?;
    let max_range = fields.next_finite("maximum_range")?;
    fields.next_f64("accuracy")?;
    fields.next_str("remission_mode")?;
    let n = fields.next_count("num_readings", MAX_BEAMS)?;
    if n < 2 {
        return Err(format!("num_readings = {n}: a scan needs at least 2 beams"));
    }
    let ranges_m = parse_ranges(&mut fields, n)?;
    let num_remissions = fields.next_count("num_remissions", MAX_BEAMS)?;
    for _ in 0..num_remissions {
        fields.next_f64("remission")?;
    }
    let odom_from_laser = fields.next_pose("laser pose")?;
    let odom_from_robot = fields.next_pose("robot pose")?;
    for what in [
        "tv",
        "rv",
        "forward_safety_dist",
        "side_safety_dist",
        "turn_axis",
    ] {
        fields.next_f64(what)?;
    }
    let (ipc_stamp_secs, logger_stamp_secs) = parse_tail(&mut fields)?;
    if resolution <= 0.0 || fov <= 0.0 || max_range <= 0.0 {
        return Err(format!(
            "field_of_view ({fov}), angular_resolution ({resolution}) and maximum_range ({max_range}) must be positive"
        ));
    }
    Ok(CarmenRecord::Laser(LaserRecord {
        message: LaserMessage::RobotLaser1,
        start_angle_rad: start_angle as Real,
        angular_resolution_rad: resolution as Real,
        max_range_m: max_range as Real,
        ranges_m,
        odom_from_laser,
        odom_from_robot,
        ipc_stamp_secs,
        logger_stamp_secs,
        line,
    }))
}

fn parse_odom(rest: &str, line: usize) -> Result<CarmenRecord, String> {
    let mut fields = Fields::new(rest);
    let odom_from_robot = fields.next_pose("odometry pose")?;
    let tv = fields.next_finite("tv")?;
    let rv = fields.next_finite("rv")?;
    let accel = fields.next_finite("accel")?;
    let (ipc_stamp_secs, logger_stamp_secs) = parse_tail(&mut fields)?;
    Ok(CarmenRecord::Odometry(OdometryRecord {
        odom_from_robot,
        tv_mps: tv as Real,
        rv_radps: rv as Real,
        accel_mps2: accel as Real,
        ipc_stamp_secs,
        logger_stamp_secs,
        line,
    }))
}

/// Parses one line. `Ok(None)` for comments, blank lines and message types this reader skips;
/// `Err((message_type, reason))` for a malformed `FLASER` / `ROBOTLASER1` / `ODOM` line.
pub fn parse_line(text: &str, line: usize) -> Result<Option<CarmenRecord>, (&'static str, String)> {
    let trimmed = text.trim_start();
    let (keyword, rest) = match trimmed.split_once(|c: char| c.is_ascii_whitespace()) {
        Some((keyword, rest)) => (keyword, rest),
        None => (trimmed.trim_end(), ""),
    };
    let parsed = match keyword {
        "FLASER" => parse_flaser(rest, line).map_err(|reason| ("FLASER", reason)),
        "ROBOTLASER1" => parse_robotlaser1(rest, line).map_err(|reason| ("ROBOTLASER1", reason)),
        "ODOM" => parse_odom(rest, line).map_err(|reason| ("ODOM", reason)),
        _ => return Ok(None),
    };
    parsed.map(Some)
}

/// A streaming reader of CARMEN records in file order.
///
/// Iterate it for `Result<CarmenRecord, CarmenError>`; with `skip_bad_lines` malformed lines are
/// counted in [`CarmenReader::skipped_lines`] instead of being returned as errors. An I/O error
/// ends the iteration after being returned once.
pub struct CarmenReader<R: BufRead> {
    reader: R,
    path: PathBuf,
    options: CarmenOptions,
    line_number: usize,
    skipped_lines: usize,
    buffer: String,
    done: bool,
}

impl CarmenReader<std::io::BufReader<std::fs::File>> {
    /// Opens a log file.
    pub fn open(path: &Path, options: CarmenOptions) -> Result<Self, CarmenError> {
        let file = std::fs::File::open(path).map_err(|source| CarmenError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self::new(
            std::io::BufReader::new(file),
            path.to_path_buf(),
            options,
        ))
    }
}

impl<R: BufRead> CarmenReader<R> {
    /// A reader over any buffered input; `path` is only used in error messages.
    pub fn new(reader: R, path: PathBuf, options: CarmenOptions) -> Self {
        Self {
            reader,
            path,
            options,
            line_number: 0,
            skipped_lines: 0,
            buffer: String::new(),
            done: false,
        }
    }

    /// Number of malformed lines skipped so far (only with `skip_bad_lines`).
    pub fn skipped_lines(&self) -> usize {
        self.skipped_lines
    }

    /// Number of lines read so far.
    pub fn lines_read(&self) -> usize {
        self.line_number
    }
}

impl<R: BufRead> Iterator for CarmenReader<R> {
    type Item = Result<CarmenRecord, CarmenError>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.done {
            self.buffer.clear();
            let limit = MAX_LINE_BYTES as u64 + 1;
            match (&mut self.reader).take(limit).read_line(&mut self.buffer) {
                Ok(0) => self.done = true,
                Ok(_) => {
                    self.line_number += 1;
                    if self.buffer.len() > MAX_LINE_BYTES && !self.buffer.ends_with('\n') {
                        if self.options.skip_bad_lines && self.reader.skip_until(b'\n').is_ok() {
                            self.skipped_lines += 1;
                            continue;
                        }
                        self.done = true;
                        return Some(Err(CarmenError::LineTooLong {
                            path: self.path.clone(),
                            line: self.line_number,
                        }));
                    }
                    match parse_line(&self.buffer, self.line_number) {
                        Ok(Some(record)) => return Some(Ok(record)),
                        Ok(None) => {}
                        Err(_) if self.options.skip_bad_lines => self.skipped_lines += 1,
                        Err((message_type, reason)) => {
                            return Some(Err(CarmenError::Malformed {
                                path: self.path.clone(),
                                line: self.line_number,
                                message_type,
                                reason,
                            }));
                        }
                    }
                }
                Err(source) if source.kind() == std::io::ErrorKind::InvalidData => {
                    // `read_line` consumed the line (up to its newline) before refusing it.
                    self.line_number += 1;
                    if self.options.skip_bad_lines {
                        self.skipped_lines += 1;
                        continue;
                    }
                    self.done = true;
                    return Some(Err(CarmenError::NotUtf8 {
                        path: self.path.clone(),
                        line: self.line_number,
                    }));
                }
                Err(source) => {
                    self.done = true;
                    return Some(Err(CarmenError::Io {
                        path: self.path.clone(),
                        source,
                    }));
                }
            }
        }
        None
    }
}

/// A whole log read into memory.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CarmenLog {
    /// The records in file order.
    pub records: Vec<CarmenRecord>,
    /// Malformed lines skipped (only with `skip_bad_lines`).
    pub skipped_lines: usize,
}

impl CarmenLog {
    /// The laser records in file order.
    pub fn lasers(&self) -> impl Iterator<Item = &LaserRecord> {
        self.records.iter().filter_map(|r| match r {
            CarmenRecord::Laser(laser) => Some(laser),
            CarmenRecord::Odometry(_) => None,
        })
    }
}

/// Reads a whole log file; stops at the first error unless `skip_bad_lines` is set.
pub fn read_log(path: &Path, options: CarmenOptions) -> Result<CarmenLog, CarmenError> {
    let mut reader = CarmenReader::open(path, options)?;
    let records = reader.by_ref().collect::<Result<Vec<_>, _>>()?;
    Ok(CarmenLog {
        records,
        skipped_lines: reader.skipped_lines(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_str(
        text: &str,
        options: CarmenOptions,
    ) -> (Vec<Result<CarmenRecord, CarmenError>>, usize) {
        let mut reader = CarmenReader::new(text.as_bytes(), PathBuf::from("test.clf"), options);
        let items: Vec<_> = reader.by_ref().collect();
        (items, reader.skipped_lines())
    }

    const FLASER_LINE: &str =
        "FLASER 5 1.0 2.0 81.91 3.0 4.0 1.5 -2.0 0.5 1.4 -2.1 0.6 1134864629.895182 b21 0.086295\n";

    #[test]
    fn parses_flaser_and_converts_to_scan() {
        let (items, skipped) = read_str(FLASER_LINE, CarmenOptions::default());
        assert_eq!(skipped, 0);
        assert_eq!(items.len(), 1);
        let Ok(CarmenRecord::Laser(laser)) = &items[0] else {
            panic!("expected a laser record: {items:?}")
        };
        assert_eq!(laser.message, LaserMessage::Flaser);
        assert_eq!(laser.ranges_m.len(), 5);
        assert!((laser.start_angle_rad + core::f32::consts::FRAC_PI_2).abs() < 1e-6);
        assert!(
            (laser.angular_resolution_rad - core::f32::consts::FRAC_PI_4).abs() < 1e-6,
            "180 deg / 4 steps"
        );
        assert_eq!(laser.odom_from_laser, Pose2::new(1.5, -2.0, 0.5));
        assert_eq!(laser.odom_from_robot, Pose2::new(1.4, -2.1, 0.6));
        assert_eq!(laser.ipc_stamp_secs, 1134864629.895182);
        assert_eq!(laser.logger_stamp_secs, 0.086295);
        assert_eq!(laser.line, 1);
        let scan = laser.to_laser_scan();
        assert_eq!(scan.ranges_m[2], Real::INFINITY, "81.91 m is no return");
        assert_eq!(scan.hits_in_robot().count(), 4);
        assert_eq!(scan.stamp_secs, laser.ipc_stamp_secs);
    }

    #[test]
    fn flaser_180_beams_is_one_degree() {
        let ranges = vec!["1.0"; 180].join(" ");
        let text = format!("FLASER 180 {ranges} 0 0 0 0 0 0 10.0 host 11.0\n");
        let (items, _) = read_str(&text, CarmenOptions::default());
        let Ok(CarmenRecord::Laser(laser)) = &items[0] else {
            panic!("expected a laser record: {items:?}")
        };
        assert!((laser.angular_resolution_rad - 1.0f32.to_radians()).abs() < 1e-6);
    }

    #[test]
    fn parses_robotlaser1_and_odom_in_file_order() {
        let text = "# comment\n\
            PARAM robot_width 0.5\n\
            ODOM 1.0 2.0 0.1 0.3 0.0 0.0 20.0 host 20.1\n\
            ROBOTLASER1 0 -1.5708 3.1416 1.5708 30.0 0.01 0 3 1.0 40.0 2.0 0 1.1 2.1 0.2 1.0 2.0 0.1 0.3 0.0 0.5 0.5 0.0 10.0 host 10.1\n\
            TRUEPOS 1 2 3 4 5 6 7 h 8\n\
            NEWLASER garbage\n";
        let (items, skipped) = read_str(text, CarmenOptions::default());
        assert_eq!(skipped, 0);
        assert_eq!(items.len(), 2, "{items:?}");
        let Ok(CarmenRecord::Odometry(odom)) = &items[0] else {
            panic!("ODOM first (file order): {items:?}")
        };
        assert_eq!(odom.line, 3);
        assert_eq!(odom.ipc_stamp_secs, 20.0);
        let Ok(CarmenRecord::Laser(laser)) = &items[1] else {
            panic!("then the laser: {items:?}")
        };
        assert_eq!(laser.message, LaserMessage::RobotLaser1);
        assert_eq!(laser.ranges_m, vec![1.0, 40.0, 2.0]);
        assert_eq!(laser.max_range_m, 30.0);
        assert_eq!(laser.odom_from_laser, Pose2::new(1.1, 2.1, 0.2));
        let scan = laser.to_laser_scan();
        assert_eq!(
            scan.ranges_m[1],
            Real::INFINITY,
            "40 m beyond the 30 m maximum"
        );
    }

    #[test]
    fn malformed_lines_name_file_line_and_problem() {
        let cases = [
            ("FLASER 5 1.0 2.0\n", "line ends before"),
            (
                "FLASER 3 1.0 abc 2.0 0 0 0 0 0 0 1.0 h 2.0\n",
                "not a number",
            ),
            ("FLASER x\n", "non-negative integer"),
            ("FLASER 3 1 2 3 0 0 nan 0 0 0 1.0 h 2.0\n", "not finite"),
            (
                "FLASER 3 1 2 3 0 0 0 0 0 0 1.0 h 2.0 extra\n",
                "extra field",
            ),
            ("FLASER 99999999999 1\n", "exceeds"),
            ("ODOM 1 2\n", "line ends before"),
            (
                "ROBOTLASER1 0 -1.5 3.1 1.5 30 0.01 0 2 1.0\n",
                "line ends before",
            ),
        ];
        for (text, expected) in cases {
            let full = format!("# header\n{text}");
            let (items, _) = read_str(&full, CarmenOptions::default());
            let Some(Err(err)) = items.first() else {
                panic!("{text:?} should fail: {items:?}")
            };
            let message = err.to_string();
            assert!(message.starts_with("test.clf:2: malformed"), "{message}");
            assert!(
                message.contains(expected),
                "{text:?}: {message} should mention {expected:?}"
            );
            let (items, skipped) = read_str(
                &full,
                CarmenOptions {
                    skip_bad_lines: true,
                },
            );
            assert!(items.is_empty(), "skipped: {items:?}");
            assert_eq!(skipped, 1);
        }
    }

    #[test]
    fn skip_bad_lines_keeps_good_ones() {
        let text = format!("{FLASER_LINE}FLASER 2 1\n{FLASER_LINE}");
        let (items, skipped) = read_str(
            &text,
            CarmenOptions {
                skip_bad_lines: true,
            },
        );
        assert_eq!(skipped, 1);
        assert_eq!(items.len(), 2);
        assert!(items.iter().all(|r| r.is_ok()));
    }

    #[test]
    fn missing_file_is_io_error() {
        let err = read_log(Path::new("/nonexistent/rove.clf"), CarmenOptions::default());
        assert!(matches!(err, Err(CarmenError::Io { .. })), "{err:?}");
    }
}
