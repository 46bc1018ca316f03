//! The LiDAR: every robot that fires this tick casts its beams against the walls and the other
//! robots' footprints (in parallel across robots), then adds Gaussian range noise.

use bevy_ecs::prelude::*;
use rayon::prelude::*;
use rove_engine::components::{
    Body, GroundTruthPose, Lidar, Robot, RobotRngs, SimClock, WorldGeometry,
};
use rove_engine::math::{Pose2, Real, Vec2};
use rove_engine::scan::LaserScan;
use rove_engine::world::{ScanScratch, Segment, StaticWorld, cast_scan, rectangle_segments};
use std::collections::HashMap;

/// Side of the bins used to find robots near a sensor, metres.
const BIN_M: Real = 4.0;

/// Every robot's footprint this tick, binned for range queries.
pub struct RobotObstacles {
    footprints: Vec<(Pose2, Vec2)>,
    bins: HashMap<(i32, i32), Vec<u32>>,
}

impl RobotObstacles {
    /// Bins the footprints (pose, half extents), indexed by robot order.
    pub fn new(footprints: Vec<(Pose2, Vec2)>) -> Self {
        let mut bins: HashMap<(i32, i32), Vec<u32>> = HashMap::new();
        for (i, (p, _)) in footprints.iter().enumerate() {
            bins.entry(bin_of(p.translation()))
                .or_default()
                .push(i as u32);
        }
        Self { footprints, bins }
    }

    /// The edges of every footprint except `skip` that may lie within `range_m` of `center`.
    pub fn segments_near(&self, center: Vec2, range_m: Real, skip: usize, out: &mut Vec<Segment>) {
        out.clear();
        let reach = range_m + 1.0;
        let lo = bin_of(center - Vec2::splat(reach));
        let hi = bin_of(center + Vec2::splat(reach));
        let mut ids: Vec<u32> = Vec::new();
        if ((hi.0 - lo.0 + 1) as usize) * ((hi.1 - lo.1 + 1) as usize) > self.bins.len() {
            ids.extend(0..self.footprints.len() as u32);
        } else {
            for bx in lo.0..=hi.0 {
                for by in lo.1..=hi.1 {
                    if let Some(list) = self.bins.get(&(bx, by)) {
                        ids.extend_from_slice(list);
                    }
                }
            }
            ids.sort_unstable();
        }
        for j in ids {
            let (pose, half) = self.footprints[j as usize];
            if j as usize == skip
                || (pose.translation() - center).length() > range_m + half.length()
            {
                continue;
            }
            out.extend(rectangle_segments(&pose, half));
        }
    }
}

fn bin_of(p: Vec2) -> (i32, i32) {
    ((p.x / BIN_M).floor() as i32, (p.y / BIN_M).floor() as i32)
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
    for r in scan.ranges_m.iter_mut() {
        if r.is_finite() {
            let noisy = *r + (rng.normal() * noise) as Real;
            *r = if noisy < lidar.spec.range_min_m || noisy >= lidar.spec.range_max_m {
                Real::INFINITY
            } else {
                noisy
            };
        }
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
    let mut rows: Vec<_> = robots.iter_mut().collect();
    rows.sort_by_key(|r| r.0.index);
    let obstacles = RobotObstacles::new(
        rows.iter()
            .map(|r| (r.1.0, r.2.0.half_extents_m()))
            .collect(),
    );
    let tick = clock.tick;
    let stamp = clock.time_secs();
    rows.par_iter_mut().enumerate().for_each_init(
        || (ScanScratch::default(), Vec::new()),
        |(scratch, others), (i, (_, pose, _, lidar, scan, rngs))| {
            if !tick.is_multiple_of(lidar.period_ticks as u64) {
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
        assert_eq!(others.len(), 4, "one other robot, four edges");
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
