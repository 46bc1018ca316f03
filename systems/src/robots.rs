//! The robots of a run: the roster of every robot it has had, spawning one with its core
//! components, and free start poses for extra robots. Depends on the engine only; every
//! subsystem attaches its own per-robot state when a robot appears (observers on
//! `Add<Robot>`, registered by the subsystem's plugin), so a robot spawned by a script gets
//! the same SLAM and explorer as one from the scene file.

use bevy_ecs::prelude::*;
use rove_engine::components::*;
use rove_engine::grid::{Occupancy, OccupancyGrid};
use rove_engine::math::{Pose2, Vec2};
use rove_engine::rng::{RngStream, StreamPurpose};
use rove_engine::scan::LaserScan;
use rove_engine::scene::RobotSpec;
use rove_engine::world::{StaticWorld, rectangles_overlap};

/// Every robot a run has had, by index (spawned robots get the next index; removed robots keep
/// theirs, so indices are never reused and each robot's random streams stay its own).
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct RobotRoster {
    /// Names by robot index.
    pub names: Vec<String>,
}

/// Marker of robots whose pose estimate comes from something better than dead reckoning
/// (SLAM); the others estimate their pose from odometry alone.
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct HasPoseEstimator;

/// Spawns a robot with the next free index: its core components, its own random streams
/// (from the scene seed and that index) and its waypoint tour. The plugins' observers attach
/// the rest (SLAM, explorer) as the entity appears. Needs the [`RobotRoster`], [`SceneSeed`]
/// and [`SimClock`] resources.
pub fn spawn_robot(world: &mut World, spec: &RobotSpec) -> Entity {
    let seed = world.resource::<SceneSeed>().0;
    let dt_secs = world.resource::<SimClock>().dt_secs;
    let mut roster = world.resource_mut::<RobotRoster>();
    let index = roster.names.len() as u32;
    roster.names.push(spec.name.clone());
    let start = spec.start.to_pose();
    let tour = (!spec.waypoints.is_empty())
        .then(|| WaypointTour::new(spec.waypoints.iter().map(|p| Vec2::new(p.0, p.1)).collect()));
    let mut entity = world.spawn((
        Robot {
            index,
            name: spec.name.clone(),
        },
        GroundTruthPose(start),
        EstimatedPose(start),
        PreviousPose(start),
        BodyVelocity::default(),
        VelocityCommand::default(),
        Body(spec.model),
        Lidar::new(spec.lidar, dt_secs),
        LaserScan::default(),
        LidarHint::default(),
        Odometry {
            pose: start,
            noise: spec.odometry,
        },
        MotionStatus::default(),
        RobotRngs {
            lidar: RngStream::for_robot(seed, index, StreamPurpose::Lidar),
            odometry: RngStream::for_robot(seed, index, StreamPurpose::Odometry),
            behaviour: RngStream::for_robot(seed, index, StreamPurpose::Behaviour),
        },
    ));
    if let Some(tour) = tour {
        entity.insert(tour);
    }
    entity.id()
}

/// Free start poses for `count` extra robots near `anchor`: the clear cells of the reachable
/// free space in order of distance from it (deterministic), each clear of walls and of every
/// robot already placed by a margin.
pub fn extra_start_poses(
    world: &StaticWorld,
    free: &OccupancyGrid,
    placed: &[(Pose2, Vec2)],
    anchor: Pose2,
    half_extents_m: Vec2,
    count: usize,
) -> Vec<Pose2> {
    let g = free.geometry;
    let margin = Vec2::splat(0.25);
    let mut candidates: Vec<(u64, usize)> = (0..g.len())
        .filter(|&i| free.cells[i] == Occupancy::Free)
        .map(|i| {
            let (x, y) = g.coords(i);
            let d = (g.cell_center(x, y) - anchor.translation()).length();
            (((d * 1000.0) as u64), i)
        })
        .collect();
    candidates.sort_unstable();
    let mut placed: Vec<(Pose2, Vec2)> = placed.to_vec();
    let mut out = Vec::new();
    // Step through candidates coarsely: neighbouring cells are nearly the same pose.
    for (_, i) in candidates.into_iter().step_by(3) {
        if out.len() == count {
            break;
        }
        let (x, y) = g.coords(i);
        let c = g.cell_center(x, y);
        let pose = Pose2::new(c.x, c.y, anchor.theta);
        if world.collides_rectangle(&pose, half_extents_m + margin) {
            continue;
        }
        if placed
            .iter()
            .any(|(q, h)| rectangles_overlap(&pose, half_extents_m + margin, q, *h + margin))
        {
            continue;
        }
        placed.push((pose, half_extents_m));
        out.push(pose);
    }
    out
}
