//! Going to points: a heading-first point controller within the robot's limits, and the
//! scripted waypoint tour that drives it.

use bevy_ecs::prelude::*;
use rayon::prelude::*;
use rove_engine::components::{Body, EstimatedPose, VelocityCommand};
use rove_engine::math::{Pose2, Real, Vec2, wrap_angle};
use rove_engine::scene::RobotModel;

/// Settings of the point controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointControllerConfig {
    /// Turn-rate gain on the heading error, 1/s. Default 2.5.
    pub heading_gain: Real,
    /// Heading error above which the robot turns in place, radians. Default 0.8.
    pub turn_in_place_rad: Real,
    /// Distance over which the robot slows down towards a final goal, metres. Default 0.6.
    pub slowdown_m: Real,
}

impl Default for PointControllerConfig {
    fn default() -> Self {
        Self {
            heading_gain: 2.5,
            turn_in_place_rad: 0.8,
            slowdown_m: 0.6,
        }
    }
}

/// The command that drives from `pose` towards `target`: turn towards it, drive faster the
/// better aligned, slow down near the goal when `final_goal`.
pub fn drive_towards(
    config: &PointControllerConfig,
    model: &RobotModel,
    pose: &Pose2,
    target: Vec2,
    final_goal: bool,
) -> VelocityCommand {
    let to_target = target - pose.translation();
    let dist = to_target.length();
    if dist < 1e-6 {
        return VelocityCommand::default();
    }
    let error = wrap_angle(to_target.y.atan2(to_target.x) - pose.theta);
    let omega =
        (config.heading_gain * error).clamp(-model.max_turn_rate_rps, model.max_turn_rate_rps);
    let mut v = if error.abs() > config.turn_in_place_rad {
        0.0
    } else {
        model.max_speed_mps
            * (1.0 - error.abs() / config.turn_in_place_rad)
                .max(0.0)
                .powf(0.5)
    };
    if final_goal {
        v = v
            .min(model.max_speed_mps * (dist / config.slowdown_m).min(1.0))
            .max(if error.abs() < 0.3 { 0.1 } else { 0.0 });
    }
    VelocityCommand {
        v_mps: v,
        omega_rps: omega,
    }
}

pub use rove_engine::components::WaypointTour;

/// Drives every robot with an unfinished tour towards its next point (the `Act` phase),
/// reading only the estimated pose.
pub fn follow_waypoints(
    mut robots: Query<(
        &Body,
        &EstimatedPose,
        &mut WaypointTour,
        &mut VelocityCommand,
    )>,
) {
    let config = PointControllerConfig::default();
    for (body, estimate, mut tour, mut command) in &mut robots {
        if tour.is_done() {
            continue;
        }
        let pose = estimate.0;
        while !tour.is_done()
            && (tour.points[tour.next] - pose.translation()).length() < tour.tolerance_m
        {
            tour.next += 1;
        }
        *command = if tour.is_done() {
            VelocityCommand::default()
        } else {
            let last = tour.next + 1 == tour.points.len();
            drive_towards(&config, &body.0, &pose, tour.points[tour.next], last)
        };
    }
}

/// A reactive wanderer for benchmarks and crowds: drives ahead, and turns away (for a random
/// while, from the robot's own stream) when its scan shows something close ahead or it is
/// blocked. Reads only its own scan and status.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct Wander {
    /// Ticks left in the current turn; 0 while driving.
    pub turn_ticks: u32,
    /// Direction of the current turn (+1 left, -1 right).
    pub turn_sign: Real,
}

impl Wander {
    /// Shortest turn, seconds.
    pub const MIN_TURN_SECS: f64 = 0.25;
    /// Longest turn, seconds (turn lengths are uniform between the two).
    pub const MAX_TURN_SECS: f64 = 1.25;
    /// Speed backwards while turning away from a contact, m/s.
    pub const BACKING_MPS: Real = 0.2;

    /// The command for one tick of `dt_secs`. A turn of a random length in seconds (the same
    /// whatever the tick) starts when the way ahead is not clear or the robot is blocked;
    /// otherwise full speed ahead.
    pub fn command(
        &mut self,
        model: &rove_engine::scene::RobotModel,
        front_clear: bool,
        blocked: bool,
        dt_secs: f64,
        rng: &mut rove_engine::rng::RngStream,
    ) -> VelocityCommand {
        if self.turn_ticks == 0 && (!front_clear || blocked) {
            let turn_secs =
                Self::MIN_TURN_SECS + (Self::MAX_TURN_SECS - Self::MIN_TURN_SECS) * rng.uniform();
            self.turn_ticks = ((turn_secs / dt_secs).round() as u32).max(1);
            self.turn_sign = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
        }
        if self.turn_ticks > 0 {
            self.turn_ticks -= 1;
            VelocityCommand {
                v_mps: if blocked { -Self::BACKING_MPS } else { 0.0 },
                omega_rps: self.turn_sign * model.max_turn_rate_rps,
            }
        } else {
            VelocityCommand {
                v_mps: model.max_speed_mps,
                omega_rps: 0.0,
            }
        }
    }
}

/// Robots without a tour wander (the scene's `behaviour: Wander`): every robot gets a
/// [`Wander`] state as it appears, and [`wander`] drives it in the `Act` phase, after the
/// waypoint tours.
#[derive(Clone, Copy, Debug, Default)]
pub struct WanderPlugin;

impl rove_engine::sim::SimPlugin for WanderPlugin {
    fn build(self, sim: &mut rove_engine::sim::Simulation) {
        sim.world.add_observer(
            |add: On<Add<rove_engine::components::Robot>>, mut commands: Commands| {
                commands
                    .entity(add.event().entity)
                    .insert(Wander::default());
            },
        );
        sim.add_systems(
            wander
                .in_set(rove_engine::sim::SimSystems::Act)
                .after(crate::body::BodySystems::FollowWaypoints),
        );
    }
}

/// The smallest of `ranges_m` (infinite when empty), in four lanes: a plain running minimum
/// is a chain of dependent steps, which the compiler does not vectorise. Ranges are never NaN.
fn nearest_m(ranges_m: &[Real]) -> Real {
    let mut lanes = [Real::INFINITY; 4];
    let mut chunks = ranges_m.chunks_exact(4);
    for chunk in &mut chunks {
        for (m, &r) in lanes.iter_mut().zip(chunk) {
            *m = if r < *m { r } else { *m };
        }
    }
    let m = Vec2::new(lanes[0].min(lanes[1]), lanes[2].min(lanes[3])).min_element();
    chunks
        .remainder()
        .iter()
        .fold(m, |m, &r| if r < m { r } else { m })
}

/// What [`wander`] reads and writes, per robot.
type WanderRow<'a> = (
    &'a Body,
    &'a rove_engine::scan::LaserScan,
    &'a rove_engine::components::MotionStatus,
    &'a mut rove_engine::components::RobotRngs,
    &'a mut Wander,
    &'a mut VelocityCommand,
    Option<&'a rove_engine::components::WaypointTour>,
);

/// Drives the wanderers (the `Act` phase).
pub fn wander(clock: Res<rove_engine::components::SimClock>, mut robots: Query<WanderRow<'_>>) {
    // Each robot reads and writes only its own components and random stream: the same result
    // on any number of threads.
    let dt_secs = clock.dt_secs;
    let mut rows = crate::rows::gather(robots.iter_mut());
    rows.par_iter_mut().with_min_len(64).for_each(
        |(body, scan, status, rngs, state, command, tour)| {
            if tour.is_some_and(|t| !t.is_done()) {
                return; // A scripted tour is driven first.
            }
            // (No return is infinite, and so never closer than the threshold.)
            let front_clear = nearest_m(&scan.ranges_m[scan.beams_within_rad(0.5)])
                >= 0.6 + body.0.length_m * 0.5;
            **command = state.command(
                &body.0,
                front_clear,
                status.blocked,
                dt_secs,
                &mut rngs.behaviour,
            );
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::integrate_pose;

    #[test]
    fn nearest_is_the_smallest_range() {
        let mut rng = rove_engine::rng::RngStream::from_seed(9);
        for n in 0..40 {
            let ranges: Vec<Real> = (0..n)
                .map(|_| {
                    if rng.uniform() < 0.2 {
                        Real::INFINITY
                    } else {
                        rng.uniform_range(0.1, 30.0) as Real
                    }
                })
                .collect();
            let expected = ranges.iter().copied().fold(Real::INFINITY, Real::min);
            assert_eq!(nearest_m(&ranges), expected, "{ranges:?}");
        }
    }

    #[test]
    fn controller_reaches_a_point_behind() {
        let model = RobotModel::default();
        let config = PointControllerConfig::default();
        let mut pose = Pose2::new(0.0, 0.0, 0.0);
        let target = Vec2::new(-3.0, 2.0);
        let mut reached = false;
        for _ in 0..2000 {
            if (pose.translation() - target).length() < 0.1 {
                reached = true;
                break;
            }
            let cmd = drive_towards(&config, &model, &pose, target, true);
            assert!(
                cmd.v_mps <= model.max_speed_mps && cmd.omega_rps.abs() <= model.max_turn_rate_rps
            );
            pose = integrate_pose(&pose, cmd.v_mps, cmd.omega_rps, 0.025);
        }
        assert!(reached, "never reached the target, ended at {pose:?}");
    }

    #[test]
    fn a_wanderer_turns_for_the_same_time_whatever_the_tick() {
        let model = rove_engine::scene::RobotModel::default();
        for dt_secs in [0.025, 0.1] {
            let mut rng = rove_engine::rng::RngStream::from_seed(3);
            let mut turn_secs = Vec::new();
            for _ in 0..200 {
                let mut w = Wander::default();
                let first = w.command(&model, false, false, dt_secs, &mut rng);
                assert_eq!(first.v_mps, 0.0, "turns in place when the way is not clear");
                assert_eq!(first.omega_rps.abs(), model.max_turn_rate_rps);
                let mut ticks = 1;
                // The way is clear again: the turn runs out, then it drives ahead.
                while w.command(&model, true, false, dt_secs, &mut rng).v_mps == 0.0 {
                    ticks += 1;
                    assert!(ticks < 1000, "the turn ends");
                }
                turn_secs.push(ticks as f64 * dt_secs);
            }
            let (lo, hi) = turn_secs
                .iter()
                .fold((f64::MAX, 0.0f64), |(lo, hi), &t| (lo.min(t), hi.max(t)));
            let mean = turn_secs.iter().sum::<f64>() / turn_secs.len() as f64;
            // Uniform over [0.25, 1.25] s, to the nearest tick.
            assert!(
                lo >= Wander::MIN_TURN_SECS - dt_secs && hi <= Wander::MAX_TURN_SECS + dt_secs,
                "dt {dt_secs}: turns of {lo}..{hi} s"
            );
            let middle = 0.5 * (Wander::MIN_TURN_SECS + Wander::MAX_TURN_SECS);
            assert!(
                (mean - middle).abs() < 0.08,
                "dt {dt_secs}: mean turn {mean} s"
            );
        }
    }

    #[test]
    fn a_blocked_wanderer_backs_away_while_it_turns() {
        let model = rove_engine::scene::RobotModel::default();
        let mut rng = rove_engine::rng::RngStream::from_seed(4);
        let mut w = Wander::default();
        let c = w.command(&model, true, true, 0.025, &mut rng);
        assert_eq!(c.v_mps, -Wander::BACKING_MPS, "{c:?}");
        assert!(w.turn_ticks > 0, "a turn started");
        let mut clear = Wander::default();
        let c = clear.command(&model, true, false, 0.025, &mut rng);
        assert_eq!(
            (c.v_mps, c.omega_rps),
            (model.max_speed_mps, 0.0),
            "drives ahead"
        );
    }
}
