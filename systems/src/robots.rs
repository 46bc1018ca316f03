//! The robots of a run: the roster of every robot it has had, spawning one with its core
//! components, and free start poses for extra robots. Depends on the engine only; every
//! subsystem attaches its own per-robot state when a robot appears (observers on
//! `Add<Robot>`, registered by the subsystem's plugin), so a robot spawned by a script gets
//! the same SLAM and explorer as one from the scene file.

use bevy_ecs::prelude::*;
use rove_engine::components::*;
use rove_engine::grid::{Occupancy, OccupancyGrid};
use rove_engine::math::{Pose2, Real, Vec2};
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

/// Present when the robots do not know where their teammates started (`slam: (known_starts:
/// false)`): each robot's odometry, estimate and map then start at the identity of its own frame.
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct UnknownStarts;

/// Where a robot's own map frame lies in the world: its true start pose. Ground truth, for
/// scoring only (the trajectory log, the coverage and the alignment error); nothing that
/// estimates or plans reads it. Only robots of a run with [`UnknownStarts`] have it (with known
/// starts the map frame is the world frame).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct TrueMapFrame {
    /// The world from the robot's map frame.
    pub world_from_map: Pose2,
}

/// `pose` of a robot's map frame in the world: through its [`TrueMapFrame`] when it has one
/// (scoring only), else the pose itself.
pub fn in_world(frame: Option<&TrueMapFrame>, pose: Pose2) -> Pose2 {
    match frame {
        Some(f) => f.world_from_map.compose(&pose),
        None => pose,
    }
}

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
    let unknown_starts = world.contains_resource::<UnknownStarts>();
    // With unknown starts the robot's own frame starts at its start pose.
    let believed_start = if unknown_starts {
        Pose2::IDENTITY
    } else {
        start
    };
    let tour = (!spec.waypoints.is_empty())
        .then(|| WaypointTour::new(spec.waypoints.iter().map(|p| Vec2::new(p.0, p.1)).collect()));
    let mut entity = world.spawn((
        Robot {
            index,
            name: spec.name.clone(),
        },
        GroundTruthPose(start),
        EstimatedPose(believed_start),
        PreviousPose(start),
        BodyVelocity::default(),
        VelocityCommand::default(),
        Body(spec.model),
        Lidar::new(spec.lidar, dt_secs),
        LaserScan::default(),
        LidarHint::default(),
        Odometry {
            pose: believed_start,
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
    if unknown_starts {
        entity.insert(TrueMapFrame {
            world_from_map: start,
        });
    }
    entity.id()
}

/// Free start poses for `count` extra robots at uniformly random places of the reachable free
/// space (cells of `free`) with uniformly random headings, drawn from the scene-level placement
/// stream of `seed`: each clear of walls and of every robot already placed by a margin. The
/// same seed gives the same poses. Stops short when `count` poses cannot be found in a bounded
/// number of draws (about 200 per pose), so an overfull scene is an error, never a hang.
pub fn random_start_poses(
    world: &StaticWorld,
    free: &OccupancyGrid,
    placed: &[(Pose2, Vec2)],
    seed: u64,
    half_extents_m: Vec2,
    count: usize,
) -> Vec<Pose2> {
    let g = free.geometry;
    let cells: Vec<u32> = (0..g.len() as u32)
        .filter(|&i| free.cells[i as usize] == Occupancy::Free)
        .collect();
    if cells.is_empty() {
        return Vec::new();
    }
    let margin = Vec2::splat(0.05);
    // Robots already placed, hashed by the cell of a grid as wide as the largest footprint's
    // circumscribed circle (with margins), so each draw checks only the nine cells around it.
    let reach = placed
        .iter()
        .map(|(_, h)| (*h + margin).length())
        .fold((half_extents_m + margin).length(), Real::max);
    let bucket_m = 2.0 * reach;
    let key = |p: Vec2| {
        (
            (p.x / bucket_m).floor() as i64,
            (p.y / bucket_m).floor() as i64,
        )
    };
    let mut buckets: std::collections::HashMap<(i64, i64), Vec<(Pose2, Vec2)>> =
        std::collections::HashMap::new();
    for &(pose, half) in placed {
        buckets
            .entry(key(pose.translation()))
            .or_default()
            .push((pose, half));
    }
    let mut rng = RngStream::for_robot(seed, u32::MAX, StreamPurpose::Placement);
    let mut out = Vec::with_capacity(count);
    let mut draws_left = count.saturating_mul(200).max(1000);
    while out.len() < count && draws_left > 0 {
        draws_left -= 1;
        let i = cells[(rng.uniform() * cells.len() as f64) as usize % cells.len()] as usize;
        let (x, y) = g.coords(i);
        // Anywhere in the cell, facing anywhere.
        let corner = g.cell_center(x, y) - Vec2::splat(0.5 * g.cell_m);
        let at = corner + Vec2::new(rng.uniform() as Real, rng.uniform() as Real) * g.cell_m;
        let theta = (rng.uniform_range(-std::f64::consts::PI, std::f64::consts::PI)) as Real;
        let pose = Pose2::new(at.x, at.y, theta);
        if world.collides_rectangle(&pose, half_extents_m + margin) {
            continue;
        }
        let (kx, ky) = key(at);
        let clash = (kx - 1..=kx + 1)
            .flat_map(|bx| (ky - 1..=ky + 1).map(move |by| (bx, by)))
            .filter_map(|k| buckets.get(&k))
            .flatten()
            .any(|(q, h)| rectangles_overlap(&pose, half_extents_m + margin, q, *h + margin));
        if clash {
            continue;
        }
        buckets
            .entry((kx, ky))
            .or_default()
            .push((pose, half_extents_m));
        out.push(pose);
    }
    out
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
