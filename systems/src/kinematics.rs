//! Differential-drive kinematics: limits, exact arc integration, and collision-stopped motion.

use bevy_ecs::prelude::*;
use rayon::prelude::*;
use rove_engine::components::{
    Body, BodyVelocity, GroundTruthPose, MotionStatus, Robot, SimClock, VelocityCommand,
    WorldGeometry,
};
use rove_engine::math::{Pose2, Real, Vec2};
use rove_engine::scene::RobotModel;
use rove_engine::spatial::PointGrid;
use rove_engine::world::{Segment, StaticWorld, rectangles_overlap};

/// Clamps a command to the model's speed limits and moves the current velocity towards it
/// within the acceleration limits over `dt_secs`.
pub fn limit_velocity(
    model: &RobotModel,
    current: BodyVelocity,
    command: VelocityCommand,
    dt_secs: Real,
) -> BodyVelocity {
    let v_target = if command.v_mps.is_finite() {
        command
            .v_mps
            .clamp(-model.max_reverse_mps, model.max_speed_mps)
    } else {
        0.0
    };
    let w_target = if command.omega_rps.is_finite() {
        command
            .omega_rps
            .clamp(-model.max_turn_rate_rps, model.max_turn_rate_rps)
    } else {
        0.0
    };
    let dv = model.max_accel_mps2 * dt_secs;
    let dw = model.max_turn_accel_rps2 * dt_secs;
    BodyVelocity {
        v_mps: current.v_mps + (v_target - current.v_mps).clamp(-dv, dv),
        omega_rps: current.omega_rps + (w_target - current.omega_rps).clamp(-dw, dw),
    }
}

/// Integrates constant `(v, omega)` over `dt_secs` exactly (a circular arc).
pub fn integrate_pose(pose: &Pose2, v_mps: Real, omega_rps: Real, dt_secs: Real) -> Pose2 {
    let dtheta = omega_rps * dt_secs;
    let delta = if dtheta.abs() < 1e-6 {
        Pose2::new(v_mps * dt_secs, 0.0, dtheta)
    } else {
        let r = v_mps / omega_rps;
        Pose2::new(r * dtheta.sin(), r * (1.0 - dtheta.cos()), dtheta)
    };
    pose.compose(&delta)
}

/// The largest fraction of the step `from -> to` (0, 1/16, ..., 1) along which `free` holds,
/// found by bisection; `free(from)` is assumed.
fn free_fraction(from: &Pose2, to: &Pose2, free: impl Fn(&Pose2) -> bool) -> (Real, Pose2) {
    if free(to) {
        return (1.0, *to);
    }
    let lerp = |t: Real| {
        Pose2::new(
            from.x + (to.x - from.x) * t,
            from.y + (to.y - from.y) * t,
            from.theta + rove_engine::math::wrap_angle(to.theta - from.theta) * t,
        )
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..4 {
        let mid = 0.5 * (lo + hi);
        if free(&lerp(mid)) { lo = mid } else { hi = mid }
    }
    (lo, if lo > 0.0 { lerp(lo) } else { *from })
}

/// One robot's state for the motion step.
#[derive(Clone, Copy, Debug)]
pub struct MoverState {
    /// Pose at the start of the step.
    pub pose: Pose2,
    /// Half extents of the footprint.
    pub half_extents_m: Vec2,
    /// Velocity after limits.
    pub velocity: BodyVelocity,
    /// Pose the velocity would reach.
    pub candidate: Pose2,
}

/// The result of moving one robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MoveResult {
    /// Pose after the step.
    pub pose: Pose2,
    /// False when a wall or robot stopped the motion short.
    pub completed: bool,
    /// True when a wall (not only a robot) stopped it.
    pub by_wall: bool,
}

/// Side of the bins of the robot index, metres.
const ROBOT_BIN_M: Real = 2.0;

/// How far a robot gets towards its candidate pose with only the walls in the way: the
/// fraction of the step and the pose. A wedged robot keeps what turning alone (or driving
/// alone) allows, so it can turn away from a wall it touches instead of freezing.
pub fn wall_limited_move(world: &StaticWorld, m: &MoverState) -> (Real, Pose2) {
    if m.candidate == m.pose {
        return (1.0, m.pose);
    }
    let free = |p: &Pose2| !world.collides_rectangle(p, m.half_extents_m);
    let (frac, pose) = free_fraction(&m.pose, &m.candidate, free);
    if frac == 0.0 {
        let turn_only = Pose2::new(m.pose.x, m.pose.y, m.candidate.theta);
        let drive_only = Pose2::new(m.candidate.x, m.candidate.y, m.pose.theta);
        if free(&turn_only) {
            return (0.0, turn_only);
        }
        if free(&drive_only) {
            return (0.0, drive_only);
        }
    }
    (frac, pose)
}

/// Moves every robot from `pose` towards `candidate`, stopping each short of walls and other
/// robots, so that no two footprints and no footprint and wall ever overlap. Walls are checked
/// in parallel; robot-robot contacts are resolved in index order (each robot against the final
/// poses of lower indices and the start poses of higher ones), so the result does not depend
/// on the thread count.
pub fn move_robots(world: &StaticWorld, movers: &[MoverState]) -> Vec<MoveResult> {
    // First each robot against the walls alone, in parallel.
    let wall_limited: Vec<(Real, Pose2)> = movers
        .par_iter()
        .with_min_len(32)
        .map(|m| wall_limited_move(world, m))
        .collect();
    resolve_robot_contacts(world, movers, &wall_limited)
}

/// The second half of [`move_robots`]: from each robot's [`wall_limited_move`] (in
/// `wall_limited`, by index), the moves that also keep the robots apart.
pub fn resolve_robot_contacts(
    world: &StaticWorld,
    movers: &[MoverState],
    wall_limited: &[(Real, Pose2)],
) -> Vec<MoveResult> {
    let grid = PointGrid::new(movers.iter().map(|m| m.pose.translation()), ROBOT_BIN_M);
    let max_reach = movers
        .iter()
        .map(|m| m.half_extents_m.length())
        .fold(0.0, Real::max);
    let reach_of = |m: &MoverState| m.half_extents_m.length() + max_reach + 0.5;
    // A robot whose target stays clear of each neighbour wherever on its path (from its start
    // to its own wall-limited target) that neighbour ends up needs nothing from the others:
    // its result is the same whatever order they move in, so it is settled here, in parallel
    // (by the circumscribed circles, with a millimetre to spare for rounding; a robot with no
    // neighbour at all is settled too). The rest move one by one below, in index order, each
    // seeing the robots before it where they ended up.
    let settled: Vec<bool> = wall_limited
        .par_iter()
        .with_min_len(32)
        .enumerate()
        .map(|(i, &(_, target))| {
            let m = &movers[i];
            let reach_m = m.half_extents_m.length();
            let mut clear = true;
            grid.for_each_near_unsorted(target.translation(), reach_of(m), |j| {
                let j = j as usize;
                if j != i && clear {
                    let path = Segment::new(
                        movers[j].pose.translation(),
                        wall_limited[j].1.translation(),
                    );
                    let apart_m = reach_m + movers[j].half_extents_m.length() + 2e-3;
                    clear = path.distance_to(target.translation()) > apart_m;
                }
            });
            clear
        })
        .collect();
    let mut results: Vec<MoveResult> = wall_limited
        .iter()
        .map(|&(frac, pose)| MoveResult {
            pose,
            completed: frac >= 1.0,
            by_wall: frac < 1.0,
        })
        .collect();
    let mut neighbours = Vec::new();
    let mut others: Vec<(Pose2, Vec2)> = Vec::new();
    for (i, m) in movers.iter().enumerate() {
        if settled[i] {
            continue;
        }
        let (frac, target) = wall_limited[i];
        neighbours.clear();
        grid.for_each_near_unsorted(target.translation(), reach_of(m), |j| {
            if j as usize != i {
                neighbours.push(j);
            }
        });
        neighbours.sort_unstable();
        others.clear();
        others.extend(neighbours.iter().map(|&j| {
            let j = j as usize;
            let pose = if j < i {
                results[j].pose
            } else {
                movers[j].pose
            };
            (pose, movers[j].half_extents_m)
        }));
        let reach_m = m.half_extents_m.length();
        let clear = |p: &Pose2| {
            others.iter().all(|(q, h)| {
                // Apart by more than the circumscribed circles (plus a millimetre, far beyond
                // parry's rounding): no overlap, no SAT needed.
                let apart_m = reach_m + h.length() + 1e-3;
                (p.translation() - q.translation()).length_squared() > apart_m * apart_m
                    || !rectangles_overlap(p, m.half_extents_m, q, *h)
            })
        };
        let (frac2, pose) = if target == m.pose || clear(&target) {
            (1.0, target)
        } else {
            free_fraction(&m.pose, &target, |p| {
                clear(p) && !world.collides_rectangle(p, m.half_extents_m)
            })
        };
        results[i] = MoveResult {
            pose,
            completed: frac >= 1.0 && frac2 >= 1.0,
            by_wall: frac < 1.0,
        };
    }
    results
}

/// Applies the velocity commands: limits, integration, collisions (the `Integrate` phase).
pub fn integrate_motion(
    clock: Res<SimClock>,
    world: Res<WorldGeometry>,
    mut robots: Query<(
        &Robot,
        &Body,
        &VelocityCommand,
        &mut BodyVelocity,
        &mut GroundTruthPose,
        &mut MotionStatus,
    )>,
) {
    let dt = clock.dt_secs as Real;
    let mut rows = crate::rows::gather(robots.iter_mut());
    rows.sort_by_key(|r| r.0.index);
    // The limited velocities and the moves against the walls in one parallel pass (each
    // fork-join costs the other threads' wake-up), then the contacts between robots.
    let (movers, wall_limited): (Vec<MoverState>, Vec<(Real, Pose2)>) = rows
        .par_iter()
        .with_min_len(32)
        .map(|(_, body, cmd, vel, pose, _)| {
            let velocity = limit_velocity(&body.0, **vel, **cmd, dt);
            let mover = MoverState {
                pose: pose.0,
                half_extents_m: body.0.half_extents_m(),
                velocity,
                candidate: integrate_pose(&pose.0, velocity.v_mps, velocity.omega_rps, dt),
            };
            (mover, wall_limited_move(&world.0, &mover))
        })
        .unzip();
    let results = resolve_robot_contacts(&world.0, &movers, &wall_limited);
    rows.par_iter_mut()
        .zip(movers.par_iter().zip(&results))
        .for_each(|((_, _, cmd, vel, pose, status), (mover, result))| {
            let moved = (result.pose.translation() - pose.0.translation()).length();
            status.distance_m += moved as f64;
            let wants_to_move = cmd.v_mps.abs() > 1e-6 || cmd.omega_rps.abs() > 1e-6;
            if result.completed {
                status.blocked = false;
                status.blocked_ticks = 0;
                **vel = mover.velocity;
            } else {
                if !status.blocked {
                    status.contacts += 1;
                    if result.by_wall {
                        status.wall_contacts += 1;
                    } else {
                        status.robot_contacts += 1;
                    }
                }
                status.blocked = wants_to_move;
                status.blocked_ticks += 1;
                **vel = BodyVelocity::default();
            }
            pose.0 = result.pose;
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use rove_engine::world::Segment;

    #[test]
    fn arc_integration_closes_a_circle() {
        let mut p = Pose2::IDENTITY;
        let steps = 400;
        let omega = 1.0;
        let dt = core::f32::consts::TAU / omega / steps as f32;
        for _ in 0..steps {
            p = integrate_pose(&p, 1.0, omega, dt);
        }
        assert!(
            p.translation().length() < 1e-3,
            "a full circle returns home: {p:?}"
        );
    }

    #[test]
    fn limits_clamp_speed_and_acceleration() {
        let m = RobotModel::default();
        let mut v = BodyVelocity::default();
        for _ in 0..100 {
            v = limit_velocity(
                &m,
                v,
                VelocityCommand {
                    v_mps: 5.0,
                    omega_rps: -9.0,
                },
                0.025,
            );
        }
        assert_eq!(v.v_mps, 1.0, "top speed");
        assert_eq!(v.omega_rps, -2.0, "top turn rate");
        let v1 = limit_velocity(
            &m,
            BodyVelocity::default(),
            VelocityCommand {
                v_mps: 1.0,
                omega_rps: 0.0,
            },
            0.1,
        );
        assert!((v1.v_mps - 0.15).abs() < 1e-6, "acceleration limit: {v1:?}");
    }

    #[test]
    fn robots_stop_at_walls_and_each_other() {
        let world = StaticWorld::new(vec![Segment::new(
            Vec2::new(1.0, -5.0),
            Vec2::new(1.0, 5.0),
        )]);
        let half = RobotModel::default().half_extents_m();
        let a = MoverState {
            pose: Pose2::new(0.4, 0.0, 0.0),
            half_extents_m: half,
            velocity: BodyVelocity {
                v_mps: 1.0,
                omega_rps: 0.0,
            },
            candidate: Pose2::new(0.6, 0.0, 0.0),
        };
        // b drives into a's start from below, a stays put (blocked by the wall).
        let b = MoverState {
            pose: Pose2::new(0.0, -1.5, 0.0),
            half_extents_m: half,
            velocity: a.velocity,
            candidate: Pose2::new(0.0, -0.2, 0.0),
        };
        let r = move_robots(&world, &[a, b]);
        assert!(!r[0].completed, "the wall stops a");
        assert!(!world.collides_rectangle(&r[0].pose, half));
        assert!(!r[1].completed, "a stops b");
        assert!(
            !rectangles_overlap(&r[0].pose, half, &r[1].pose, half),
            "{r:?}"
        );
        assert!(r[1].pose.y > -1.5, "b moved part of the way: {r:?}");
    }

    /// The robot-robot pass without the parallel shortcuts (lone and clear robots): every robot in
    /// index order against every other (brute force), after the same wall pass.
    fn move_robots_one_by_one(world: &StaticWorld, movers: &[MoverState]) -> Vec<MoveResult> {
        let mut results: Vec<MoveResult> = Vec::new();
        for (i, m) in movers.iter().enumerate() {
            let free = |p: &Pose2| !world.collides_rectangle(p, m.half_extents_m);
            let (frac, target) = wall_limited_move(world, m);
            let others: Vec<(Pose2, Vec2)> = (0..movers.len())
                .filter(|&j| j != i)
                .map(|j| {
                    let pose = if j < i {
                        results[j].pose
                    } else {
                        movers[j].pose
                    };
                    (pose, movers[j].half_extents_m)
                })
                .collect();
            let clear = |p: &Pose2| {
                others
                    .iter()
                    .all(|(q, h)| !rectangles_overlap(p, m.half_extents_m, q, *h))
            };
            let (frac2, pose) = if target == m.pose || clear(&target) {
                (1.0, target)
            } else {
                free_fraction(&m.pose, &target, |p| clear(p) && free(p))
            };
            results.push(MoveResult {
                pose,
                completed: frac >= 1.0 && frac2 >= 1.0,
                by_wall: frac < 1.0,
            });
        }
        results
    }

    #[test]
    fn robots_settled_in_parallel_move_as_one_by_one() {
        // A crowd in a walled room: some robots pushing into each other, most alone.
        let c = [(-12.0, -12.0), (12.0, -12.0), (12.0, 12.0), (-12.0, 12.0)];
        let world = StaticWorld::new(
            (0..4)
                .map(|i| {
                    let (a, b) = (c[i], c[(i + 1) % 4]);
                    Segment::new(Vec2::new(a.0, a.1), Vec2::new(b.0, b.1))
                })
                .collect(),
        );
        let half = RobotModel::default().half_extents_m();
        let mut rng = rove_engine::rng::RngStream::from_seed(5);
        let mut movers: Vec<MoverState> = Vec::new();
        while movers.len() < 150 {
            let pose = Pose2::new(
                rng.uniform_range(-11.0, 11.0) as Real,
                rng.uniform_range(-11.0, 11.0) as Real,
                rng.uniform_range(-3.1, 3.1) as Real,
            );
            let overlaps = movers
                .iter()
                .any(|m| rectangles_overlap(&m.pose, half, &pose, half));
            if overlaps || world.collides_rectangle(&pose, half) {
                continue;
            }
            // Long steps, so that neighbours run into each other.
            let step = rng.uniform_range(0.0, 0.25) as Real;
            let candidate = integrate_pose(&pose, step, rng.uniform_range(-1.0, 1.0) as Real, 1.0);
            movers.push(MoverState {
                pose,
                half_extents_m: half,
                velocity: BodyVelocity::default(),
                candidate,
            });
        }
        let fast = move_robots(&world, &movers);
        let reference = move_robots_one_by_one(&world, &movers);
        assert_eq!(fast, reference);
        let stopped = fast.iter().filter(|r| !r.completed).count();
        assert!(stopped > 0 && stopped < 40, "{stopped} robots stopped");
    }
}
