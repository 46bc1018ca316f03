//! The motion guard: no command a robot's explorer gives may bring its footprint into what it
//! knows is there.
//!
//! [`Obstacles`] are points in the robot's own frame: the returns of its latest scan, the
//! occupied cells of its own SLAM map around it (the memory of what the 270-degree LiDAR saw
//! behind it before it turned), what the LiDAR saw that is now in its blind sector, placed by
//! odometry ([`ScanMemory`]), and the footprints of its teammates at their estimated poses.
//! [`MotionGuard::check`] rolls the robot's own motion model ([`limit_velocity`] and
//! [`integrate_pose`], the same as the simulation's) forward: the command for one tick, then
//! braking to a stop, and measures the smallest distance from the footprint rectangle to any
//! point on the way. A command is safe when that distance never falls below the margin (or below
//! what it is now, for a robot already closer than the margin, which may then only move away).
//! So the robot can always stop in what it has seen to be free: turning in place sweeps the
//! rectangle's corners, backing up is checked against the memory behind it.
//! [`MotionGuard::filter`] returns the nominal command when safe, else the same curvature slower,
//! else a stop; [`MotionGuard::escape`] picks the short motion that gains the most clearance
//! when the robot is wedged.

use crate::kinematics::{integrate_pose, limit_velocity};
use rove_engine::components::{BodyVelocity, VelocityCommand};
use rove_engine::grid::{Occupancy, OccupancyGrid};
use rove_engine::math::{Pose2, Real, Vec2};
use rove_engine::scan::LaserScan;
use rove_engine::scene::RobotModel;

/// Settings of the motion guard.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GuardConfig {
    /// Distance the footprint keeps from every known obstacle point, metres. Default 0.08
    /// (map cells are 0.05 m and the estimate is a few centimetres off).
    pub margin_m: Real,
    /// Inside the margin a motion may bring the footprint up to 2 cm nearer to something, but
    /// never nearer than this, metres. Default 0.03.
    pub hard_floor_m: Real,
    /// The control period the guard rolls the motion model with, seconds: the simulation's
    /// tick (set from the scene when the explorer is made). Default 0.025.
    pub control_period_secs: Real,
    /// Poses along a rolled-out motion are checked at least this often, metres of travel of
    /// the footprint's farthest corner. Default 0.03.
    pub check_step_m: Real,
    /// Speeds tried, as fractions of the nominal command, when it is not safe. Default
    /// `[0.5, 0.25]`.
    pub slower: [Real; 2],
    /// How long an escape motion is rolled out when choosing it, seconds. Default 1.0.
    pub escape_secs: Real,
    /// Forward or reverse speed of escape motions, m/s. Default 0.25.
    pub escape_speed_mps: Real,
    /// The LiDAR's range noise (standard deviation), metres (set from the robot's LiDAR when
    /// the explorer is made; default 0.01, the default LiDAR's): a return within twice this
    /// of the footprint is taken as touching it ([`GuardConfig::touching_m`]).
    pub range_noise_m: Real,
}

impl GuardConfig {
    /// A scan return within this of the footprint is taken as touching it: twice the range
    /// noise, metres ([`Obstacles::add_scan`]).
    pub fn touching_m(&self) -> Real {
        2.0 * self.range_noise_m
    }
}

impl Default for GuardConfig {
    fn default() -> Self {
        Self {
            margin_m: 0.08,
            hard_floor_m: 0.03,
            control_period_secs: 0.025,
            check_step_m: 0.03,
            slower: [0.5, 0.25],
            escape_secs: 1.0,
            escape_speed_mps: 0.25,
            range_noise_m: 0.01,
        }
    }
}

/// Obstacle points around one robot, in its own frame (x ahead, y to the left), metres.
#[derive(Clone, Debug, Default)]
pub struct Obstacles {
    points: Vec<Vec2>,
    /// Half extents of the robot's footprint, set by [`Obstacles::begin`]: points inside it are
    /// not obstacles (the robot is there).
    half_extents_m: Vec2,
    /// Points farther than this from the robot's centre are not kept, metres.
    within_m: Real,
    /// True when a teammate's estimated position is behind the robot within
    /// [`Obstacles::TEAMMATE_BEHIND_M`] ([`Obstacles::add_teammate`]): it may not back up.
    teammate_behind: bool,
    /// True when a teammate's estimated centre is within [`Obstacles::TEAMMATE_NEAR_M`]: the
    /// robot is not in a pocket (a teammate moves), so it plans no manoeuvre.
    teammate_near: bool,
}

/// Points every 2 cm (robot frame) along the line between the returns at the two edges of
/// `scan`'s field of view (the last hit within 5 degrees of each edge), when both are within
/// `within_m`, behind the robot and not `excluded` (near a teammate): what closes the blind
/// sector behind a robot that has not seen it ([`ScanMemory::remember`]'s first scan).
fn blind_chord(scan: &LaserScan, within_m: Real, excluded: impl Fn(Vec2) -> bool) -> Vec<Vec2> {
    let n = scan.ranges_m.len();
    if n < 2 || scan.angle_increment_rad <= 0.0 {
        return Vec::new();
    }
    let edge_beams = (Real::to_radians(5.0) / scan.angle_increment_rad).ceil() as usize;
    let point = |i: usize| {
        let (s, c) = scan.beam_angle_rad(i).sin_cos();
        Vec2::new(c, s) * scan.ranges_m[i]
    };
    let usable =
        |i: &usize| scan.is_hit(*i) && scan.ranges_m[*i] <= within_m && !excluded(point(*i));
    let (Some(first), Some(last)) = (
        (0..edge_beams.min(n)).find(usable),
        (n.saturating_sub(edge_beams)..n).rev().find(usable),
    ) else {
        return Vec::new();
    };
    let (a, b) = (point(first), point(last));
    if a.x >= 0.0 || b.x >= 0.0 {
        return Vec::new();
    }
    let steps = ((b - a).length() / 0.02).ceil().max(1.0) as usize;
    (0..=steps)
        .map(|k| a + (b - a) * (k as Real / steps as Real))
        .collect()
}

/// The cells of `grid` within `radius_m` of `centre` in x and y: the first and last column and
/// row, clamped to the grid (empty when `x0 > x1` or `y0 > y1`).
fn cell_window(grid: &OccupancyGrid, centre: Vec2, radius_m: Real) -> (i64, i64, i64, i64) {
    let g = &grid.geometry;
    let lo = g.world_to_grid(centre - Vec2::splat(radius_m)).floor();
    let hi = g.world_to_grid(centre + Vec2::splat(radius_m)).ceil();
    (
        lo.x.max(0.0) as i64,
        lo.y.max(0.0) as i64,
        (hi.x as i64).min(g.width as i64 - 1),
        (hi.y as i64).min(g.height as i64 - 1),
    )
}

impl Obstacles {
    /// A teammate whose estimated centre is behind the robot's rear edge, at most this far
    /// back and this far to either side of the footprint, metres, keeps the robot from backing
    /// up. The blind sector cannot see it, and where it is comes only from the two robots' SLAM
    /// estimates, which disagreed by 1.3 m when a robot backed into a teammate that had driven
    /// up behind it unseen (explore_bench_room_with_corner, 2 robots, seed 4). A teammate
    /// beside the robot does not count (a team starts side by side).
    pub const TEAMMATE_BEHIND_M: Real = 1.5;

    /// A teammate estimated this near (centres), metres, keeps the robot from planning a
    /// manoeuvre ([`MotionGuard::manoeuvre`]): two robots side by side each planned one around
    /// the other, and both ended boxed in, one with no goal left (two rooms, 2 robots,
    /// `nearest`: 56% instead of 99.9%).
    pub const TEAMMATE_NEAR_M: Real = 2.5;

    /// Starts a new set for a robot of `model` that moves at most `model.max_speed_mps`: keeps
    /// the points within reach of one braked step (`guard`'s margin included).
    pub fn begin(&mut self, model: &RobotModel, guard: &GuardConfig) {
        self.points.clear();
        self.teammate_behind = false;
        self.teammate_near = false;
        self.half_extents_m = model.half_extents_m();
        let v = model.max_speed_mps.max(model.max_reverse_mps);
        let stop_m = v * v / (2.0 * model.max_accel_mps2.max(1e-3))
            + v * guard.control_period_secs
            + guard.escape_speed_mps * guard.escape_secs;
        self.within_m = model.circumscribed_radius_m() + stop_m + guard.margin_m + 0.1;
    }

    /// Points farther than this from the robot's centre are not kept, metres.
    pub fn within_m(&self) -> Real {
        self.within_m
    }

    /// The points, robot frame.
    pub fn points(&self) -> &[Vec2] {
        &self.points
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    fn push(&mut self, p: Vec2) {
        if p.length_squared() > self.within_m * self.within_m {
            return;
        }
        // Only points inside the footprint are dropped (a return from within the body is range
        // noise of a wall the robot already touches). A band around it used to be dropped too
        // (1 cm): then a robot that had come within 1 cm of a wall saw only the returns that
        // noise had put farther out, took the wall for 3 cm away and kept pushing into it.
        let h = self.half_extents_m;
        if p.x.abs() < h.x && p.y.abs() < h.y {
            return;
        }
        self.points.push(p);
    }

    /// `p` (robot frame) moved `by_m` nearer to the robot's centre, but kept 1 mm outside the
    /// footprint (or moved out to it): a remembered wall that may be nearer than the
    /// footprint's edge is taken to be at the edge, so the guard allows only motions that do
    /// not close on it.
    fn pulled_nearer(&self, p: Vec2, by_m: Real) -> Vec2 {
        let len = p.length();
        if len <= by_m {
            return p;
        }
        let moved = p * ((len - by_m) / len);
        let h = self.half_extents_m + Vec2::splat(1e-3);
        let outside = (moved.x.abs() / h.x).max(moved.y.abs() / h.y);
        if outside >= 1.0 {
            moved
        } else {
            self.on_edge(p)
        }
    }

    /// The point where the ray from the robot's centre through `p` leaves the footprint grown
    /// by 1 mm.
    fn on_edge(&self, p: Vec2) -> Vec2 {
        let h = self.half_extents_m + Vec2::splat(1e-3);
        p / (p.x.abs() / h.x).max(p.y.abs() / h.y)
    }

    /// Adds the returns of `scan` (in the robot's frame). A return that reads within
    /// `touching_m` of the footprint is taken as touching it (moved onto its edge, 1 mm out,
    /// along its ray): that close, range noise can read a wall nearer or farther from tick to
    /// tick, and a guard that took each reading as it came let a robot inside the margin
    /// closer whenever the wall read far, tick after tick, until a turning corner was in the
    /// wall. On the edge the wall stays where no motion may close on it, whatever the noise.
    pub fn add_scan(&mut self, scan: &LaserScan, touching_m: Real) {
        let h = self.half_extents_m;
        for (i, r) in scan.ranges_m.iter().enumerate() {
            if !scan.is_hit(i) || *r > self.within_m {
                continue;
            }
            let (s, c) = scan.beam_angle_rad(i).sin_cos();
            let p = Vec2::new(c * r, s * r);
            let outside = p.x.abs() >= h.x || p.y.abs() >= h.y;
            if outside && distance_from_centred_rectangle(h, p) < touching_m {
                self.push(self.on_edge(p));
            } else {
                self.push(p);
            }
        }
    }

    /// Adds the occupied cells of `grid` (world frame) around `pose` (the robot's estimated
    /// pose in that frame) whose centres lie outside the LiDAR's field of view (bearings
    /// beyond `±fov_half_rad`; the scan itself covers the rest). Each cell counts as a solid
    /// square: it is represented by its point nearest to the robot (a wall's cells lie behind
    /// its face, so a centre is up to half a cell behind where the robot could touch), moved
    /// `extra_margin_m` nearer still (the memory is only as good as the estimate: its position
    /// error and its heading error times the distance), but not into the footprint.
    pub fn add_memory(
        &mut self,
        grid: &OccupancyGrid,
        pose: &Pose2,
        fov_half_rad: Real,
        extra_margin_m: Real,
    ) {
        let g = &grid.geometry;
        let centre = pose.translation();
        let inverse = pose.inverse();
        let (x0, y0, x1, y1) = cell_window(grid, centre, self.within_m);
        let half_cell = Vec2::splat(0.5 * g.cell_m);
        let h = self.half_extents_m;
        let within2 = self.within_m * self.within_m;
        for y in y0..=y1 {
            for x in x0..=x1 {
                if grid.cells[g.index(x as u32, y as u32)] != Occupancy::Occupied {
                    continue;
                }
                let cell_in_world = g.cell_center(x as u32, y as u32);
                let cell_in_robot = inverse.transform_point(cell_in_world);
                let inside = cell_in_robot.x.abs() < h.x && cell_in_robot.y.abs() < h.y;
                if inside || cell_in_robot.y.atan2(cell_in_robot.x).abs() <= fov_half_rad {
                    continue;
                }
                let nearest_in_world =
                    centre.clamp(cell_in_world - half_cell, cell_in_world + half_cell);
                let p =
                    self.pulled_nearer(inverse.transform_point(nearest_in_world), extra_margin_m);
                if p.length_squared() <= within2 {
                    self.points.push(p);
                }
            }
        }
    }

    /// True when the robot may not back up: a teammate is behind it
    /// ([`Obstacles::add_teammate`]).
    pub fn backing_up_barred(&self) -> bool {
        self.teammate_behind
    }

    /// Adds, by their centres, the occupied cells of `grid` (world frame) within `near_m` of
    /// the robot at `pose` that lie in view of `scan` but that no beam near their bearing
    /// sees: each of the three nearest beams passes more than `pass_m` beyond the cell. That
    /// is a wall the LiDAR sees edge-on (its centre on the wall's line in a doorway: no beam
    /// crosses a zero-thickness wall from there) whose end a turning corner can still hit,
    /// or a cell the map has not yet cleared; a cell a beam sees or that something nearer
    /// hides is the scan's to report.
    pub fn add_unseen_near(
        &mut self,
        grid: &OccupancyGrid,
        pose: &Pose2,
        scan: &LaserScan,
        near_m: Real,
        pass_m: Real,
    ) {
        let beams = scan.ranges_m.len();
        if beams == 0 || scan.angle_increment_rad <= 0.0 {
            return;
        }
        let g = &grid.geometry;
        let centre = pose.translation();
        let inverse = pose.inverse();
        let (x0, y0, x1, y1) = cell_window(grid, centre, near_m + g.cell_m);
        let h = self.half_extents_m;
        for y in y0..=y1 {
            for x in x0..=x1 {
                if grid.cells[g.index(x as u32, y as u32)] != Occupancy::Occupied {
                    continue;
                }
                let p = inverse.transform_point(g.cell_center(x as u32, y as u32));
                let d = p.length();
                if d > near_m || (p.x.abs() < h.x && p.y.abs() < h.y) {
                    continue;
                }
                let beam = (p.y.atan2(p.x) - scan.angle_min_rad) / scan.angle_increment_rad;
                let nearest = beam.round();
                if nearest < 0.0 || nearest > (beams - 1) as Real {
                    continue; // behind: the blind sector's memory has it
                }
                let i = nearest as usize;
                let seen = (i.saturating_sub(1)..=(i + 1).min(beams - 1))
                    .any(|k| scan.ranges_m[k] <= d + pass_m);
                if !seen {
                    self.points.push(p);
                }
            }
        }
    }

    /// Adds the centres of the occupied cells of `grid` (world frame) around `pose` (the
    /// robot's estimated pose in that frame).
    pub fn add_map(&mut self, grid: &OccupancyGrid, pose: &Pose2) {
        let g = &grid.geometry;
        let centre = pose.translation();
        let inverse = pose.inverse();
        let (x0, y0, x1, y1) = cell_window(grid, centre, self.within_m);
        for y in y0..=y1 {
            for x in x0..=x1 {
                if grid.cells[g.index(x as u32, y as u32)] == Occupancy::Occupied {
                    self.push(inverse.transform_point(g.cell_center(x as u32, y as u32)));
                }
            }
        }
    }

    /// Adds where a teammate may still be before it stops ([`TeammateFootprint`], world frame)
    /// seen from `pose`: the outline of its grown footprint at its heading and at every 0.1 rad
    /// through the angle it may still turn, a point every `spacing_m` along the edges.
    pub fn add_teammate(&mut self, pose: &Pose2, mate: &TeammateFootprint, spacing_m: Real) {
        let centre = pose.inverse().transform_point(mate.pose.translation());
        self.teammate_near |= centre.length() <= Self::TEAMMATE_NEAR_M;
        let h = self.half_extents_m;
        if centre.x < -h.x
            && centre.x >= -h.x - Self::TEAMMATE_BEHIND_M
            && centre.y.abs() <= h.y + Self::TEAMMATE_BEHIND_M
        {
            self.teammate_behind = true;
        }
        let steps = (mate.turn_rad.abs() / 0.1).ceil() as usize;
        for k in 0..=steps {
            let turned = if steps == 0 {
                0.0
            } else {
                mate.turn_rad * (k as Real / steps as Real)
            };
            let at = Pose2::new(mate.pose.x, mate.pose.y, mate.pose.theta + turned);
            self.add_rectangle(pose, &at, mate.half_extents_m, spacing_m);
        }
    }

    /// Adds the outline of another robot's footprint (`other` pose and half extents, world
    /// frame) seen from `pose`, a point every `spacing_m` along its edges.
    pub fn add_rectangle(&mut self, pose: &Pose2, other: &Pose2, half_m: Vec2, spacing_m: Real) {
        if (other.translation() - pose.translation()).length() > self.within_m + half_m.length() {
            return;
        }
        let to_robot = pose.inverse().compose(other);
        let corners = [
            Vec2::new(half_m.x, half_m.y),
            Vec2::new(-half_m.x, half_m.y),
            Vec2::new(-half_m.x, -half_m.y),
            Vec2::new(half_m.x, -half_m.y),
        ];
        for k in 0..4 {
            let (a, b) = (corners[k], corners[(k + 1) % 4]);
            let n = ((b - a).length() / spacing_m.max(0.01)).ceil().max(1.0) as usize;
            for j in 0..n {
                let p = a + (b - a) * (j as Real / n as Real);
                self.push(to_robot.transform_point(p));
            }
        }
    }
}

/// What the robot's LiDAR saw that is now in its blind sector behind, kept in its odometry
/// frame (over a few metres its odometry is good to a centimetre or two, far better than what
/// two SLAM estimates agree on or than a map drawn when the estimate had drifted).
///
/// Two kinds of returns are kept:
/// - near a teammate's estimated footprint, for a few seconds: where a teammate is once it
///   has passed into the blind sector behind. Its estimated pose says so too, but two robots'
///   estimates can disagree by far more than the guard's margins (a SLAM estimate that slid
///   0.25 m along a corridor put a teammate behind the robot 0.25 m from where it was). They
///   are forgotten after [`ScanMemory::KEEP_SECS`] because a teammate moves on.
/// - everything else (walls, furniture), by where the robot is, not by time, as a local
///   costmap keeps obstacles: a return stays while it is within reach and out of view, and
///   is forgotten as soon as it comes into view again (the scan then has the say), falls out
///   of reach, or the robot has driven [`ScanMemory::WALL_TRAVEL_M`] or turned
///   [`ScanMemory::WALL_TURN_RAD`] since it was seen (odometry drifts). The SLAM map
///   remembers walls too, but where the estimate has drifted between two visits, or a loop
///   closure has just moved the map, the map's wall behind is not where the robot's own
///   motion puts it: a robot turning in place in a corridor corner with an estimate 0.9 m and
///   0.06 rad off swung its rear corner into a wall the map had elsewhere, eleven times
///   (explore_bench_loop_with_corridor, 4 robots, seed 4, with loop closure).
#[derive(Clone, Debug, Default)]
pub struct ScanMemory {
    /// (when, odometry pose then, returns near teammates in the robot's frame then).
    scans: std::collections::VecDeque<(f64, Pose2, Vec<Vec2>)>,
    /// The other returns, odometry frame, at most one per [`ScanMemory::WALL_CELL_M`] cell.
    walls: Vec<RememberedReturn>,
    /// The cells of `walls`.
    wall_cells: rustc_hash::FxHashSet<(i32, i32)>,
    /// Distance driven and angle turned since the first scan, by odometry.
    travelled_m: Real,
    turned_rad: Real,
    /// The odometry pose at the last kept scan.
    last_odom: Option<Pose2>,
}

/// A wall return of [`ScanMemory`]: where (odometry frame) and how far the robot had driven
/// and turned when it was seen.
#[derive(Clone, Copy, Debug)]
struct RememberedReturn {
    at: Vec2,
    travelled_m: Real,
    turned_rad: Real,
}

impl ScanMemory {
    /// Returns near teammates are kept this long, seconds.
    pub const KEEP_SECS: f64 = 3.0;
    /// A scan is kept at most this often, seconds.
    pub const PERIOD_SECS: f64 = 0.25;
    /// A return counts as near a teammate within this distance of its estimated footprint's
    /// circumscribed circle, metres (it allows for the estimates' disagreement).
    pub const NEAR_TEAMMATE_M: Real = 0.6;
    /// Wall returns are kept one per square cell of this size, metres.
    pub const WALL_CELL_M: Real = 0.03;
    /// A wall return is forgotten once the robot has driven this far since it was seen, metres.
    pub const WALL_TRAVEL_M: Real = 4.0;
    /// ... or turned this much, radians.
    pub const WALL_TURN_RAD: Real = 4.0 * core::f32::consts::PI;

    /// Remembers the returns of `scan` (taken at `now_secs`, odometry pose `odom`, estimated
    /// pose `estimate`) within `within_m` of the robot: those that lie near one of
    /// `teammates` (their estimated footprints, world frame) with the scan, the others as
    /// walls. Forgets teammate returns that are too old and wall returns that are back in
    /// view (bearings within `±fov_half_rad`), out of reach or seen too far back.
    #[expect(
        clippy::too_many_arguments,
        reason = "the robot's two poses, its scan and field of view, its teammates and reach"
    )]
    pub fn remember(
        &mut self,
        now_secs: f64,
        odom: &Pose2,
        estimate: &Pose2,
        scan: &LaserScan,
        fov_half_rad: Real,
        teammates: &[TeammateFootprint],
        within_m: Real,
    ) {
        while self
            .scans
            .front()
            .is_some_and(|s| now_secs - s.0 > Self::KEEP_SECS)
        {
            self.scans.pop_front();
        }
        if self
            .scans
            .back()
            .is_some_and(|s| now_secs - s.0 < Self::PERIOD_SECS - 1e-9)
        {
            return;
        }
        let first_scan = self.last_odom.is_none();
        if let Some(last) = self.last_odom {
            let moved = last.inverse().compose(odom);
            self.travelled_m += moved.translation().length();
            self.turned_rad += moved.theta.abs();
        }
        self.last_odom = Some(*odom);
        self.forget_walls(odom, fov_half_rad, within_m);
        let near: Vec<(Vec2, Real)> = teammates
            .iter()
            .map(|t| {
                let reach = t.half_extents_m.length() + Self::NEAR_TEAMMATE_M;
                (
                    estimate.inverse().transform_point(t.pose.translation()),
                    reach,
                )
            })
            .filter(|(c, reach)| c.length() <= within_m + reach)
            .collect();
        let near_mate = |p: Vec2| near.iter().any(|(c, reach)| (p - *c).length() <= *reach);
        let mut near_teammates = Vec::new();
        for p in scan.hits_in_robot().filter(|p| p.length() <= within_m) {
            if near_mate(p) {
                near_teammates.push(p);
            } else {
                self.remember_wall(odom.transform_point(p));
            }
        }
        if first_scan {
            // A robot that has never seen behind it: the blind sector closed by the line between
            // the returns at the edges of the field of view, remembered as walls until they are
            // in view, out of reach or driven away from (corner, 4 robots, seed 1, greedy: a
            // robot that starts with its back 0.38 m from a wall that shows only at the field's
            // edges turned, then backed into it 1.8 s into the run).
            for p in blind_chord(scan, within_m, near_mate) {
                self.remember_wall(odom.transform_point(p));
            }
        }
        self.scans.push_back((now_secs, *odom, near_teammates));
    }

    /// Remembers a wall return at `at` (odometry frame), unless its cell already holds one.
    fn remember_wall(&mut self, at: Vec2) {
        if self.wall_cells.insert(Self::wall_cell(at)) {
            self.walls.push(RememberedReturn {
                at,
                travelled_m: self.travelled_m,
                turned_rad: self.turned_rad,
            });
        }
    }

    /// Forgets the wall returns that the robot at odometry pose `odom` has in view, has out of
    /// reach (`within_m`, and some), or saw too far back.
    fn forget_walls(&mut self, odom: &Pose2, fov_half_rad: Real, within_m: Real) {
        let now_from_odom = odom.inverse();
        let reach2 = (within_m + 0.3) * (within_m + 0.3);
        let (travelled, turned) = (self.travelled_m, self.turned_rad);
        let before = self.walls.len();
        self.walls.retain(|w| {
            let q = now_from_odom.transform_point(w.at);
            q.length_squared() <= reach2
                && q.y.atan2(q.x).abs() > fov_half_rad
                && travelled - w.travelled_m <= Self::WALL_TRAVEL_M
                && turned - w.turned_rad <= Self::WALL_TURN_RAD
        });
        if self.walls.len() != before {
            self.wall_cells = self.walls.iter().map(|w| Self::wall_cell(w.at)).collect();
        }
    }

    /// The [`ScanMemory::WALL_CELL_M`] cell of `at` (odometry frame).
    fn wall_cell(at: Vec2) -> (i32, i32) {
        (
            (at.x / Self::WALL_CELL_M).floor() as i32,
            (at.y / Self::WALL_CELL_M).floor() as i32,
        )
    }

    /// Number of wall returns remembered.
    pub fn wall_count(&self) -> usize {
        self.walls.len()
    }

    /// Adds the remembered returns that now lie in the blind sector (bearings beyond
    /// `±fov_half_rad` from the robot at odometry pose `odom`) to `obstacles`, each moved
    /// `extra_margin_m` nearer (odometry's drift), but not into the footprint.
    pub fn add_to(
        &self,
        obstacles: &mut Obstacles,
        odom: &Pose2,
        fov_half_rad: Real,
        extra_margin_m: Real,
    ) {
        let now_from_odom = odom.inverse();
        let teammate_points = self.scans.iter().flat_map(|(_, then, points)| {
            let now_from_then = now_from_odom.compose(then);
            points
                .iter()
                .map(move |p| now_from_then.transform_point(*p))
        });
        let wall_points = self
            .walls
            .iter()
            .map(|w| now_from_odom.transform_point(w.at));
        for q in teammate_points.chain(wall_points) {
            if q.y.atan2(q.x).abs() <= fov_half_rad {
                continue;
            }
            let h = obstacles.half_extents_m;
            if q.x.abs() < h.x && q.y.abs() < h.y {
                // Where the robot itself is now: what was there has moved.
                continue;
            }
            let q = obstacles.pulled_nearer(q, extra_margin_m);
            obstacles.push(q);
        }
    }

    /// Forgets everything.
    pub fn clear(&mut self) {
        *self = Self::default();
    }
}

/// Where a teammate may still be before it stops, from its estimated pose and its velocity:
/// its footprint grown by the distance it may still travel (it brakes too, but it may not have
/// seen this robot yet) plus its estimate's error, and turned through the angle it may still
/// turn (a Husky turning at 2 rad/s sweeps 0.43 rad, its corners 0.24 m, before it stops).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TeammateFootprint {
    /// The teammate's estimated pose, world frame.
    pub pose: Pose2,
    /// Half extents of its footprint grown by the distance it may still travel, metres.
    pub half_extents_m: Vec2,
    /// The angle it may still turn, signed like its turn rate, radians.
    pub turn_rad: Real,
}

impl TeammateFootprint {
    /// The footprint of a teammate of `model` at `pose` moving at `velocity`.
    pub fn new(pose: Pose2, model: &RobotModel, velocity: BodyVelocity) -> Self {
        let (v, w) = (velocity.v_mps.abs(), velocity.omega_rps);
        let reach_m = v * v / (2.0 * model.max_accel_mps2.max(0.1)) + 0.1 * v + 0.1;
        let turn_rad = w * w.abs() / (2.0 * model.max_turn_accel_rps2.max(0.1)) + 0.1 * w;
        Self {
            pose,
            half_extents_m: model.half_extents_m() + Vec2::splat(reach_m),
            turn_rad,
        }
    }
}

/// Distance from the rectangle of `half_m` at `pose` to point `p` (both in one frame); 0 inside.
fn rectangle_distance(pose: &Pose2, half_m: Vec2, p: Vec2) -> Real {
    let (s, c) = pose.theta.sin_cos();
    let d = p - pose.translation();
    let local = Vec2::new(c * d.x + s * d.y, -s * d.x + c * d.y);
    distance_from_centred_rectangle(half_m, local)
}

/// Distance from the rectangle of `half_m` centred at the origin, axis-aligned, to `local`;
/// 0 inside.
fn distance_from_centred_rectangle(half_m: Vec2, local: Vec2) -> Real {
    (local.abs() - half_m).max(Vec2::ZERO).length()
}

/// The smallest distance from the rectangle of `half_m` at `pose` to any of `points` (one
/// frame), metres; infinite without points.
pub(crate) fn clearance_at(pose: &Pose2, half_m: Vec2, points: &[Vec2]) -> Real {
    points
        .iter()
        .map(|p| rectangle_distance(pose, half_m, *p))
        .fold(Real::INFINITY, Real::min)
}

/// What a rolled-out motion found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rollout {
    /// Smallest clearance on the way, metres.
    pub min_clearance_m: Real,
    /// Clearance where the motion stopped, metres.
    pub final_clearance_m: Real,
    /// Where it stopped, in the robot's frame at the start.
    pub end: Pose2,
}

/// The motion guard of one robot.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MotionGuard {
    /// The settings.
    pub config: GuardConfig,
}

impl MotionGuard {
    /// A guard with `config`.
    pub fn new(config: GuardConfig) -> Self {
        Self { config }
    }

    /// Rolls the motion model out from the robot's pose (the origin of `obstacles`' frame) at
    /// `velocity`: `command` for `hold_secs` (at least one control period), then braking to a
    /// stop.
    pub fn rollout(
        &self,
        obstacles: &Obstacles,
        model: &RobotModel,
        velocity: BodyVelocity,
        command: VelocityCommand,
        hold_secs: Real,
    ) -> Rollout {
        self.rollout_among(obstacles.points(), model, velocity, command, hold_secs)
    }

    /// [`MotionGuard::rollout`] among the points `all` (the robot's frame).
    fn rollout_among(
        &self,
        all: &[Vec2],
        model: &RobotModel,
        velocity: BodyVelocity,
        command: VelocityCommand,
        hold_secs: Real,
    ) -> Rollout {
        let half = model.half_extents_m();
        let reach = half.length();
        let dt = self.config.control_period_secs.max(1e-3);
        let now = clearance_at(&Pose2::IDENTITY, half, all);
        let mut out = Rollout {
            min_clearance_m: now,
            final_clearance_m: now,
            end: Pose2::IDENTITY,
        };
        if all.is_empty() {
            return out;
        }
        // The poses to check: the hold, then braking (bounded: a few seconds from top speed).
        let hold_ticks = (hold_secs / dt).round().max(1.0) as u32;
        let (mut pose, mut vel) = (Pose2::IDENTITY, velocity);
        let mut checked = pose;
        let mut poses: Vec<Pose2> = Vec::new();
        let mut farthest: Real = 0.0;
        let stop = VelocityCommand::default();
        let max_ticks = hold_ticks + (4.0 / dt) as u32;
        for k in 0..max_ticks {
            vel = limit_velocity(model, vel, if k < hold_ticks { command } else { stop }, dt);
            pose = integrate_pose(&pose, vel.v_mps, vel.omega_rps, dt);
            let still = vel.v_mps == 0.0 && vel.omega_rps == 0.0;
            let done = still && k + 1 >= hold_ticks;
            let swept = (pose.translation() - checked.translation()).length()
                + reach * rove_engine::math::wrap_angle(pose.theta - checked.theta).abs();
            if swept >= self.config.check_step_m || done || k + 1 == max_ticks {
                poses.push(pose);
                farthest = farthest.max(pose.translation().length());
                checked = pose;
            }
            if done {
                break;
            }
        }
        out.end = pose;
        // Only points the footprint can come near on the way matter.
        let near = reach + farthest + self.config.margin_m + 0.05;
        let points: Vec<Vec2> = all
            .iter()
            .copied()
            .filter(|p| p.length_squared() <= near * near)
            .collect();
        if points.is_empty() {
            out.final_clearance_m = clearance_at(&out.end, half, all);
            return out;
        }
        for p in &poses {
            let c = clearance_at(p, half, &points);
            out.min_clearance_m = out.min_clearance_m.min(c);
            out.final_clearance_m = c;
        }
        out
    }

    /// True when `rollout` keeps the margin (or, for a robot already inside the margin,
    /// never gets closer than it is now).
    fn keeps_clear(&self, now_m: Real, rollout: &Rollout) -> bool {
        // Inside the margin a robot may manoeuvre (a turn dips a corner a little nearer), but
        // never below the hard floor: what is allowed per step must not add up to a creep into
        // the wall.
        let c = &self.config;
        let floor = if now_m >= c.margin_m {
            c.margin_m - 1e-3
        } else if now_m > c.hard_floor_m {
            (now_m - 0.02).max(c.hard_floor_m)
        } else {
            now_m - 1e-5
        };
        rollout.min_clearance_m >= floor && rollout.min_clearance_m > 0.0
    }

    /// True when giving `command` now (then braking) keeps the footprint clear (and does not
    /// back up while that is barred: [`Obstacles::backing_up_barred`]).
    pub fn is_safe(
        &self,
        obstacles: &Obstacles,
        model: &RobotModel,
        velocity: BodyVelocity,
        command: VelocityCommand,
    ) -> bool {
        if command.v_mps < 0.0 && obstacles.backing_up_barred() {
            return false;
        }
        let now = clearance_at(&Pose2::IDENTITY, model.half_extents_m(), obstacles.points());
        let r = self.rollout(obstacles, model, velocity, command, 0.0);
        self.keeps_clear(now, &r)
    }

    /// The nominal `command` when it is safe; else the same curvature at the slower speeds of
    /// the settings; else a stop. The flag is true when the command was changed.
    pub fn filter(
        &self,
        obstacles: &Obstacles,
        model: &RobotModel,
        velocity: BodyVelocity,
        command: VelocityCommand,
    ) -> (VelocityCommand, bool) {
        let moving = command.v_mps != 0.0 || command.omega_rps != 0.0;
        if !moving || self.is_safe(obstacles, model, velocity, command) {
            return (command, false);
        }
        for f in self.config.slower {
            let slower = VelocityCommand {
                v_mps: command.v_mps * f,
                omega_rps: command.omega_rps * f,
            };
            if self.is_safe(obstacles, model, velocity, slower) {
                return (slower, true);
            }
        }
        (VelocityCommand::default(), true)
    }

    /// The short motion (forward, reverse or in place, straight or curved) that is safe, moves
    /// the robot and ends with the most clearance (at least what it has now), or `None` when no
    /// motion is: the robot is wedged. Forward motions win ties; reverse ones are not tried
    /// while a teammate is behind ([`Obstacles::backing_up_barred`]).
    pub fn escape(
        &self,
        obstacles: &Obstacles,
        model: &RobotModel,
        velocity: BodyVelocity,
    ) -> Option<VelocityCommand> {
        let now = clearance_at(&Pose2::IDENTITY, model.half_extents_m(), obstacles.points());
        let mut best: Option<(VelocityCommand, Real)> = None;
        for command in self.escape_motions(model, obstacles.backing_up_barred()) {
            let r = self.rollout(obstacles, model, velocity, command, self.config.escape_secs);
            if !self.keeps_clear(now, &r) || r.final_clearance_m < now - 1e-5 || !moves(&r) {
                continue;
            }
            let score = r.final_clearance_m.min(3.0 * self.config.margin_m);
            if best.is_none_or(|b| score > b.1 + 1e-4) {
                best = Some((command, score));
            }
        }
        best.map(|b| b.0)
    }

    /// The escape motions, in order of preference: forward (straight, left, right), reverse
    /// (unless `no_reverse`), turning in place.
    fn escape_motions(&self, model: &RobotModel, no_reverse: bool) -> Vec<VelocityCommand> {
        let v = self.config.escape_speed_mps;
        let back = -v.min(model.max_reverse_mps);
        let w = model.max_turn_rate_rps * 0.5;
        [
            (v, 0.0),
            (v, w),
            (v, -w),
            (back, 0.0),
            (back, w),
            (back, -w),
            (0.0, w),
            (0.0, -w),
        ]
        .into_iter()
        .filter(|&(v_mps, _)| !(no_reverse && v_mps < 0.0))
        .map(|(v_mps, omega_rps)| VelocityCommand { v_mps, omega_rps })
        .collect()
    }

    /// A few short escape motions in a row (each held for half of `escape_secs`, then braked
    /// to a stop) that take the robot to where it can turn in place (nothing within its
    /// circumscribed circle and the margin), each keeping the footprint as clear as
    /// [`MotionGuard::is_safe`] asks from where it starts: a multi-point turn out of a pocket,
    /// where no single motion gains clearance towards the way out. Breadth first (the fewest
    /// motions), among the obstacles as they are now; `None` when the robot can turn already,
    /// a teammate is near ([`Obstacles::TEAMMATE_NEAR_M`]: teammates move, a pocket of them is
    /// none) or no such sequence of at most [`Manoeuvre::MAX_STEPS`] exists.
    pub fn manoeuvre(
        &self,
        obstacles: &Obstacles,
        model: &RobotModel,
        velocity: BodyVelocity,
    ) -> Option<Manoeuvre> {
        let half = model.half_extents_m();
        let all = obstacles.points();
        let turn_free_m = model.circumscribed_radius_m() + self.config.margin_m;
        let can_turn = |pose: &Pose2| {
            let centre = pose.translation();
            all.iter()
                .all(|p| (*p - centre).length_squared() >= turn_free_m * turn_free_m)
        };
        if all.is_empty() || obstacles.teammate_near || can_turn(&Pose2::IDENTITY) {
            return None;
        }
        // Finer motions than one escape: half as long, and curves at half the escape's turn
        // rate too, so that a turn can be taken in small bites between two walls.
        let hold_secs = 0.5 * self.config.escape_secs;
        let no_reverse = obstacles.backing_up_barred();
        let mut motions = self.escape_motions(model, no_reverse);
        let (v, w) = (self.config.escape_speed_mps, 0.25 * model.max_turn_rate_rps);
        for v_mps in [v, -v.min(model.max_reverse_mps)] {
            if !(no_reverse && v_mps < 0.0) {
                motions.extend([w, -w].map(|omega_rps| VelocityCommand { v_mps, omega_rps }));
            }
        }
        // A pose in the cell (10 cm, 15 degrees) of one reached with no more motions is not
        // expanded again; each level keeps its most open poses.
        let key = |p: &Pose2| {
            (
                (p.x / 0.1).round() as i32,
                (p.y / 0.1).round() as i32,
                (p.theta / (core::f32::consts::PI / 12.0)).round() as i32,
            )
        };
        const KEPT_PER_LEVEL: usize = 48;
        let mut seen = std::collections::HashSet::new();
        seen.insert(key(&Pose2::IDENTITY));
        let start_clearance = clearance_at(&Pose2::IDENTITY, half, all);
        let empty = Manoeuvre {
            hold_secs,
            ..Manoeuvre::default()
        };
        let mut level = vec![(Pose2::IDENTITY, start_clearance, empty)];
        let mut local = Vec::with_capacity(all.len());
        for depth in 0..Manoeuvre::MAX_STEPS {
            let mut next = Vec::new();
            for (pose, clearance, plan) in &level {
                let inverse = pose.inverse();
                local.clear();
                local.extend(all.iter().map(|p| inverse.transform_point(*p)));
                // Every motion after the first starts from a stop.
                let v0 = if depth == 0 {
                    velocity
                } else {
                    BodyVelocity::default()
                };
                for &command in &motions {
                    let r = self.rollout_among(&local, model, v0, command, hold_secs);
                    if !moves(&r) || !self.keeps_clear(*clearance, &r) {
                        continue;
                    }
                    let end = *pose * r.end;
                    if !seen.insert(key(&end)) {
                        continue;
                    }
                    let mut plan = *plan;
                    plan.push(command);
                    if can_turn(&end) {
                        return Some(plan);
                    }
                    next.push((end, r.final_clearance_m, plan));
                }
            }
            // Most open first; a stable sort keeps the order of discovery among equals.
            next.sort_by(|a, b| b.1.total_cmp(&a.1));
            next.truncate(KEPT_PER_LEVEL);
            level = next;
        }
        None
    }
}

/// The office's north-west corner, where a robot that had turned in place to face north
/// sat for 100 s (office, loop closure, seed 1): a wall 0.95 m ahead, one 0.53 m to the
/// left, a box behind to the right, 0.09 m beside the footprint's right side. Points every
/// 2.5 cm, the robot's frame.
#[cfg(test)]
pub(crate) fn pocket_points() -> Vec<Vec2> {
    let mut world = Vec::new();
    let along =
        |a: Real, b: Real| (0..=((b - a) / 0.025) as i32).map(move |k| a + k as Real * 0.025);
    world.extend(along(-3.0, 1.0).map(|y| Vec2::new(0.95, y)));
    world.extend(along(-3.0, 0.95).map(|x| Vec2::new(x, 0.53)));
    for x in along(-2.1, -0.55) {
        world.extend([Vec2::new(x, -0.37), Vec2::new(x, -0.98)]);
    }
    for y in along(-0.98, -0.37) {
        world.extend([Vec2::new(-0.55, y), Vec2::new(-2.1, y)]);
    }
    world
}

/// True when a rolled-out motion moves the robot (5 cm or 0.1 rad).
fn moves(r: &Rollout) -> bool {
    r.end.translation().length() > 0.05 || r.end.theta.abs() > 0.1
}

/// A sequence of escape motions ([`MotionGuard::manoeuvre`]), each held for `hold_secs`
/// and then braked to a stop.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Manoeuvre {
    steps: [VelocityCommand; Manoeuvre::MAX_STEPS],
    len: usize,
    hold_secs: Real,
}

impl Manoeuvre {
    /// The most motions in one manoeuvre.
    pub const MAX_STEPS: usize = 6;

    /// One motion held for `hold_secs`.
    pub fn single(command: VelocityCommand, hold_secs: Real) -> Self {
        let mut m = Self {
            hold_secs,
            ..Self::default()
        };
        m.push(command);
        m
    }

    /// The motions, in order.
    pub fn steps(&self) -> &[VelocityCommand] {
        &self.steps[..self.len]
    }

    /// Between two motions the robot is given this long to brake to a stop, seconds (the
    /// search rolls each out from a stop).
    pub const SETTLE_SECS: Real = 0.4;

    fn push(&mut self, command: VelocityCommand) {
        self.steps[self.len] = command;
        self.len += 1;
    }

    /// How long the manoeuvre takes, seconds.
    pub fn duration_secs(&self) -> Real {
        let n = self.len as Real;
        n * self.hold_secs + (n - 1.0).max(0.0) * Self::SETTLE_SECS
    }

    /// The command `elapsed_secs` into the manoeuvre: a motion, a stop while settling between
    /// two, or a stop once it is over.
    pub fn command_at(&self, elapsed_secs: Real) -> VelocityCommand {
        let slot = self.hold_secs + Self::SETTLE_SECS;
        let index = (elapsed_secs.max(0.0) / slot) as usize;
        match self.steps().get(index) {
            Some(&command) if elapsed_secs - index as Real * slot < self.hold_secs => command,
            _ => VelocityCommand::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn husky() -> RobotModel {
        RobotModel::default()
    }

    /// A free 6 x 6 m map at 5 cm around the origin (cell 60 starts at x = 0).
    fn free_grid() -> OccupancyGrid {
        let geometry = rove_engine::grid::GridGeometry::new(Vec2::new(-3.0, -3.0), 0.05, 120, 120);
        OccupancyGrid::filled(geometry, Occupancy::Free)
    }

    /// Points along a wall parallel to the robot's heading, `distance_m` to its left side.
    fn wall_left(model: &RobotModel, gap_m: Real) -> Obstacles {
        let mut o = Obstacles::default();
        o.begin(model, &GuardConfig::default());
        let y = model.half_extents_m().y + gap_m;
        for k in -60..=60 {
            o.push(Vec2::new(k as Real * 0.025, y));
        }
        o
    }

    /// Runs `command` in closed loop through the guard for `secs` against fixed world points
    /// (the robot starting at the origin); returns the final pose and the smallest clearance
    /// seen.
    #[test]
    fn a_robot_in_a_pocket_plans_a_multi_point_turn_to_where_it_can_turn() {
        let model = husky();
        let guard = MotionGuard::default();
        let world = pocket_points();
        let turn_free_m = model.circumscribed_radius_m() + guard.config.margin_m;
        let can_turn = |pose: &Pose2| {
            world
                .iter()
                .all(|p| (*p - pose.translation()).length() >= turn_free_m)
        };
        assert!(
            !can_turn(&Pose2::IDENTITY),
            "the pocket is too tight to turn in"
        );
        let mut obstacles = Obstacles::default();
        obstacles.begin(&model, &guard.config);
        for p in &world {
            obstacles.push(*p);
        }
        let rest = BodyVelocity::default();
        // No single motion gets it out.
        for command in guard.escape_motions(&model, false) {
            let r = guard.rollout(&obstacles, &model, rest, command, guard.config.escape_secs);
            assert!(!can_turn(&r.end), "{command:?} alone gets out");
        }
        let plan = guard
            .manoeuvre(&obstacles, &model, rest)
            .expect("a manoeuvre out of the pocket");
        assert!(
            (2..=Manoeuvre::MAX_STEPS).contains(&plan.steps().len()),
            "{plan:?}"
        );
        // Driven through the guard in closed loop, it keeps clear and ends where it can turn.
        let dt = guard.config.control_period_secs;
        let (mut pose, mut vel) = (Pose2::IDENTITY, rest);
        let mut closest = Real::INFINITY;
        let ticks = ((plan.duration_secs() + 1.0) / dt) as u32;
        for k in 0..ticks {
            let mut local = Obstacles::default();
            local.begin(&model, &guard.config);
            let inverse = pose.inverse();
            for p in &world {
                local.push(inverse.transform_point(*p));
            }
            let command = plan.command_at(k as Real * dt);
            let (cmd, _) = guard.filter(&local, &model, vel, command);
            vel = limit_velocity(&model, vel, cmd, dt);
            pose = integrate_pose(&pose, vel.v_mps, vel.omega_rps, dt);
            closest = closest.min(clearance_at(&pose, model.half_extents_m(), &world));
        }
        assert!(
            closest >= guard.config.hard_floor_m,
            "came within {closest} m"
        );
        let nearest = world
            .iter()
            .map(|p| (*p - pose.translation()).length())
            .fold(Real::INFINITY, Real::min);
        assert!(
            nearest >= model.circumscribed_radius_m(),
            "ends at {pose:?}, {nearest} m from the nearest point: cannot turn"
        );
    }

    #[test]
    fn a_manoeuvre_holds_each_motion_then_settles() {
        let (a, b) = (
            VelocityCommand {
                v_mps: 0.25,
                omega_rps: 0.0,
            },
            VelocityCommand {
                v_mps: -0.25,
                omega_rps: 0.5,
            },
        );
        let mut plan = Manoeuvre::single(a, 1.0);
        assert_eq!(plan.duration_secs(), 1.0);
        plan.push(b);
        assert_eq!(plan.steps(), &[a, b]);
        let settle = Manoeuvre::SETTLE_SECS;
        assert_eq!(plan.duration_secs(), 2.0 + settle);
        assert_eq!(plan.command_at(0.5), a);
        assert_eq!(
            plan.command_at(1.0 + 0.5 * settle),
            VelocityCommand::default()
        );
        assert_eq!(plan.command_at(1.0 + settle + 0.1), b);
        assert_eq!(
            plan.command_at(2.0 + settle + 0.1),
            VelocityCommand::default()
        );
    }

    fn closed_loop(world: &[Vec2], command: VelocityCommand, secs: Real) -> (Pose2, Real) {
        let model = husky();
        let guard = MotionGuard::default();
        let dt = guard.config.control_period_secs;
        let (mut pose, mut vel) = (Pose2::IDENTITY, BodyVelocity::default());
        let mut closest = Real::INFINITY;
        for _ in 0..(secs / dt) as u32 {
            let mut local = Obstacles::default();
            local.begin(&model, &guard.config);
            let inverse = pose.inverse();
            for p in world {
                local.push(inverse.transform_point(*p));
            }
            let (cmd, _) = guard.filter(&local, &model, vel, command);
            vel = limit_velocity(&model, vel, cmd, dt);
            pose = integrate_pose(&pose, vel.v_mps, vel.omega_rps, dt);
            closest = closest.min(clearance_at(&pose, model.half_extents_m(), world));
        }
        (pose, closest)
    }

    fn wall_points(from: Vec2, to: Vec2) -> Vec<Vec2> {
        let n = ((to - from).length() / 0.02).ceil() as usize;
        (0..=n)
            .map(|k| from + (to - from) * (k as Real / n as Real))
            .collect()
    }

    #[test]
    fn a_turn_in_place_next_to_a_wall_stops_short_of_it_driving_along_it_does_not() {
        let model = husky();
        // A wall 0.2 m from the left side: closer than the corners sweep (0.565 - 0.285 m).
        let y = model.half_extents_m().y + 0.2;
        let wall = wall_points(Vec2::new(-3.0, y), Vec2::new(3.0, y));
        let turn = VelocityCommand {
            v_mps: 0.0,
            omega_rps: 1.0,
        };
        let (pose, closest) = closed_loop(&wall, turn, 3.0);
        let floor = GuardConfig::default().hard_floor_m;
        assert!(closest >= floor - 1e-3, "came within {closest} m");
        assert!(
            pose.theta.abs() < 0.6,
            "stopped turning: {} rad",
            pose.theta
        );
        let ahead = VelocityCommand {
            v_mps: 1.0,
            omega_rps: 0.0,
        };
        let (pose, closest) = closed_loop(&wall, ahead, 2.0);
        assert!(pose.x > 1.0 && closest >= 0.19, "{pose:?} {closest}");
        // 0.45 m from it the corners clear the wall by more than the margin: a full turn.
        let y = model.half_extents_m().y + 0.45;
        let far = wall_points(Vec2::new(-3.0, y), Vec2::new(3.0, y));
        let (pose, _) = closed_loop(&far, turn, 2.0);
        assert!(pose.theta.abs() > 1.0, "{}", pose.theta);
    }

    #[test]
    fn driving_at_a_wall_stops_at_the_margin() {
        let model = husky();
        let margin = GuardConfig::default().margin_m;
        let x = model.half_extents_m().x + 1.5;
        let wall = wall_points(Vec2::new(x, -2.0), Vec2::new(x, 2.0));
        let ahead = VelocityCommand {
            v_mps: 1.0,
            omega_rps: 0.0,
        };
        let (pose, closest) = closed_loop(&wall, ahead, 5.0);
        let gap = x - (pose.x + model.half_extents_m().x);
        let floor = GuardConfig::default().hard_floor_m;
        assert!(closest >= floor - 1e-3, "came within {closest} m");
        assert!(gap < margin + 0.1, "stopped {gap} m short of the wall");
    }

    #[test]
    fn backing_up_is_checked_against_what_is_behind() {
        let model = husky();
        let margin = GuardConfig::default().margin_m;
        let x = -model.half_extents_m().x - 0.3;
        let wall = wall_points(Vec2::new(x, -1.0), Vec2::new(x, 1.0));
        let back = VelocityCommand {
            v_mps: -0.25,
            omega_rps: 0.0,
        };
        let (pose, closest) = closed_loop(&wall, back, 4.0);
        let floor = GuardConfig::default().hard_floor_m;
        assert!(
            closest >= floor - 1e-3 && closest < margin,
            "came within {closest} m"
        );
        assert!(pose.x < -0.1, "backed up some: {}", pose.x);
    }

    #[test]
    fn a_wedged_robot_escapes_without_getting_closer_or_says_it_cannot() {
        let model = husky();
        let guard = MotionGuard::default();
        // 3 cm from a wall on the left: any turn swings a corner into it, but driving away
        // along it does not.
        let o = wall_left(&model, 0.03);
        let cmd = guard
            .escape(&o, &model, BodyVelocity::default())
            .expect("it can drive along the wall");
        let r = guard.rollout(&o, &model, BodyVelocity::default(), cmd, 1.0);
        assert!(r.min_clearance_m >= 0.029, "{cmd:?} {r:?}");
        // Boxed in on all four sides at 2 cm: nothing is safe.
        let mut boxed = Obstacles::default();
        boxed.begin(&model, &guard.config);
        let h = model.half_extents_m() + Vec2::splat(0.02);
        for k in -40..=40 {
            let t = k as Real / 40.0;
            boxed.push(Vec2::new(h.x * t, h.y));
            boxed.push(Vec2::new(h.x * t, -h.y));
            boxed.push(Vec2::new(h.x, h.y * t));
            boxed.push(Vec2::new(-h.x, h.y * t));
        }
        assert_eq!(guard.escape(&boxed, &model, BodyVelocity::default()), None);
    }

    #[test]
    fn the_map_memory_covers_the_blind_sector_only_and_with_a_margin() {
        let model = husky();
        let mut grid = free_grid();
        // A wall 1 m ahead and one 0.8 m behind the robot at the origin facing +x.
        for y in 0..120 {
            grid.set(80, y, Occupancy::Occupied);
            grid.set(44, y, Occupancy::Occupied);
        }
        let mut o = Obstacles::default();
        o.begin(&model, &GuardConfig::default());
        o.add_memory(&grid, &Pose2::IDENTITY, 135f32.to_radians(), 0.1);
        assert!(!o.is_empty());
        assert!(
            o.points().iter().all(|p| p.x < 0.0),
            "only what lies behind"
        );
        let nearest = o
            .points()
            .iter()
            .map(|p| p.length())
            .fold(Real::INFINITY, Real::min);
        // The cells behind span x in [-0.80, -0.75]: their face is 0.75 m away, and the memory
        // puts them nearer than that by the margin (and at most a cell's half-diagonal more).
        let face_m = 0.75;
        assert!(
            nearest <= face_m - 0.1 + 1e-4 && nearest >= face_m - 0.1 - 0.036,
            "{nearest}"
        );
    }

    #[test]
    fn a_mapped_wall_end_no_beam_sees_is_an_obstacle() {
        let model = husky();
        let mut grid = free_grid();
        // A thin wall ahead on the left (y 0.30..0.35 from x 0.3 on, 1.5 cm from the body's
        // side), in the field of view and within a turning corner's reach, and a wall 1.5 m
        // ahead, beyond that reach.
        for x in 66..100 {
            grid.set(x, 66, Occupancy::Occupied);
        }
        for y in 0..120 {
            grid.set(90, y, Occupancy::Occupied);
        }
        let near_m = model.circumscribed_radius_m() + 0.13;
        let turn = VelocityCommand {
            v_mps: 0.0,
            omega_rps: 1.0,
        };
        let mut scan = LaserScan {
            angle_min_rad: -135f32.to_radians(),
            angle_increment_rad: 0.25f32.to_radians(),
            range_min_m: 0.05,
            range_max_m: 30.0,
            ranges_m: vec![1.5; 1081],
            ..Default::default()
        };
        // No beam sees the thin wall (it is edge-on): its near cells are obstacles, and the
        // turn that swings the front-left corner into them is refused.
        let mut o = Obstacles::default();
        o.begin(&model, &GuardConfig::default());
        o.add_unseen_near(&grid, &Pose2::IDENTITY, &scan, near_m, 0.1);
        assert!(o.points().iter().any(|p| p.x > 0.25 && p.y > 0.3));
        assert!(o.points().iter().all(|p| p.length() <= near_m));
        let (pose, closest) = closed_loop(o.points(), turn, 1.0);
        assert!(
            closest > 0.0 && pose.theta < 0.2,
            "the turn stops short of the wall's end: turned {} rad, closest {closest} m",
            pose.theta
        );
        // Beams that reach the wall see it: the scan reports it, the map adds nothing.
        for (i, r) in scan.ranges_m.iter_mut().enumerate() {
            let bearing = -135f32.to_radians() + 0.25f32.to_radians() * i as Real;
            if bearing > 0.3 && bearing < 1.0 {
                *r = 0.325 / bearing.sin();
            }
        }
        let mut o = Obstacles::default();
        o.begin(&model, &GuardConfig::default());
        o.add_unseen_near(&grid, &Pose2::IDENTITY, &scan, near_m, 0.1);
        assert!(o.is_empty(), "{:?}", o.points());
    }

    #[test]
    fn a_wall_within_a_centimetre_stays_in_sight() {
        // 5 mm from the end of a wall on the right (it runs along the rear half): turning
        // counter-clockwise swings the rear-right corner into it. The wall's returns along the
        // side lay within 1 cm of the footprint and were dropped with it as "the robot itself",
        // so the guard saw only the returns behind the rear, which the turn moves away from,
        // and let the turn go (explore_bench_loop_with_corridor, 2 robots, seed 4: 55 wall
        // contacts against one thin wall).
        let model = husky();
        let y = -(model.half_extents_m().y + 0.005);
        let wall = wall_points(Vec2::new(-3.0, y), Vec2::new(0.0, y));
        let turn = VelocityCommand {
            v_mps: 0.0,
            omega_rps: 1.0,
        };
        let (_, closest) = closed_loop(&wall, turn, 1.0);
        assert!(closest >= 0.005 - 1e-3, "came within {closest} m");
    }

    #[test]
    fn remembered_walls_are_never_farther_than_they_are() {
        // The memory is a map of 5 cm cells read through an estimate that is a centimetre and
        // a degree and a half off. A wall's cells lie behind its face (the scan's endpoints
        // fall in or beyond the face's cell), so the centres are up to a half-diagonal
        // behind where the robot would touch: taken at the centres less 3 cm, the memory put
        // a wall 5 mm to 2 cm farther than it was, and the guard let the robot back or turn
        // a rear corner into it (explore_bench_loop_with_corridor, 2 robots, seed 4).
        use rove_engine::grid::GridGeometry;
        let model = husky();
        let half = model.half_extents_m();
        let cell_m = 0.05;
        // Walls behind the robot (true pose: the origin, facing +x): one across its back
        // and one along its right side behind it, each a band of cells wholly behind a face
        // on a cell boundary.
        let walls: [(Vec2, Vec2); 2] = [
            (Vec2::new(-0.80, -0.60), Vec2::new(-0.75, 0.60)),
            (Vec2::new(-1.20, -0.45), Vec2::new(-0.35, -0.40)),
        ];
        let mut grid = OccupancyGrid::filled(
            GridGeometry::new(Vec2::new(-3.0, -3.0), cell_m, 120, 120),
            Occupancy::Free,
        );
        let mut cells_as_squares = Vec::new();
        for (lo, hi) in walls {
            let (a, b) = (
                grid.geometry.world_to_grid(lo),
                grid.geometry.world_to_grid(hi),
            );
            for y in a.y.round() as u32..b.y.round() as u32 {
                for x in a.x.round() as u32..b.x.round() as u32 {
                    grid.set(x.into(), y.into(), Occupancy::Occupied);
                    let c = grid.geometry.cell_center(x, y);
                    // The square's outline, every 5 mm.
                    for k in 0..10 {
                        let t = (k as Real / 10.0 - 0.5) * cell_m;
                        let e = 0.5 * cell_m;
                        cells_as_squares.extend([
                            c + Vec2::new(t, -e),
                            c + Vec2::new(t, e),
                            c + Vec2::new(-e, t),
                            c + Vec2::new(e, t),
                        ]);
                    }
                }
            }
        }
        let truth = clearance_at(&Pose2::IDENTITY, half, &cells_as_squares);
        assert!(truth > 0.05 && truth < 0.2, "the scene: {truth} m");
        for (dx, dy, dtheta_deg) in [
            (0.01, 0.0, 0.0),
            (0.007, 0.007, 1.5),
            (0.007, -0.007, -1.5),
            (0.0, 0.01, 1.5),
            (0.0, -0.01, -1.5),
        ] {
            let estimate = Pose2::new(dx, dy, (dtheta_deg as Real).to_radians());
            let mut o = Obstacles::default();
            o.begin(&model, &GuardConfig::default());
            o.add_memory(&grid, &estimate, 135f32.to_radians() - 0.1, 0.03);
            let remembered = clearance_at(&Pose2::IDENTITY, half, o.points());
            assert!(
                remembered <= truth,
                "estimate {estimate:?}: remembered {remembered} m, truly {truth} m"
            );
        }
    }

    /// The smallest distance between the footprints of `model` at `a` and at `b`.
    fn footprint_gap(model: &RobotModel, a: &Pose2, b: &Pose2) -> Real {
        let mut outline = Obstacles {
            within_m: Real::INFINITY,
            ..Default::default()
        };
        outline.add_rectangle(&Pose2::IDENTITY, b, model.half_extents_m(), 0.005);
        clearance_at(a, model.half_extents_m(), outline.points())
    }

    #[test]
    fn two_robots_turning_in_place_side_by_side_do_not_touch() {
        // Side by side 1.075 m apart (centres; the sides 0.5 m apart), the left one turning
        // clockwise and the right one counter-clockwise: their front corners swing towards
        // each other, each sweeping 0.565 m from its centre. Each guard saw the other as a
        // still rectangle (grown by 0.1 m) and let its own turn go, and the two swung into
        // each other (the 4-robot starts of explore_bench_loop_with_corridor, seed 3, placed
        // side by side 1.08 m apart: 72 robot contacts).
        let model = husky();
        let guard = MotionGuard::default();
        let dt = guard.config.control_period_secs;
        let mut poses = [Pose2::IDENTITY, Pose2::new(0.0, 1.075, 0.0)];
        let turn_rates_rps = [2.0, -2.0];
        let mut velocities = [BodyVelocity::default(); 2];
        let mut closest = Real::INFINITY;
        for _ in 0..(4.0 / dt) as u32 {
            let mut commands = [VelocityCommand::default(); 2];
            for i in 0..2 {
                let other = 1 - i;
                let mut o = Obstacles::default();
                o.begin(&model, &guard.config);
                let mate = TeammateFootprint::new(poses[other], &model, velocities[other]);
                o.add_teammate(&poses[i], &mate, 0.05);
                let turn = VelocityCommand {
                    v_mps: 0.0,
                    omega_rps: turn_rates_rps[i],
                };
                commands[i] = guard.filter(&o, &model, velocities[i], turn).0;
            }
            for i in 0..2 {
                velocities[i] = limit_velocity(&model, velocities[i], commands[i], dt);
                poses[i] =
                    integrate_pose(&poses[i], velocities[i].v_mps, velocities[i].omega_rps, dt);
            }
            closest = closest.min(footprint_gap(&model, &poses[0], &poses[1]));
        }
        assert!(
            closest > 0.0,
            "the footprints touched; ended at {:?} and {:?}",
            poses[0],
            poses[1]
        );
        assert!(
            poses.iter().all(|p| p.theta.abs() > 0.3),
            "both turned some: {poses:?}"
        );
    }

    /// A 270-degree scan (0.5 degree beams) of `points_in_robot`: each beam returns the
    /// nearest point in its bin.
    fn scan_of(points_in_robot: &[Vec2]) -> LaserScan {
        let n = 541;
        let angle_min = -135f32.to_radians();
        let inc = 270f32.to_radians() / (n - 1) as Real;
        let mut ranges = vec![Real::INFINITY; n];
        for p in points_in_robot {
            let k = ((p.y.atan2(p.x) - angle_min) / inc).round();
            if (0.0..n as Real).contains(&k) {
                ranges[k as usize] = ranges[k as usize].min(p.length());
            }
        }
        LaserScan {
            angle_min_rad: angle_min,
            angle_increment_rad: inc,
            range_min_m: 0.1,
            range_max_m: 3.5,
            ranges_m: ranges,
            stamp_secs: 0.0,
            stamp_tick: None,
        }
    }

    #[test]
    fn backing_towards_a_teammate_seen_before_the_turn_stops_short_of_it() {
        // A teammate stands 0.11 m behind the robot, but its estimate (this robot's view of
        // it) is 0.35 m farther off, as when one robot's SLAM slid along a corridor. The robot
        // saw it a second ago, facing it, then turned round; now it backs up. By the estimate
        // alone the guard let it back into the teammate (explore_bench_loop_with_corridor,
        // 4 robots, seed 1; explore_bench_corridor, 2 robots, seed 1, with a 0.5 m error).
        let model = husky();
        let guard = MotionGuard::default();
        let dt = guard.config.control_period_secs;
        let mate_true = Pose2::new(-1.1, 0.0, 0.0);
        let mate_estimated = Pose2::new(-1.45, 0.0, 0.0);
        let mut outline = Obstacles {
            within_m: Real::INFINITY,
            ..Default::default()
        };
        outline.add_rectangle(&Pose2::IDENTITY, &mate_true, model.half_extents_m(), 0.01);
        let mate = TeammateFootprint::new(mate_estimated, &model, BodyVelocity::default());
        // A second ago, facing the teammate (odometry: the true pose, here).
        let facing_it = Pose2::new(0.0, 0.0, core::f32::consts::PI);
        let seen: Vec<Vec2> = outline
            .points()
            .iter()
            .map(|p| facing_it.inverse().transform_point(*p))
            .collect();
        let fov_half = 135f32.to_radians();
        let mut memory = ScanMemory::default();
        let within_m = husky_reach_m();
        memory.remember(
            0.0,
            &facing_it,
            &facing_it,
            &scan_of(&seen),
            fov_half - 0.1,
            &[mate],
            within_m,
        );
        let (mut pose, mut velocity) = (Pose2::IDENTITY, BodyVelocity::default());
        let back = VelocityCommand {
            v_mps: -0.25,
            omega_rps: 0.0,
        };
        let mut closest = Real::INFINITY;
        for k in 0..(2.0 / dt) as u32 {
            let now = 1.0 + k as f64 * dt as f64;
            let mut o = Obstacles::default();
            o.begin(&model, &guard.config);
            o.add_teammate(&pose, &mate, 0.05);
            // Nothing behind is in the scan: the blind sector.
            memory.remember(
                now,
                &pose,
                &pose,
                &scan_of(&[]),
                fov_half - 0.1,
                &[mate],
                within_m,
            );
            memory.add_to(&mut o, &pose, fov_half - 0.1, 0.02);
            let (command, _) = guard.filter(&o, &model, velocity, back);
            velocity = limit_velocity(&model, velocity, command, dt);
            pose = integrate_pose(&pose, velocity.v_mps, velocity.omega_rps, dt);
            closest = closest.min(footprint_gap(&model, &pose, &mate_true));
        }
        assert!(
            closest >= guard.config.hard_floor_m - 0.02 - 1e-3,
            "came within {closest} m of the teammate, ended at {pose:?}"
        );
    }

    /// The wall `y = 0.45` (world frame) for `x` in -3..3, seen from `pose`: the points of it a
    /// 270-degree LiDAR there returns.
    fn side_wall_scan(pose: &Pose2) -> LaserScan {
        let inverse = pose.inverse();
        let wall: Vec<Vec2> = (0..=600)
            .map(|k| inverse.transform_point(Vec2::new(-3.0 + 0.01 * k as Real, 0.45)))
            .collect();
        scan_of(&wall)
    }

    /// Turns the robot at the origin clockwise in place for three seconds, beside the wall of
    /// [`side_wall_scan`], with the guard checking against the current scan and, when `memory`
    /// is given, what it remembers; returns the smallest gap between footprint and wall.
    fn turn_beside_the_wall(memory: Option<&mut ScanMemory>) -> Real {
        let model = husky();
        let guard = MotionGuard::default();
        let dt = guard.config.control_period_secs;
        let fov_half = 135f32.to_radians() - 0.1;
        let mut memory = memory;
        let (mut pose, mut velocity) = (Pose2::IDENTITY, BodyVelocity::default());
        let turn = VelocityCommand {
            v_mps: 0.0,
            omega_rps: -0.5,
        };
        let wall_points: Vec<Vec2> = (0..=6000)
            .map(|k| Vec2::new(-3.0 + 0.001 * k as Real, 0.45))
            .collect();
        let mut closest = Real::INFINITY;
        for k in 0..(3.0 / dt) as u32 {
            let now = 1.0 + k as f64 * dt as f64;
            let scan = side_wall_scan(&pose);
            let mut o = Obstacles::default();
            o.begin(&model, &guard.config);
            o.add_scan(&scan, guard.config.touching_m());
            if let Some(memory) = memory.as_deref_mut() {
                memory.remember(now, &pose, &pose, &scan, fov_half, &[], o.within_m());
                memory.add_to(&mut o, &pose, fov_half, 0.02);
            }
            let (command, _) = guard.filter(&o, &model, velocity, turn);
            velocity = limit_velocity(&model, velocity, command, dt);
            pose = integrate_pose(&pose, velocity.v_mps, velocity.omega_rps, dt);
            closest = closest.min(clearance_at(&pose, model.half_extents_m(), &wall_points));
        }
        closest
    }

    /// Turns the robot clockwise in place for 20 s, 4 cm from a wall on its right, each tick
    /// with a fresh scan of it with 1 cm Gaussian range noise (the default LiDAR's, `seed`),
    /// the guard taking returns within `touching_m` of the footprint as touching it; returns
    /// the smallest true gap.
    fn turn_by_a_noisy_wall(seed: u64, touching_m: Real) -> Real {
        let model = husky();
        let guard = MotionGuard::default();
        let dt = guard.config.control_period_secs;
        let wall_y = -(model.half_extents_m().y + 0.04);
        let wall_points: Vec<Vec2> = (0..=4000)
            .map(|k| Vec2::new(-2.0 + 0.001 * k as Real, wall_y))
            .collect();
        let mut rng = rove_engine::rng::RngStream::from_seed(seed);
        let (mut pose, mut velocity) = (Pose2::IDENTITY, BodyVelocity::default());
        let turn = VelocityCommand {
            v_mps: 0.0,
            omega_rps: -0.3,
        };
        let mut closest = Real::INFINITY;
        for _ in 0..(20.0 / dt) as u32 {
            let inverse = pose.inverse();
            let seen: Vec<Vec2> = wall_points
                .iter()
                .step_by(10)
                .map(|p| inverse.transform_point(*p))
                .collect();
            let mut scan = scan_of(&seen);
            for r in &mut scan.ranges_m {
                if r.is_finite() {
                    *r += 0.01 * rng.normal() as Real;
                }
            }
            let mut o = Obstacles::default();
            o.begin(&model, &guard.config);
            o.add_scan(&scan, touching_m);
            let (command, _) = guard.filter(&o, &model, velocity, turn);
            velocity = limit_velocity(&model, velocity, command, dt);
            pose = integrate_pose(&pose, velocity.v_mps, velocity.omega_rps, dt);
            closest = closest.min(clearance_at(&pose, model.half_extents_m(), &wall_points));
        }
        closest
    }

    #[test]
    fn range_noise_does_not_ratchet_a_turning_robot_into_a_wall() {
        // The turn swings the robot's front right corner into the wall. Each tick's guard
        // decides against that tick's noisy scan, so one that happened to read the wall far
        // let the corner in a little, and tick by tick it crept into the wall
        // (explore_bench_room_with_corner, 4 robots, seed 4: a robot turned into a teammate
        // beside it this way, 25 contacts). Returns within twice the noise taken as touching
        // stop it.
        let touching_m = GuardConfig::default().touching_m();
        for seed in 1..=5 {
            let closest = turn_by_a_noisy_wall(seed, touching_m);
            assert!(
                closest > 0.01,
                "seed {seed}: came within {closest} m of the wall"
            );
        }
        let taken_as_read = (1..=5).map(|seed| turn_by_a_noisy_wall(seed, 0.0));
        assert!(taken_as_read.fold(Real::INFINITY, Real::min) <= 0.0);
    }

    /// How far from a Husky's centre the guard keeps points, metres.
    fn husky_reach_m() -> Real {
        let mut o = Obstacles::default();
        o.begin(&husky(), &GuardConfig::default());
        o.within_m()
    }

    /// What a Husky at the origin facing -x remembers of the wall of [`side_wall_scan`].
    fn memory_facing_back(fov_half: Real, within_m: Real) -> ScanMemory {
        let facing_back = Pose2::new(0.0, 0.0, core::f32::consts::PI);
        let mut memory = ScanMemory::default();
        let scan = side_wall_scan(&facing_back);
        memory.remember(
            0.0,
            &facing_back,
            &facing_back,
            &scan,
            fov_half,
            &[],
            within_m,
        );
        memory
    }

    #[test]
    fn a_robot_alone_turning_by_a_wall_it_saw_before_its_turn_keeps_off_it() {
        // The robot stands 0.165 m from a wall on its left. A clockwise turn swings its rear
        // left corner through 0.565 m from its centre, into the wall, at a bearing of about
        // 137 degrees: in the blind sector. A second ago it faced the other way and saw that
        // part of the wall; its SLAM map (not used here) may have it elsewhere.
        let fov_half = 135f32.to_radians() - 0.1;
        let within_m = husky_reach_m();
        let mut memory = memory_facing_back(fov_half, within_m);
        assert!(memory.wall_count() > 50, "{}", memory.wall_count());
        let floor = GuardConfig::default().hard_floor_m;
        let with_memory = turn_beside_the_wall(Some(&mut memory));
        assert!(
            with_memory >= floor - 0.02 - 1e-3,
            "came within {with_memory} m of the wall"
        );
        // Without it the turn goes into the wall: the memory is what keeps it off.
        let without = turn_beside_the_wall(None);
        assert!(without <= 0.0, "{without}");
    }

    #[test]
    fn a_robot_that_starts_with_its_back_to_a_wall_turns_then_backs_up_short_of_it() {
        // corner, 4 robots, seed 1, greedy: robot2 starts with its rear edge 0.38 m from a wall
        // that its 270-degree LiDAR sees only at the edges of its field of view; it turned
        // 0.54 rad clockwise, then backed up, into the wall. Its first scan's edge returns,
        // joined across the blind sector and remembered by odometry, keep it off (the memory
        // without the join still let it reach the wall: checked).
        let model = husky();
        let guard = MotionGuard::default();
        let dt = guard.config.control_period_secs;
        let fov_half = 135f32.to_radians() - 0.1;
        let within_m = husky_reach_m();
        let wall_x = -model.half_extents_m().x - 0.38;
        let world: Vec<Vec2> = (-150..=150)
            .map(|k| Vec2::new(wall_x, k as Real * 0.02))
            .collect();
        for remember in [false, true] {
            let mut memory = ScanMemory::default();
            let (mut pose, mut velocity) = (Pose2::IDENTITY, BodyVelocity::default());
            let mut closest = Real::INFINITY;
            for k in 0..(4.0 / dt) as u32 {
                let t = k as Real * dt;
                let wanted = if t < 0.6 {
                    VelocityCommand {
                        v_mps: 0.0,
                        omega_rps: -0.9,
                    }
                } else {
                    VelocityCommand {
                        v_mps: -0.3,
                        omega_rps: 0.0,
                    }
                };
                let inverse = pose.inverse();
                let local: Vec<Vec2> = world.iter().map(|p| inverse.transform_point(*p)).collect();
                let scan = scan_of(&local);
                let mut o = Obstacles::default();
                o.begin(&model, &guard.config);
                o.add_scan(&scan, guard.config.touching_m());
                if remember {
                    memory.remember(t as f64, &pose, &pose, &scan, fov_half, &[], within_m);
                    memory.add_to(&mut o, &pose, fov_half, 0.02);
                }
                let command = guard.filter(&o, &model, velocity, wanted).0;
                velocity = limit_velocity(&model, velocity, command, dt);
                pose = integrate_pose(&pose, velocity.v_mps, velocity.omega_rps, dt);
                closest = closest.min(clearance_at(&pose, model.half_extents_m(), &world));
            }
            if remember {
                assert!(
                    closest >= guard.config.hard_floor_m,
                    "came within {closest} m of the wall behind, ended at {pose:?}"
                );
                assert!(pose.theta < -0.3, "turned: {pose:?}");
            } else {
                assert!(closest <= 0.0, "the scan alone keeps it off: {closest} m");
            }
        }
    }

    #[test]
    fn remembered_walls_are_forgotten_in_view_out_of_reach_and_after_driving_on() {
        let model = husky();
        let fov_half = 135f32.to_radians() - 0.1;
        let within_m = husky_reach_m();
        let mut memory = memory_facing_back(fov_half, within_m);
        let seen = memory.wall_count();
        // Facing the wall's other half: what is behind now stays, what is in view goes (the
        // scan there reports it), and nothing beyond reach was kept.
        let ahead = Pose2::IDENTITY;
        memory.remember(1.0, &ahead, &ahead, &scan_of(&[]), fov_half, &[], within_m);
        let behind = memory.wall_count();
        assert!(behind > 0 && behind < seen, "{behind} of {seen}");
        let mut o = Obstacles::default();
        o.begin(&model, &GuardConfig::default());
        memory.add_to(&mut o, &ahead, fov_half, 0.02);
        assert!(!o.is_empty());
        assert!(
            o.points()
                .iter()
                .all(|p| p.x < 0.0 && p.y.atan2(p.x).abs() > fov_half)
        );
        // Driven on 3 m: out of reach.
        let on = Pose2::new(3.0, 0.0, 0.0);
        memory.remember(2.0, &on, &on, &scan_of(&[]), fov_half, &[], within_m);
        assert_eq!(memory.wall_count(), 0);
        // Driving far enough forgets even what is still within reach behind.
        let mut memory = memory_facing_back(fov_half, within_m);
        for k in 1..=20 {
            // Turned round, then back and forth over 0.25 m, 5 m in all, the wall behind.
            let x = if k % 2 == 1 { 0.25 } else { 0.0 };
            let at = Pose2::new(x, 0.0, 0.0);
            if k == 1 {
                memory.remember(0.5, &ahead, &ahead, &scan_of(&[]), fov_half, &[], within_m);
                assert!(memory.wall_count() > 0);
            }
            memory.remember(k as f64, &at, &at, &scan_of(&[]), fov_half, &[], within_m);
        }
        assert_eq!(memory.wall_count(), 0);
    }

    #[test]
    fn a_teammate_estimated_behind_bars_backing_up() {
        let model = husky();
        let mut o = Obstacles::default();
        o.begin(&model, &GuardConfig::default());
        let ahead =
            TeammateFootprint::new(Pose2::new(1.5, 0.0, 0.0), &model, BodyVelocity::default());
        o.add_teammate(&Pose2::IDENTITY, &ahead, 0.05);
        assert!(!o.backing_up_barred());
        let beside =
            TeammateFootprint::new(Pose2::new(-0.3, 1.1, 0.0), &model, BodyVelocity::default());
        o.add_teammate(&Pose2::IDENTITY, &beside, 0.05);
        assert!(!o.backing_up_barred());
        let behind =
            TeammateFootprint::new(Pose2::new(-1.6, 0.5, 0.0), &model, BodyVelocity::default());
        o.add_teammate(&Pose2::IDENTITY, &behind, 0.05);
        assert!(o.backing_up_barred());
        let back = VelocityCommand {
            v_mps: -0.25,
            omega_rps: 0.0,
        };
        assert!(!MotionGuard::default().is_safe(&o, &model, BodyVelocity::default(), back));
    }

    #[test]
    fn points_inside_the_footprint_and_far_away_are_dropped() {
        let model = husky();
        let mut o = Obstacles::default();
        o.begin(&model, &GuardConfig::default());
        o.push(Vec2::new(0.1, 0.0));
        o.push(Vec2::new(50.0, 0.0));
        assert!(o.is_empty());
        let mut other = Obstacles::default();
        other.begin(&model, &GuardConfig::default());
        other.add_rectangle(
            &Pose2::IDENTITY,
            &Pose2::new(1.1, 0.0, 0.0),
            model.half_extents_m(),
            0.05,
        );
        assert!(other.len() > 20, "{}", other.len());
        assert!(
            other
                .points()
                .iter()
                .all(|p| p.x >= 1.1 - model.half_extents_m().x - 1e-4)
        );
    }
}
