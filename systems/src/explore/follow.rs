//! Path following: pure pursuit within the robot's limits, with a scan safety check, progress
//! tracking and a recovery state machine.
//!
//! [`PathFollower::step`] takes the estimated pose, the body velocity and the robot's own scan
//! and returns a velocity command and a [`FollowStatus`]. The lookahead grows with speed; the
//! speed drops for sharp curvature (turn-rate and lateral-acceleration limits), near the end
//! of the path (so the robot can stop within its deceleration) and when the scan shows
//! something close ahead; a large heading error turns the robot in place. When it is blocked or
//! makes no progress along the path it recovers in escalating steps: (1) rotate in place
//! towards the more open side, (2) back off a short distance, (3) report
//! [`FollowStatus::NeedsReplan`] (the goal choice then counts a failure or blacklists).

use super::guard::{GuardConfig, Manoeuvre, MotionGuard, Obstacles};
use rove_engine::components::{BodyVelocity, VelocityCommand};
use rove_engine::grid::{Occupancy, OccupancyGrid};
use rove_engine::math::{Pose2, Real, Vec2, wrap_angle};
use rove_engine::scan::LaserScan;
use rove_engine::scene::RobotModel;

/// Settings of the path follower.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FollowConfig {
    /// Shortest lookahead, metres. Default 0.5.
    pub lookahead_min_m: Real,
    /// Longest lookahead, metres. Default 1.5.
    pub lookahead_max_m: Real,
    /// Lookahead added per m/s of speed, seconds. Default 1.0.
    pub lookahead_per_mps: Real,
    /// The lookahead shrinks (down to `lookahead_floor_m`) until the straight line to the
    /// lookahead point passes within this distance of every path vertex before it, so the robot
    /// does not cut corners that grid paths take close to walls, metres. Default 0.1.
    pub max_corner_cut_m: Real,
    /// Shortest lookahead when shrinking for corners, metres. Default 0.25.
    pub lookahead_floor_m: Real,
    /// Heading error to the lookahead point above which the robot turns in place, radians.
    /// Default 0.9.
    pub turn_in_place_rad: Real,
    /// Heading error below which turning in place ends, radians. Default 0.3.
    pub turn_in_place_exit_rad: Real,
    /// Turn-rate gain on the heading error while turning in place, 1/s. Default 2.5.
    pub heading_gain: Real,
    /// A turn in place that turns less than [`Self::turn_progress_rad`] in this long is blocked
    /// and starts a back-off recovery, seconds. Default 1.0.
    pub turn_stall_secs: f64,
    /// See [`Self::turn_stall_secs`], radians. Default 0.1.
    pub turn_progress_rad: Real,
    /// The path is done when the robot is this close to its end, metres. Default 0.2.
    pub goal_tolerance_m: Real,
    /// Distance to the end over which the speed ramps down, metres. Default 0.8.
    pub slowdown_m: Real,
    /// Slowest forward speed while following, m/s. Default 0.1.
    pub min_speed_mps: Real,
    /// Lateral acceleration limit on curves (`v^2 * curvature`), m/s^2. Default 1.0.
    pub max_lateral_accel_mps2: Real,
    /// Stop when something is this close ahead of the front of the footprint, metres.
    /// Default 0.3.
    pub safety_stop_m: Real,
    /// Slow down linearly when something is closer than this ahead of the front, metres.
    /// Default 1.0.
    pub safety_slow_m: Real,
    /// Margin added to each side of the footprint for the safety corridor, metres. Default 0.1.
    pub safety_side_margin_m: Real,
    /// Blocked this long starts a recovery, seconds. Default 2.0. Blocked ticks between which
    /// the robot makes no progress of [`Self::progress_min_m`] along the path count as one
    /// spell (a robot nosing at a wall is blocked and let go every other tick), unless
    /// this long passes without one.
    pub blocked_timeout_secs: f64,
    /// Blocked that long within this distance of the path's end, the path is done: the guard
    /// keeps the robot at its margin from what stands at or by the end (a viewpoint next to a
    /// wall), and the LiDAR sees from there what it would see from the end. Metres; default
    /// 0.6.
    pub blocked_reached_m: Real,
    /// No progress of `progress_min_m` along the path for this long starts a recovery,
    /// seconds. Default 6.0.
    pub progress_timeout_secs: f64,
    /// Progress along the path that counts, metres. Default 0.2.
    pub progress_min_m: Real,
    /// Rotation of the rotate-in-place recovery, radians. Default 1.57.
    pub recovery_rotate_rad: Real,
    /// Distance of the back-off recovery, metres. Default 0.4.
    pub backoff_m: Real,
    /// Reverse speed of the back-off recovery, m/s. Default 0.25.
    pub backoff_speed_mps: Real,
    /// A recovery step ends after this long even if incomplete, seconds. Default 4.0.
    pub recovery_timeout_secs: f64,
    /// Progress after a recovery that resets the escalation to its first step, metres.
    /// Default 1.0.
    pub recovery_reset_m: Real,
    /// The motion guard every command passes when obstacles are given
    /// ([`PathFollower::step_guarded`]).
    pub guard: GuardConfig,
}

impl Default for FollowConfig {
    fn default() -> Self {
        Self {
            lookahead_min_m: 0.5,
            lookahead_max_m: 1.5,
            lookahead_per_mps: 1.0,
            max_corner_cut_m: 0.1,
            lookahead_floor_m: 0.25,
            turn_in_place_rad: 0.9,
            turn_in_place_exit_rad: 0.3,
            heading_gain: 2.5,
            turn_stall_secs: 1.0,
            turn_progress_rad: 0.1,
            goal_tolerance_m: 0.2,
            slowdown_m: 0.8,
            min_speed_mps: 0.1,
            max_lateral_accel_mps2: 1.0,
            safety_stop_m: 0.3,
            safety_slow_m: 1.0,
            safety_side_margin_m: 0.1,
            blocked_timeout_secs: 2.0,
            blocked_reached_m: 0.6,
            progress_timeout_secs: 6.0,
            progress_min_m: 0.2,
            recovery_rotate_rad: 1.57,
            backoff_m: 0.4,
            backoff_speed_mps: 0.25,
            recovery_timeout_secs: 4.0,
            recovery_reset_m: 1.0,
            guard: GuardConfig::default(),
        }
    }
}

/// A recovery step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RecoveryKind {
    /// Rotating in place towards the more open side.
    RotateInPlace,
    /// Reversing a short distance.
    BackOff,
    /// Creeping forward a short distance (when wedged with the rear against something).
    CreepForward,
    /// The short motion that gains the most clearance ([`MotionGuard::escape`]), when the
    /// guard refuses what the path asks for; back at it in the same place after a whole cycle
    /// of recovery steps, a few motions in a row to where the robot can turn in place
    /// ([`MotionGuard::manoeuvre`]).
    Escape,
}

/// What the follower is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FollowStatus {
    /// No path.
    Idle,
    /// Driving along the path.
    Following,
    /// At the end of the path (stays so until a new path is set).
    Reached,
    /// Something is close ahead: stopped, waiting (a recovery starts after a while).
    Blocked,
    /// Running a recovery step.
    Recovering(RecoveryKind),
    /// Recovery did not help: plan again or give the goal up (stays so until a new path).
    NeedsReplan,
}

/// One step's output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FollowOutput {
    /// The velocity to ask for.
    pub command: VelocityCommand,
    /// The status after this step.
    pub status: FollowStatus,
    /// Arc length of the robot's projection on the path, metres.
    pub progress_m: Real,
    /// Path length left, metres.
    pub remaining_m: Real,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Recovery {
    kind: RecoveryKind,
    start_pose: Pose2,
    started_secs: f64,
    direction: Real,
    /// The escape motions chosen when an [`RecoveryKind::Escape`] step started.
    escape: Option<Manoeuvre>,
}

/// A pure pursuit path follower for one robot. Buffers are reused between paths.
#[derive(Clone, Debug)]
pub struct PathFollower {
    /// The settings.
    pub config: FollowConfig,
    path: Vec<Vec2>,
    cumulative_m: Vec<Real>,
    segment: usize,
    progress_m: Real,
    turning_in_place: bool,
    best_progress_m: Real,
    last_progress_secs: Option<f64>,
    /// The spell of being blocked: when it began, the progress along the path then and when
    /// the robot was last blocked.
    blocked: Option<BlockedSpell>,
    recovery: Option<Recovery>,
    escalation: u32,
    progress_at_recovery_m: Real,
    /// Where the last recovery started: escalation survives new paths until the robot has
    /// moved away from there (a robot wedged in one place must not restart at the first step
    /// with every replan).
    recovery_anchor_m: Option<Vec2>,
    /// While turning in place: when and at which heading the turn was last seen to progress.
    turn_check: Option<(f64, Real)>,
    /// While turning in place: turn this way (+1 counter-clockwise, -1 clockwise) instead of
    /// the short way, which was blocked.
    turn_the_long_way: Option<Real>,
    latched: Option<FollowStatus>,
    /// The last escape found no safe motion.
    wedged: bool,
}

/// A spell of being blocked ([`PathFollower`]).
#[derive(Clone, Copy, Debug)]
struct BlockedSpell {
    since_secs: f64,
    progress_m: Real,
    last_secs: f64,
}

impl PathFollower {
    /// A follower with no path.
    pub fn new(config: FollowConfig) -> Self {
        Self {
            config,
            path: Vec::new(),
            cumulative_m: Vec::new(),
            segment: 0,
            progress_m: 0.0,
            turning_in_place: false,
            best_progress_m: 0.0,
            last_progress_secs: None,
            blocked: None,
            recovery: None,
            escalation: 0,
            progress_at_recovery_m: 0.0,
            recovery_anchor_m: None,
            turn_check: None,
            turn_the_long_way: None,
            latched: None,
            wedged: false,
        }
    }

    /// Moves the path and everything else held in the map frame by `new_from_old` (a rigid
    /// motion keeps lengths, so the progress along the path stays valid): the robot's frame
    /// was aligned with a team's.
    pub fn move_frame(&mut self, new_from_old: &Pose2) {
        for p in &mut self.path {
            *p = new_from_old.transform_point(*p);
        }
        if let Some(anchor) = &mut self.recovery_anchor_m {
            *anchor = new_from_old.transform_point(*anchor);
        }
        if let Some((_, theta)) = &mut self.turn_check {
            *theta += new_from_old.theta;
        }
    }

    /// Starts following `path_m` (world points, first near the robot); resets progress and any
    /// running recovery (the escalation level is kept until the robot has moved away from where
    /// its last recovery started). An empty path makes the follower idle.
    pub fn set_path(&mut self, path_m: &[Vec2]) {
        self.path.clear();
        self.path.extend_from_slice(path_m);
        self.cumulative_m.clear();
        let mut total = 0.0;
        for (k, p) in self.path.iter().enumerate() {
            if k > 0 {
                total += (*p - self.path[k - 1]).length();
            }
            self.cumulative_m.push(total);
        }
        self.segment = 0;
        self.progress_m = 0.0;
        self.turning_in_place = false;
        self.best_progress_m = 0.0;
        self.last_progress_secs = None;
        self.blocked = None;
        self.recovery = None;
        self.progress_at_recovery_m = 0.0;
        self.turn_check = None;
        self.turn_the_long_way = None;
        self.latched = None;
    }

    /// Drops the path.
    pub fn clear(&mut self) {
        self.set_path(&[]);
    }

    /// The path being followed.
    pub fn path(&self) -> &[Vec2] {
        &self.path
    }

    /// Length of the path, metres.
    pub fn length_m(&self) -> Real {
        self.cumulative_m.last().copied().unwrap_or(0.0)
    }

    /// The point at arc length `s_m` along the path (clamped to its ends).
    pub fn point_at(&self, s_m: Real) -> Vec2 {
        let n = self.path.len();
        if n == 0 {
            return Vec2::ZERO;
        }
        let k = self.cumulative_m.partition_point(|c| *c <= s_m);
        if k == 0 {
            return self.path[0];
        }
        if k >= n {
            return self.path[n - 1];
        }
        let (a, b) = (self.path[k - 1], self.path[k]);
        let seg = self.cumulative_m[k] - self.cumulative_m[k - 1];
        let t = if seg > 1e-9 {
            (s_m - self.cumulative_m[k - 1]) / seg
        } else {
            0.0
        };
        a + (b - a) * t
    }

    /// Projects the robot on the path, searching forward from the current segment within a
    /// window (so a path that passes close to itself does not make the projection jump).
    fn update_projection(&mut self, position: Vec2) {
        let n = self.path.len();
        if n < 2 {
            return;
        }
        let window = self.progress_m + 2.0 * self.config.lookahead_max_m + 1.0;
        let mut best = (Real::INFINITY, self.segment, self.progress_m);
        let mut k = self.segment;
        while k + 1 < n && self.cumulative_m[k] <= window {
            let (a, b) = (self.path[k], self.path[k + 1]);
            let ab = b - a;
            let len2 = ab.length_squared();
            let t = if len2 > 1e-12 {
                ((position - a).dot(ab) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let d = (a + ab * t - position).length();
            if d < best.0 {
                best = (d, k, self.cumulative_m[k] + t * len2.sqrt());
            }
            k += 1;
        }
        self.segment = best.1;
        self.progress_m = best.2;
    }

    /// True when an occupied cell of `grid` lies within `clearance_m` of a path vertex not yet
    /// passed (from the current segment on): the map learned of an obstacle on the path, so
    /// the goal choice should hear [`crate::explore::goals::GoalFeedback::PathBlocked`].
    pub fn remaining_path_blocked(&self, grid: &OccupancyGrid, clearance_m: Real) -> bool {
        let g = &grid.geometry;
        let r = (clearance_m / g.cell_m).ceil() as i64;
        let r2 = (clearance_m / g.cell_m) * (clearance_m / g.cell_m);
        self.path.iter().skip(self.segment + 1).any(|p| {
            let c = g.world_to_grid(*p);
            let (cx, cy) = (c.x.floor() as i64, c.y.floor() as i64);
            (-r..=r).any(|dy| {
                (-r..=r).any(|dx| {
                    let centre = Vec2::new((cx + dx) as Real + 0.5, (cy + dy) as Real + 0.5);
                    (centre - c).length_squared() <= r2
                        && grid.get(cx + dx, cy + dy) == Occupancy::Occupied
                })
            })
        })
    }

    /// The largest distance of a path vertex strictly between arc lengths `from_m` and `to_m`
    /// from the straight line `position -> point_at(to_m)`.
    fn chord_deviation_m(&self, position: Vec2, from_m: Real, to_m: Real) -> Real {
        let target = self.point_at(to_m);
        let first = self.cumulative_m.partition_point(|c| *c <= from_m);
        let mut worst: Real = 0.0;
        for k in first..self.path.len() {
            if self.cumulative_m[k] >= to_m {
                break;
            }
            let ab = target - position;
            let t = ((self.path[k] - position).dot(ab) / ab.length_squared().max(1e-12))
                .clamp(0.0, 1.0);
            worst = worst.max((position + ab * t - self.path[k]).length());
        }
        worst
    }

    /// Distance from the front of the footprint to the nearest return inside the corridor
    /// ahead (footprint width plus margins), metres; infinite when clear or without a scan.
    pub fn clearance_ahead_m(&self, scan: &LaserScan, model: &RobotModel) -> Real {
        let half = model.half_extents_m();
        let half_width = half.y + self.config.safety_side_margin_m;
        let mut nearest = Real::INFINITY;
        for (i, r) in scan.ranges_m.iter().enumerate() {
            if !scan.is_hit(i) {
                continue;
            }
            let (s, c) = scan.beam_angle_rad(i).sin_cos();
            let (x, y) = (c * r, s * r);
            if x > 0.0 && y.abs() <= half_width {
                nearest = nearest.min((x - half.x).max(0.0));
            }
        }
        nearest
    }

    /// +1 when the left half of the scan is more open than the right, else -1.
    fn open_side(scan: Option<&LaserScan>) -> Real {
        let Some(scan) = scan else { return 1.0 };
        let (mut left, mut right) = (0.0, 0.0);
        for (i, r) in scan.ranges_m.iter().enumerate() {
            let r = if r.is_finite() { r.min(5.0) } else { 5.0 };
            let a = scan.beam_angle_rad(i);
            if a > 0.0 {
                left += r;
            } else if a < 0.0 {
                right += r;
            }
        }
        if left >= right { 1.0 } else { -1.0 }
    }

    fn output(&self, command: VelocityCommand, status: FollowStatus) -> FollowOutput {
        FollowOutput {
            command,
            status,
            progress_m: self.progress_m,
            remaining_m: (self.length_m() - self.progress_m).max(0.0),
        }
    }

    /// Starts the next recovery step. The steps escalate: rotate in place towards the open side;
    /// then, cycling while the robot is still near where this began: escape (with a guard:
    /// the motion that gains the most clearance), back off, rotate the other way, creep forward
    /// and give up (replan). A step that cannot move the robot ends early. `turn_blocked` skips
    /// the first rotation (it is what failed).
    fn start_recovery(
        &mut self,
        now_secs: f64,
        pose: &Pose2,
        scan: Option<&LaserScan>,
        turn_blocked: bool,
        guarded: Option<(&Obstacles, &RobotModel, BodyVelocity)>,
    ) -> FollowStatus {
        let position = pose.translation();
        let moved_away = self
            .recovery_anchor_m
            .is_none_or(|a| (position - a).length() > self.config.recovery_reset_m);
        if moved_away
            || self.progress_m - self.progress_at_recovery_m > self.config.recovery_reset_m
        {
            self.escalation = 0;
        }
        self.recovery_anchor_m = Some(position);
        self.progress_at_recovery_m = self.progress_m;
        if turn_blocked && self.escalation == 0 {
            self.escalation = 1;
        }
        let open_side = Self::open_side(scan);
        let step = if self.escalation == 0 {
            0
        } else {
            1 + (self.escalation - 1) % 5
        };
        self.escalation += 1;
        let (kind, direction) = match step {
            0 => (RecoveryKind::RotateInPlace, open_side),
            1 => (RecoveryKind::Escape, open_side),
            2 => (RecoveryKind::BackOff, open_side),
            3 => (RecoveryKind::RotateInPlace, -open_side),
            4 => (RecoveryKind::CreepForward, open_side),
            _ => {
                self.latched = Some(FollowStatus::NeedsReplan);
                return FollowStatus::NeedsReplan;
            }
        };
        let escape = match (kind, guarded) {
            (RecoveryKind::Escape, Some((obstacles, model, velocity))) => {
                let guard = MotionGuard::new(self.config.guard);
                // The first escape in a place is the one motion that gains the most clearance;
                // a robot back at it after a whole cycle (a pocket, where each step gains a
                // little and none leads out) plans a manoeuvre to where it can turn.
                let planned = (self.escalation > 2)
                    .then(|| guard.manoeuvre(obstacles, model, velocity))
                    .flatten();
                match planned.or_else(|| {
                    guard
                        .escape(obstacles, model, velocity)
                        .map(|c| Manoeuvre::single(c, self.config.guard.escape_secs))
                }) {
                    Some(manoeuvre) => Some(manoeuvre),
                    None => {
                        // Nothing is safe from here: wedged (the caller reports it when it
                        // lasts); try the next step at once.
                        self.wedged = true;
                        return self.start_recovery(now_secs, pose, scan, true, guarded);
                    }
                }
            }
            // Without obstacles there is nothing to escape from: back off instead.
            (RecoveryKind::Escape, None) => {
                return self.start_recovery(now_secs, pose, scan, true, None);
            }
            _ => None,
        };
        self.recovery = Some(Recovery {
            kind,
            start_pose: *pose,
            started_secs: now_secs,
            direction,
            escape,
        });
        FollowStatus::Recovering(kind)
    }

    /// One control step at `now_secs` from the estimated `pose`, the body `velocity`, the
    /// robot's latest scan (in its own frame; `None` skips the safety check) and its body and
    /// limits as they are now (`model`: a script may change the top speed), with no motion
    /// guard ([`Self::step_guarded`] has one).
    pub fn step(
        &mut self,
        now_secs: f64,
        pose: &Pose2,
        velocity: BodyVelocity,
        scan: Option<&LaserScan>,
        model: &RobotModel,
    ) -> FollowOutput {
        self.step_guarded(now_secs, pose, velocity, scan, None, model)
    }

    /// True when the last escape found no safe motion at all (cleared once the robot moves on
    /// along a path).
    pub fn wedged(&self) -> bool {
        self.wedged
    }

    /// [`Self::step`] with every command passed through the motion guard against `obstacles`
    /// (the robot's surroundings in its own frame): what the guard refuses is slowed or stopped,
    /// a refused turn in place tries the long way round and then a recovery, and a refused
    /// recovery step gives way to the next one at once.
    pub fn step_guarded(
        &mut self,
        now_secs: f64,
        pose: &Pose2,
        velocity: BodyVelocity,
        scan: Option<&LaserScan>,
        obstacles: Option<&Obstacles>,
        model: &RobotModel,
    ) -> FollowOutput {
        let stop = VelocityCommand::default();
        if self.path.is_empty() {
            return self.output(stop, FollowStatus::Idle);
        }
        if let Some(status) = self.latched {
            return self.output(stop, status);
        }
        let cfg = self.config;
        let guard = MotionGuard::new(cfg.guard);
        let guarded = obstacles.map(|o| (o, model, velocity));
        // The guard's verdict on a command: the command to give and whether it was refused
        // outright (a motion asked for, a stop given).
        let check = |command: VelocityCommand| -> (VelocityCommand, bool) {
            match obstacles {
                Some(o) => {
                    let (safe, changed) = guard.filter(o, model, velocity, command);
                    let refused = changed && safe.v_mps == 0.0 && safe.omega_rps == 0.0;
                    (safe, refused)
                }
                None => (command, false),
            }
        };
        let position = pose.translation();
        self.update_projection(position);
        let end = self.path[self.path.len() - 1];
        let to_end_m = (end - position).length();
        // Near the end point, and near the end along the path too (a path that returns
        // close to where it started is not done at its start).
        let remaining_m = (self.length_m() - self.progress_m).max(0.0);
        if to_end_m <= cfg.goal_tolerance_m
            && remaining_m <= cfg.lookahead_max_m + cfg.goal_tolerance_m
        {
            self.latched = Some(FollowStatus::Reached);
            return self.output(stop, FollowStatus::Reached);
        }
        let last_progress = *self.last_progress_secs.get_or_insert(now_secs);
        if self.progress_m > self.best_progress_m + cfg.progress_min_m {
            self.best_progress_m = self.progress_m;
            self.last_progress_secs = Some(now_secs);
            self.wedged = false;
        }

        // A running recovery step.
        if let Some(rec) = self.recovery {
            let elapsed = now_secs - rec.started_secs;
            let moved_m = (position - rec.start_pose.translation()).length();
            let turned_rad = wrap_angle(pose.theta - rec.start_pose.theta).abs();
            let done = match rec.kind {
                RecoveryKind::RotateInPlace => turned_rad >= cfg.recovery_rotate_rad,
                RecoveryKind::BackOff | RecoveryKind::CreepForward => moved_m >= cfg.backoff_m,
                RecoveryKind::Escape => {
                    let duration = rec
                        .escape
                        .map_or(cfg.guard.escape_secs, |m| m.duration_secs());
                    elapsed >= duration as f64
                }
            };
            // A step that has not moved the robot at all after a while is blocked too: go on
            // to the next one at once.
            let stalled = elapsed > cfg.turn_stall_secs && moved_m < 0.02 && turned_rad < 0.05;
            if stalled {
                self.recovery = None;
                let status = self.start_recovery(now_secs, pose, scan, true, guarded);
                return self.output(stop, status);
            }
            if !done && elapsed < cfg.recovery_timeout_secs {
                let command = match rec.kind {
                    RecoveryKind::RotateInPlace => VelocityCommand {
                        v_mps: 0.0,
                        omega_rps: rec.direction * model.max_turn_rate_rps * 0.5,
                    },
                    RecoveryKind::BackOff => VelocityCommand {
                        v_mps: -cfg.backoff_speed_mps.min(model.max_reverse_mps),
                        omega_rps: 0.0,
                    },
                    RecoveryKind::CreepForward => VelocityCommand {
                        v_mps: if scan.is_none_or(|s| self.clearance_ahead_m(s, model) > 0.05) {
                            cfg.backoff_speed_mps
                        } else {
                            0.0
                        },
                        omega_rps: 0.0,
                    },
                    RecoveryKind::Escape => rec
                        .escape
                        .map(|m| m.command_at(elapsed as Real))
                        .unwrap_or_default(),
                };
                let (command, refused) = check(command);
                if refused {
                    // The guard stops this step (it would touch something): the next one.
                    self.recovery = None;
                    let status = self.start_recovery(now_secs, pose, scan, true, guarded);
                    return self.output(stop, status);
                }
                return self.output(command, FollowStatus::Recovering(rec.kind));
            }
            self.recovery = None;
            self.blocked = None;
            self.last_progress_secs = Some(now_secs);
            self.best_progress_m = self.progress_m;
            self.turning_in_place = false;
        } else if now_secs - last_progress > cfg.progress_timeout_secs {
            let status = self.start_recovery(now_secs, pose, scan, false, guarded);
            return self.output(stop, status);
        }

        // Pure pursuit.
        let speed = velocity.v_mps.abs();
        let lookahead = (cfg.lookahead_min_m + cfg.lookahead_per_mps * speed)
            .clamp(cfg.lookahead_min_m, cfg.lookahead_max_m);
        let mut lookahead = lookahead;
        while lookahead > cfg.lookahead_floor_m
            && self.chord_deviation_m(position, self.progress_m, self.progress_m + lookahead)
                > cfg.max_corner_cut_m
        {
            lookahead = (lookahead * 0.8).max(cfg.lookahead_floor_m);
            if lookahead <= cfg.lookahead_floor_m {
                break;
            }
        }
        let remaining = (self.length_m() - self.progress_m).max(0.0);
        let target = if remaining <= lookahead {
            end
        } else {
            self.point_at(self.progress_m + lookahead)
        };
        let target_in_robot = pose.inverse().transform_point(target);
        let distance = target_in_robot.length().max(1e-6);
        let alpha = target_in_robot.y.atan2(target_in_robot.x);
        if self.turning_in_place {
            if alpha.abs() < cfg.turn_in_place_exit_rad {
                self.turning_in_place = false;
            }
        } else if alpha.abs() > cfg.turn_in_place_rad {
            self.turning_in_place = true;
        }
        // A turn in place that does not turn is blocked (a corner of the footprint touches
        // something, as in a doorway): turn the long way round; if that is blocked too, back
        // off instead of waiting for the progress timeout.
        if self.turning_in_place {
            let (since, theta) = *self.turn_check.get_or_insert((now_secs, pose.theta));
            if wrap_angle(pose.theta - theta).abs() > cfg.turn_progress_rad {
                self.turn_check = Some((now_secs, pose.theta));
            } else if now_secs - since > cfg.turn_stall_secs {
                self.turn_check = None;
                if let Some(status) = self.turn_blocked(now_secs, pose, scan, alpha, guarded) {
                    return self.output(stop, status);
                }
            }
        } else {
            self.turn_check = None;
            self.turn_the_long_way = None;
        }
        let max_w = model.max_turn_rate_rps;
        let turn_command = |direction: Option<Real>| match direction {
            Some(direction) => VelocityCommand {
                v_mps: 0.0,
                omega_rps: direction * max_w,
            },
            None => VelocityCommand {
                v_mps: 0.0,
                omega_rps: (cfg.heading_gain * alpha).clamp(-max_w, max_w),
            },
        };
        let mut command = if self.turning_in_place || self.turn_the_long_way.is_some() {
            let (command, refused) = check(turn_command(self.turn_the_long_way));
            if !refused {
                command
            } else {
                // The guard refuses this turn (a corner would touch): the other way round at
                // once, and a recovery when that is refused too.
                self.turn_check = None;
                match self.turn_blocked(now_secs, pose, scan, alpha, guarded) {
                    Some(status) => return self.output(stop, status),
                    None => {
                        let (command, refused) = check(turn_command(self.turn_the_long_way));
                        if refused {
                            self.turn_the_long_way = None;
                            self.turning_in_place = false;
                            let status = self.start_recovery(now_secs, pose, scan, true, guarded);
                            return self.output(stop, status);
                        }
                        command
                    }
                }
            }
        } else {
            let curvature = 2.0 * alpha.sin() / distance;
            let mut v = model.max_speed_mps;
            if curvature.abs() > 1e-6 {
                v = v
                    .min(max_w / curvature.abs())
                    .min((cfg.max_lateral_accel_mps2 / curvature.abs()).sqrt());
            }
            let to_go = remaining.max(to_end_m);
            v = v.min(model.max_speed_mps * (to_go / cfg.slowdown_m).min(1.0));
            v = v.min((2.0 * 0.8 * model.max_accel_mps2 * to_go).sqrt());
            v *= alpha.cos().max(0.3);
            v = v.max(cfg.min_speed_mps).min(model.max_speed_mps);
            VelocityCommand {
                v_mps: v,
                omega_rps: (v * curvature).clamp(-max_w, max_w),
            }
        };

        // Safety: stop or slow for something close ahead.
        let mut status = FollowStatus::Following;
        if let Some(scan) = scan
            && command.v_mps > 0.0
        {
            let clearance = self.clearance_ahead_m(scan, model);
            if clearance <= cfg.safety_stop_m {
                command.v_mps = 0.0;
                status = FollowStatus::Blocked;
            } else if clearance < cfg.safety_slow_m {
                let f = (clearance - cfg.safety_stop_m) / (cfg.safety_slow_m - cfg.safety_stop_m);
                command.v_mps *= f.clamp(0.0, 1.0).max(0.2);
            }
        }
        // Every motion passes the guard, a turn in place too: the safety stop above keeps the
        // arc's turn rate when it zeroes the speed, and that turn sweeps the footprint's
        // corners (it used to pass unchecked and turn corners into walls).
        if command.v_mps != 0.0 || command.omega_rps != 0.0 {
            let (safe, refused) = check(command);
            command = safe;
            if refused {
                status = FollowStatus::Blocked;
            }
        }
        let progress_m = self.progress_m;
        if self.blocked.is_some_and(|b| {
            progress_m > b.progress_m + cfg.progress_min_m
                || now_secs - b.last_secs > cfg.blocked_timeout_secs
        }) {
            self.blocked = None;
        }
        if status == FollowStatus::Blocked {
            let spell = self.blocked.get_or_insert(BlockedSpell {
                since_secs: now_secs,
                progress_m,
                last_secs: now_secs,
            });
            spell.last_secs = now_secs;
            if now_secs - spell.since_secs > cfg.blocked_timeout_secs {
                self.blocked = None;
                if to_end_m <= cfg.blocked_reached_m
                    && remaining_m <= cfg.lookahead_max_m + cfg.blocked_reached_m
                {
                    self.latched = Some(FollowStatus::Reached);
                    return self.output(stop, FollowStatus::Reached);
                }
                let status = self.start_recovery(now_secs, pose, scan, false, guarded);
                return self.output(stop, status);
            }
        }
        self.output(command, status)
    }

    /// A turn in place did not turn or was refused: turn the long way round (`None`: go on),
    /// or, when that was what failed, start a recovery (its status).
    fn turn_blocked(
        &mut self,
        now_secs: f64,
        pose: &Pose2,
        scan: Option<&LaserScan>,
        alpha: Real,
        guarded: Option<(&Obstacles, &RobotModel, BodyVelocity)>,
    ) -> Option<FollowStatus> {
        if self.turn_the_long_way.is_none() {
            self.turn_the_long_way = Some(if alpha >= 0.0 { -1.0 } else { 1.0 });
            None
        } else {
            self.turn_the_long_way = None;
            self.turning_in_place = false;
            Some(self.start_recovery(now_secs, pose, scan, true, guarded))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{integrate_pose, limit_velocity};

    /// Drives the follower in closed loop; returns the final status, pose and the largest
    /// distance from the path seen.
    fn simulate(path: &[Vec2], start: Pose2, secs: f64) -> (FollowStatus, Pose2, Real) {
        let model = RobotModel::default();
        let mut follower = PathFollower::new(FollowConfig::default());
        follower.set_path(path);
        let dt = 0.025;
        let mut pose = start;
        let mut velocity = BodyVelocity::default();
        let mut worst: Real = 0.0;
        let steps = (secs / dt as f64) as usize;
        for k in 0..steps {
            let out = follower.step(k as f64 * dt as f64, &pose, velocity, None, &model);
            assert!(
                out.command.v_mps <= model.max_speed_mps + 1e-6,
                "speed limit: {out:?}"
            );
            assert!(
                out.command.v_mps >= -model.max_reverse_mps - 1e-6,
                "reverse limit: {out:?}"
            );
            assert!(
                out.command.omega_rps.abs() <= model.max_turn_rate_rps + 1e-6,
                "turn limit: {out:?}"
            );
            if out.status == FollowStatus::Reached {
                return (out.status, pose, worst);
            }
            assert!(
                !matches!(
                    out.status,
                    FollowStatus::NeedsReplan | FollowStatus::Recovering(_)
                ),
                "step {k}: {out:?}"
            );
            velocity = limit_velocity(&model, velocity, out.command, dt);
            pose = integrate_pose(&pose, velocity.v_mps, velocity.omega_rps, dt);
            let off = path
                .windows(2)
                .map(|w| distance_to_segment(pose.translation(), w[0], w[1]))
                .fold(Real::INFINITY, Real::min);
            worst = worst.max(off);
        }
        (
            follower.step(secs, &pose, velocity, None, &model).status,
            pose,
            worst,
        )
    }

    fn distance_to_segment(p: Vec2, a: Vec2, b: Vec2) -> Real {
        let ab = b - a;
        let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
        (a + ab * t - p).length()
    }

    fn sampled(f: impl Fn(Real) -> Vec2, n: usize) -> Vec<Vec2> {
        (0..=n).map(|k| f(k as Real / n as Real)).collect()
    }

    #[test]
    fn follows_an_s_curve_to_its_end() {
        let path = sampled(
            |t| Vec2::new(10.0 * t, 1.5 * (t * core::f32::consts::TAU).sin()),
            100,
        );
        let heading = (path[1] - path[0]).y.atan2((path[1] - path[0]).x);
        let (status, pose, worst) = simulate(&path, Pose2::new(0.0, 0.0, heading), 40.0);
        assert_eq!(status, FollowStatus::Reached, "ended at {pose:?}");
        assert!(worst < 0.35, "stays near the path: {worst}");
    }

    #[test]
    fn follows_a_circle_arc_and_a_right_angle_corner() {
        let arc = sampled(
            |t| Vec2::new(2.0 * (t * 3.0).sin(), 2.0 - 2.0 * (t * 3.0).cos()),
            60,
        );
        let (status, pose, worst) = simulate(&arc, Pose2::new(0.0, 0.0, 0.0), 30.0);
        assert_eq!(status, FollowStatus::Reached, "arc ended at {pose:?}");
        assert!(worst < 0.3, "arc: {worst}");
        let corner = vec![Vec2::ZERO, Vec2::new(4.0, 0.0), Vec2::new(4.0, 4.0)];
        let (status, pose, worst) = simulate(&corner, Pose2::new(0.0, 0.0, 0.0), 30.0);
        assert_eq!(status, FollowStatus::Reached, "corner ended at {pose:?}");
        assert!(worst < 0.2, "corner cut stays small: {worst}");
    }

    #[test]
    fn a_loop_is_not_done_at_its_start() {
        let path = sampled(
            |t| Vec2::new(2.0 * (t * 6.0).sin(), 2.0 - 2.0 * (t * 6.0).cos()),
            80,
        );
        let mut follower = PathFollower::new(FollowConfig::default());
        follower.set_path(&path);
        let out = follower.step(
            0.0,
            &Pose2::new(0.0, 0.0, 0.0),
            BodyVelocity::default(),
            None,
            &RobotModel::default(),
        );
        assert_eq!(out.status, FollowStatus::Following, "{out:?}");
        let (status, pose, worst) = simulate(&path, Pose2::new(0.0, 0.0, 0.0), 30.0);
        assert_eq!(status, FollowStatus::Reached, "{pose:?}");
        assert!(worst < 0.3, "{worst}");
    }

    #[test]
    fn turns_in_place_for_a_path_behind() {
        let path = vec![Vec2::ZERO, Vec2::new(-3.0, 0.0)];
        let mut follower = PathFollower::new(FollowConfig::default());
        follower.set_path(&path);
        let out = follower.step(
            0.0,
            &Pose2::new(0.0, 0.0, 0.0),
            BodyVelocity::default(),
            None,
            &RobotModel::default(),
        );
        assert_eq!(out.command.v_mps, 0.0, "turns in place first: {out:?}");
        assert!(out.command.omega_rps.abs() > 1.0);
        let (status, pose, _) = simulate(&path, Pose2::new(0.0, 0.0, 0.0), 20.0);
        assert_eq!(status, FollowStatus::Reached, "{pose:?}");
    }

    #[test]
    fn a_new_obstacle_on_the_path_blocks_it() {
        use rove_engine::grid::GridGeometry;
        let mut grid =
            OccupancyGrid::filled(GridGeometry::new(Vec2::ZERO, 0.1, 60, 20), Occupancy::Free);
        let mut follower = PathFollower::new(FollowConfig::default());
        let path = sampled(|t| Vec2::new(0.5 + 5.0 * t, 1.0), 50);
        follower.set_path(&path);
        assert!(!follower.remaining_path_blocked(&grid, 0.3));
        grid.set(40, 12, Occupancy::Occupied); // 0.25 m beside the path at x = 4.05 m
        assert!(
            follower.remaining_path_blocked(&grid, 0.3),
            "within the clearance"
        );
        assert!(
            !follower.remaining_path_blocked(&grid, 0.1),
            "outside a smaller clearance"
        );
    }

    fn scan_with_wall_ahead(range_m: Real) -> LaserScan {
        let n = 271;
        let angle_min = -135f32.to_radians();
        let inc = 270f32.to_radians() / (n - 1) as Real;
        let ranges = (0..n)
            .map(|i| {
                let a = angle_min + inc * i as Real;
                if a.abs() < 0.3 {
                    range_m / a.cos()
                } else {
                    Real::INFINITY
                }
            })
            .collect();
        LaserScan {
            angle_min_rad: angle_min,
            angle_increment_rad: inc,
            range_min_m: 0.1,
            range_max_m: 30.0,
            ranges_m: ranges,
            stamp_secs: 0.0,
            stamp_tick: None,
        }
    }

    #[test]
    fn blocked_next_to_the_end_the_path_is_done() {
        // The path ends 0.5 m ahead, beside a wall the safety stop keeps the robot from: after
        // the blocked timeout the path is done (the LiDAR sees from here what it would from the
        // end), not a recovery.
        let model = RobotModel::default();
        let config = FollowConfig::default();
        let mut follower = PathFollower::new(config);
        follower.set_path(&[Vec2::ZERO, Vec2::new(0.5, 0.0)]);
        let scan = scan_with_wall_ahead(0.6);
        let pose = Pose2::IDENTITY;
        let mut statuses = Vec::new();
        for k in 0..((config.blocked_timeout_secs + 0.5) / 0.025) as usize {
            let out = follower.step(
                k as f64 * 0.025,
                &pose,
                BodyVelocity::default(),
                Some(&scan),
                &model,
            );
            statuses.push(out.status);
        }
        assert_eq!(statuses[0], FollowStatus::Blocked);
        assert_eq!(
            statuses.last(),
            Some(&FollowStatus::Reached),
            "{statuses:?}"
        );
        assert!(
            !statuses
                .iter()
                .any(|s| matches!(s, FollowStatus::Recovering(_)))
        );
    }

    #[test]
    fn blocked_every_other_tick_is_one_spell() {
        // Something ahead is seen, then not, then seen again, tick by tick, and the robot never
        // gets anywhere: the blocked timeout still runs out (it used to restart at every
        // unblocked tick, and a robot nosing at a wall stayed there until the slower progress
        // timeout).
        let model = RobotModel::default();
        let config = FollowConfig::default();
        let mut follower = PathFollower::new(config);
        follower.set_path(&[Vec2::ZERO, Vec2::new(5.0, 0.0)]);
        let (near, clear) = (scan_with_wall_ahead(0.6), scan_with_wall_ahead(30.0));
        let pose = Pose2::IDENTITY;
        let mut recovering_at = None;
        for k in 0..(config.progress_timeout_secs / 0.025) as usize {
            let scan = if k % 2 == 0 { &near } else { &clear };
            let now = k as f64 * 0.025;
            let out = follower.step(now, &pose, BodyVelocity::default(), Some(scan), &model);
            if matches!(out.status, FollowStatus::Recovering(_)) {
                recovering_at = Some(now);
                break;
            }
        }
        let at = recovering_at.expect("a recovery before the progress timeout");
        assert!(
            at <= config.blocked_timeout_secs + 0.1,
            "recovery at {at} s"
        );
    }

    #[test]
    fn stops_for_an_obstacle_then_recovers_then_asks_for_a_replan() {
        let model = RobotModel::default();
        let mut follower = PathFollower::new(FollowConfig::default());
        follower.set_path(&[Vec2::ZERO, Vec2::new(5.0, 0.0)]);
        let scan = scan_with_wall_ahead(0.6);
        let pose = Pose2::new(0.0, 0.0, 0.0);
        let out = follower.step(0.0, &pose, BodyVelocity::default(), Some(&scan), &model);
        assert_eq!(out.status, FollowStatus::Blocked, "{out:?}");
        assert_eq!(out.command.v_mps, 0.0);
        let far = scan_with_wall_ahead(0.9);
        let slow = PathFollower::new(FollowConfig::default()).clearance_ahead_m(&far, &model);
        assert!(
            (slow - (0.9 - model.length_m / 2.0)).abs() < 1e-3,
            "clearance from the front: {slow}"
        );
        // The robot never moves: every recovery step stalls at once and it escalates through
        // them all (rotate to the open side, back off, rotate the other way, creep forward) to a
        // replan.
        let mut seen = Vec::new();
        let mut t = 0.0;
        while t < 60.0 {
            let out = follower.step(t, &pose, BodyVelocity::default(), Some(&scan), &model);
            if seen.last() != Some(&out.status) {
                seen.push(out.status);
            }
            if out.status == FollowStatus::NeedsReplan {
                break;
            }
            t += 0.025;
        }
        assert_eq!(
            seen,
            vec![
                FollowStatus::Blocked,
                FollowStatus::Recovering(RecoveryKind::RotateInPlace),
                FollowStatus::Recovering(RecoveryKind::BackOff),
                FollowStatus::Recovering(RecoveryKind::RotateInPlace),
                FollowStatus::Recovering(RecoveryKind::CreepForward),
                FollowStatus::NeedsReplan
            ]
        );
        // A new path from the same place continues the escalation instead of starting over
        // with the rotation that already failed.
        follower.set_path(&[Vec2::ZERO, Vec2::new(5.0, 0.0)]);
        let mut first_recovery = None;
        let mut t = 60.0;
        while t < 120.0 && first_recovery.is_none() {
            let out = follower.step(t, &pose, BodyVelocity::default(), Some(&scan), &model);
            if let FollowStatus::Recovering(kind) = out.status {
                first_recovery = Some(kind);
            }
            t += 0.025;
        }
        assert_eq!(first_recovery, Some(RecoveryKind::BackOff));
    }

    /// A scan all round (0.25 degree beams, 30 m) of `world` points seen from `pose`: each
    /// beam returns the nearest point in its bin.
    fn scan_of(world: &[Vec2], pose: &Pose2) -> LaserScan {
        let n = 1440;
        let inc = core::f32::consts::TAU / n as Real;
        let angle_min = -core::f32::consts::PI;
        let mut ranges = vec![Real::INFINITY; n];
        let inverse = pose.inverse();
        for p in world {
            let q = inverse.transform_point(*p);
            let k = (((q.y.atan2(q.x) - angle_min) / inc).round() as usize) % n;
            ranges[k] = ranges[k].min(q.length());
        }
        LaserScan {
            angle_min_rad: angle_min,
            angle_increment_rad: inc,
            range_min_m: 0.05,
            range_max_m: 30.0,
            ranges_m: ranges,
            stamp_secs: 0.0,
            stamp_tick: None,
        }
    }

    fn wall_points(from: Vec2, to: Vec2) -> Vec<Vec2> {
        let n = ((to - from).length() / 0.02).ceil() as usize;
        (0..=n)
            .map(|k| from + (to - from) * (k as Real / n as Real))
            .collect()
    }

    /// Drives the guarded follower along `path` in closed loop among fixed `world` points (a
    /// perfect estimate; the scan and the guard's obstacles are made from the points each
    /// tick); returns the final pose and the smallest clearance of the footprint to the points.
    fn drive_guarded(world: &[Vec2], path: &[Vec2], start: Pose2, secs: f64) -> (Pose2, Real) {
        use super::super::guard::clearance_at;
        let model = RobotModel::default();
        let mut follower = PathFollower::new(FollowConfig::default());
        follower.set_path(path);
        let dt = follower.config.guard.control_period_secs;
        let (mut pose, mut velocity) = (start, BodyVelocity::default());
        let mut closest = Real::INFINITY;
        let mut obstacles = Obstacles::default();
        for k in 0..(secs / dt as f64) as usize {
            let scan = scan_of(world, &pose);
            obstacles.begin(&model, &follower.config.guard);
            obstacles.add_scan(&scan, follower.config.guard.touching_m());
            let now = k as f64 * dt as f64;
            let out =
                follower.step_guarded(now, &pose, velocity, Some(&scan), Some(&obstacles), &model);
            velocity = limit_velocity(&model, velocity, out.command, dt);
            pose = integrate_pose(&pose, velocity.v_mps, velocity.omega_rps, dt);
            closest = closest.min(clearance_at(&pose, model.half_extents_m(), world));
        }
        (pose, closest)
    }

    #[test]
    fn blocked_ahead_on_a_curve_does_not_turn_a_corner_into_the_wall_beside() {
        // Something 0.2 m ahead of the front (inside the safety stop) and a wall 0.1 m to the
        // right, with the path bending right: the safety stop zeroes the speed of the arc but
        // kept its turn rate, and that turn in place passed the guard unchecked and swung the
        // front-right corner into the wall (the office, 4 robots, seed 2: 11 wall contacts).
        let model = RobotModel::default();
        let half = model.half_extents_m();
        let mut world = wall_points(Vec2::new(half.x + 0.2, -2.0), Vec2::new(half.x + 0.2, 2.0));
        world.extend(wall_points(
            Vec2::new(-3.0, -half.y - 0.1),
            Vec2::new(half.x + 0.2, -half.y - 0.1),
        ));
        let path = [Vec2::ZERO, Vec2::new(1.0, -0.6)];
        let (pose, closest) = drive_guarded(&world, &path, Pose2::IDENTITY, 6.0);
        let floor = GuardConfig::default().hard_floor_m;
        assert!(
            closest >= floor - 1e-3,
            "came within {closest} m of a wall, ended at {pose:?}"
        );
    }

    #[test]
    fn a_robot_turned_into_a_pocket_gets_out_along_its_path_without_touching() {
        // The office's north-west corner (guard::pocket_points): facing the wall, no room to
        // turn, the way out to the right. Replanned whenever the follower asks, as the
        // explorer does; before the manoeuvre the robot cycled through its recovery steps
        // there for 100 s (office, loop closure, seed 1), and here (the manoeuvre switched
        // off) it was still in the pocket after 90 s and 35 replans.
        use super::super::guard::{clearance_at, pocket_points};
        let world = pocket_points();
        let model = RobotModel::default();
        let mut follower = PathFollower::new(FollowConfig::default());
        let path = |from: Vec2| [from, Vec2::new(0.2, -1.5), Vec2::new(0.2, -4.0)];
        follower.set_path(&path(Vec2::ZERO));
        let dt = follower.config.guard.control_period_secs;
        let (mut pose, mut velocity) = (Pose2::IDENTITY, BodyVelocity::default());
        let mut closest = Real::INFINITY;
        let mut obstacles = Obstacles::default();
        let mut replans = 0;
        for k in 0..(90.0 / dt as f64) as usize {
            let scan = scan_of(&world, &pose);
            obstacles.begin(&model, &follower.config.guard);
            obstacles.add_scan(&scan, follower.config.guard.touching_m());
            let now = k as f64 * dt as f64;
            let out =
                follower.step_guarded(now, &pose, velocity, Some(&scan), Some(&obstacles), &model);
            match out.status {
                FollowStatus::NeedsReplan => {
                    replans += 1;
                    follower.set_path(&path(pose.translation()));
                }
                FollowStatus::Reached => break,
                _ => {}
            }
            velocity = limit_velocity(&model, velocity, out.command, dt);
            pose = integrate_pose(&pose, velocity.v_mps, velocity.omega_rps, dt);
            closest = closest.min(clearance_at(&pose, model.half_extents_m(), &world));
        }
        let floor = GuardConfig::default().hard_floor_m;
        assert!(closest >= floor - 1e-3, "came within {closest} m");
        assert!(
            pose.y < -1.0,
            "still in the pocket at {pose:?} after {replans} replans"
        );
    }

    #[test]
    fn a_blocked_turn_in_place_turns_the_long_way_round() {
        let model = RobotModel::default();
        let mut follower = PathFollower::new(FollowConfig::default());
        // The path leads behind the robot's right: the short way is clockwise.
        follower.set_path(&[Vec2::ZERO, Vec2::new(-0.5, -3.0)]);
        let pose = Pose2::new(0.0, 0.0, 0.0);
        let first = follower.step(0.0, &pose, BodyVelocity::default(), None, &model);
        assert!(
            first.command.omega_rps < 0.0,
            "turns clockwise first: {first:?}"
        );
        // The robot cannot turn (a doorway): after the stall time it turns counter-clockwise.
        let mut t = 0.0;
        let mut last = first;
        while t < 2.0 * FollowConfig::default().turn_stall_secs {
            t += 0.025;
            last = follower.step(t, &pose, BodyVelocity::default(), None, &model);
        }
        assert!(
            last.command.omega_rps > 0.0 && last.command.v_mps == 0.0,
            "turns the long way: {last:?}"
        );
    }
}
