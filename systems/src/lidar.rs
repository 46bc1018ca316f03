//! The LiDAR: every robot that fires this tick casts its beams against the walls and the other
//! robots' footprints (in parallel across robots), then adds Gaussian range noise.

use bevy_ecs::prelude::*;
use rayon::prelude::*;
use rove_engine::components::{
    Body, GroundTruthPose, Lidar, Robot, RobotRngs, SimClock, WorldGeometry,
};
use rove_engine::math::{Pose2, Real, Vec2};
use rove_engine::scan::LaserScan;
use rove_engine::spatial::PointGrid;
use rove_engine::world::{ScanScratch, Segment, StaticWorld, cast_scan, rectangle_segments};

/// Side of the bins used to find robots near a sensor, metres.
const BIN_M: Real = 4.0;

/// Every robot's footprint this tick, binned for range queries.
pub struct RobotObstacles {
    footprints: Vec<(Pose2, Vec2)>,
    grid: PointGrid,
    /// The largest half diagonal of any footprint, metres.
    max_reach_m: Real,
}

impl RobotObstacles {
    /// Bins the footprints (pose, half extents), indexed by robot order.
    pub fn new(footprints: Vec<(Pose2, Vec2)>) -> Self {
        let grid = PointGrid::new(footprints.iter().map(|(p, _)| p.translation()), BIN_M);
        let max_reach_m = footprints
            .iter()
            .map(|(_, h)| h.length())
            .fold(0.0, Real::max);
        Self {
            footprints,
            grid,
            max_reach_m,
        }
    }

    /// The edges of every footprint except `skip` that may lie within `range_m` of `center`
    /// and face it (seen from outside a rectangle, its far edges are always hidden by its near
    /// ones, so they are left out).
    pub fn segments_near(&self, center: Vec2, range_m: Real, skip: usize, out: &mut Vec<Segment>) {
        out.clear();
        self.grid
            .for_each_near_unsorted(center, range_m + self.max_reach_m, |j| {
                let (pose, half) = self.footprints[j as usize];
                if j as usize == skip
                    || (pose.translation() - center).length() > range_m + half.length()
                {
                    return;
                }
                // The rectangle's edges run counter-clockwise: an edge faces the sensor when
                // the sensor lies on its right (outer) side.
                out.extend(
                    rectangle_segments(&pose, half)
                        .into_iter()
                        .filter(|s| (s.a - center).perp_dot(s.b - center) < 0.0),
                );
            });
    }
}

/// Simulates one scan: exact ranges from the geometry, then noise from the robot's own stream.
/// Ranges below `range_min_m` or beyond `range_max_m` become no-return (`INFINITY`).
pub fn simulate_scan(
    world: &StaticWorld,
    others: &[Segment],
    pose: &Pose2,
    lidar: &Lidar,
    rng: &mut rove_engine::rng::RngStream,
    scratch: &mut ScanScratch,
    scan: &mut LaserScan,
) {
    cast_scan(
        world,
        others,
        pose,
        &lidar.pattern,
        lidar.spec.range_max_m,
        scratch,
        &mut scan.ranges_m,
    );
    let noise = lidar.spec.noise_std_m as f64;
    let returns = scan.ranges_m.iter_mut().filter(|r| r.is_finite());
    for (r, z) in returns.zip(rng.normals()) {
        let noisy = *r + (z * noise) as Real;
        *r = if noisy < lidar.spec.range_min_m || noisy >= lidar.spec.range_max_m {
            Real::INFINITY
        } else {
            noisy
        };
    }
    scan.angle_min_rad = lidar.pattern.angle_min_rad;
    scan.angle_increment_rad = lidar.pattern.angle_increment_rad;
    scan.range_min_m = lidar.spec.range_min_m;
    scan.range_max_m = lidar.spec.range_max_m;
}

/// Casts the scans of every robot whose LiDAR fires this tick (the `Sense` phase).
pub fn cast_lidar_rays(
    clock: Res<SimClock>,
    world: Res<WorldGeometry>,
    mut robots: Query<(
        &Robot,
        &GroundTruthPose,
        &Body,
        &Lidar,
        &mut LaserScan,
        &mut RobotRngs,
    )>,
) {
    let tick = clock.tick;
    let fires = |lidar: &Lidar| tick.is_multiple_of(lidar.period_ticks as u64);
    if !robots.iter().any(|r| fires(r.3)) {
        return;
    }
    let mut rows: Vec<_> = robots.iter_mut().collect();
    rows.sort_by_key(|r| r.0.index);
    let obstacles = RobotObstacles::new(
        rows.iter()
            .map(|r| (r.1.0, r.2.0.half_extents_m()))
            .collect(),
    );
    let stamp = clock.time_secs();
    rows.par_iter_mut().enumerate().for_each_init(
        || (ScanScratch::default(), Vec::new()),
        |(scratch, others), (i, (_, pose, _, lidar, scan, rngs))| {
            if !fires(lidar) {
                return;
            }
            obstacles.segments_near(pose.0.translation(), lidar.spec.range_max_m, i, others);
            simulate_scan(
                &world.0,
                others,
                &pose.0,
                lidar,
                &mut rngs.lidar,
                scratch,
                scan,
            );
            scan.stamp_secs = stamp;
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use rove_engine::rng::RngStream;
    use rove_engine::scene::LidarSpec;

    #[test]
    fn other_robots_are_seen_and_noise_is_bounded() {
        let world = StaticWorld::new(vec![Segment::new(
            Vec2::new(5.0, -5.0),
            Vec2::new(5.0, 5.0),
        )]);
        let spec = LidarSpec {
            angle_min_deg: -30.0,
            angle_max_deg: 30.0,
            beams: 21,
            ..LidarSpec::default()
        };
        let lidar = Lidar::new(spec, 0.025);
        let half = Vec2::new(0.5, 0.3);
        let obstacles = RobotObstacles::new(vec![
            (Pose2::IDENTITY, half),
            (Pose2::new(2.0, 0.0, 0.0), half),
        ]);
        let mut others = Vec::new();
        obstacles.segments_near(Vec2::ZERO, 30.0, 0, &mut others);
        assert_eq!(
            others.len(),
            1,
            "one other robot, the one edge that faces the sensor"
        );
        let mut scan = LaserScan::default();
        let mut rng = RngStream::from_seed(3);
        simulate_scan(
            &world,
            &others,
            &Pose2::IDENTITY,
            &lidar,
            &mut rng,
            &mut ScanScratch::default(),
            &mut scan,
        );
        assert!(
            (scan.ranges_m[10] - 1.5).abs() < 0.05,
            "centre beam hits the other robot's back: {}",
            scan.ranges_m[10]
        );
        assert!(
            (scan.ranges_m[0] - 5.0 / (30f32).to_radians().cos()).abs() < 0.05,
            "edge beam hits the wall"
        );
        assert_eq!(scan.ranges_m.len(), 21);
    }
}
