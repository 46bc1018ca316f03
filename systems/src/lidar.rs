//! The LiDAR: every robot that fires this tick casts its beams against the walls and the other
//! robots' footprints (in parallel across robots), then adds Gaussian range noise.

use bevy_ecs::prelude::*;
use rayon::prelude::*;
use rove_engine::components::{
    Body, GroundTruthPose, Lidar, LidarHint, Robot, RobotRngs, SimClock, WorldGeometry,
};
use rove_engine::math::{Pose2, Real};
use rove_engine::scan::LaserScan;
use rove_engine::sim::{SimPlugin, SimSystems, Simulation};
use rove_engine::world::{BoxObstacle, BoxSet, Occluders, ScanHint, ScanScratch, cast_scan_hinted};

/// Reusable buffers of [`simulate_scan`], one per worker thread.
#[derive(Default, Debug)]
pub struct LidarScratch {
    /// The ray casting's buffers.
    pub cast: ScanScratch,
    /// One standard normal sample per beam.
    noise: Vec<Real>,
}

/// Simulates one scan: exact ranges from the geometry, then noise from the robot's own stream
/// (one sample per beam, returns or not, so that the noise of a beam does not depend on which
/// others returned). Ranges below `range_min_m` or beyond `range_max_m` become no-return
/// (`INFINITY`). `hint` is what this LiDAR's previous scan swept (see [`ScanHint`]).
pub fn simulate_scan(
    occluders: Occluders<'_>,
    pose: &Pose2,
    lidar: &Lidar,
    rng: &mut rove_engine::rng::RngStream,
    scratch: &mut LidarScratch,
    hint: &mut ScanHint,
    scan: &mut LaserScan,
) {
    cast_scan_hinted(
        occluders,
        pose,
        &lidar.pattern,
        lidar.spec.range_max_m,
        &mut scratch.cast,
        Some(hint),
        &mut scan.ranges_m,
    );
    let noise = &mut scratch.noise;
    noise.resize(scan.ranges_m.len(), 0.0);
    rng.fill_normals_f32(noise);
    let (std_m, min_m, max_m) = (
        lidar.spec.noise_std_m,
        lidar.spec.range_min_m,
        lidar.spec.range_max_m,
    );
    // Branch-free, so that it vectorises: a no-return stays infinite (and fails `< max_m`).
    for (r, z) in scan.ranges_m.iter_mut().zip(noise.iter()) {
        let noisy = *r + z * std_m;
        *r = if noisy >= min_m && noisy < max_m {
            noisy
        } else {
            Real::INFINITY
        };
    }
    scan.angle_min_rad = lidar.pattern.angle_min_rad;
    scan.angle_increment_rad = lidar.pattern.angle_increment_rad;
    scan.range_min_m = lidar.spec.range_min_m;
    scan.range_max_m = lidar.spec.range_max_m;
}

/// The robots' footprints at their true poses, in the order given, for the ray casting of
/// LiDARs that reach no farther than `range_m` (see [`BoxSet::for_range`]).
pub fn robot_footprints<'a>(
    robots: impl Iterator<Item = (&'a GroundTruthPose, &'a Body)>,
    range_m: Real,
) -> BoxSet {
    BoxSet::for_range(
        robots
            .map(|(pose, body)| BoxObstacle {
                pose: pose.0,
                half_extents_m: body.0.half_extents_m(),
            })
            .collect(),
        range_m,
    )
}

/// The longest range of the LiDARs in `lidars`, metres (0 without any).
pub fn longest_range_m<'a>(lidars: impl Iterator<Item = &'a Lidar>) -> Real {
    lidars.map(|l| l.spec.range_max_m).fold(0.0, Real::max)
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
        &mut LidarHint,
        &mut RobotRngs,
    )>,
) {
    let tick = clock.tick;
    let fires = |lidar: &Lidar| tick.is_multiple_of(lidar.period_ticks as u64);
    if !robots.iter().any(|r| fires(r.3)) {
        return;
    }
    let mut rows = crate::rows::gather(robots.iter_mut());
    rows.sort_by_key(|r| r.0.index);
    let range_m = longest_range_m(rows.iter().map(|r| r.3));
    let footprints = robot_footprints(rows.iter().map(|r| (r.1, r.2)), range_m);
    let stamp = clock.time_secs();
    rows.par_iter_mut()
        .enumerate()
        .for_each(|(i, (_, pose, _, lidar, scan, hint, rngs))| {
            if !fires(lidar) {
                return;
            }
            SCRATCH.with_borrow_mut(|scratch| {
                let occluders = Occluders {
                    walls: &world.0,
                    boxes: &footprints,
                    skip_box: Some(i),
                };
                simulate_scan(
                    occluders,
                    &pose.0,
                    lidar,
                    &mut rngs.lidar,
                    scratch,
                    &mut hint.0,
                    scan,
                )
            });
            scan.stamp_secs = stamp;
            scan.stamp_tick = Some(tick);
        });
}

/// The systems of the LiDAR plugin.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LidarSystems {
    /// `cast_lidar_rays` (`Sense`).
    Cast,
}

/// The simulated LiDAR of every robot.
#[derive(Clone, Copy, Debug, Default)]
pub struct LidarPlugin;

impl SimPlugin for LidarPlugin {
    fn build(self, sim: &mut Simulation) {
        sim.add_systems(
            cast_lidar_rays
                .in_set(LidarSystems::Cast)
                .in_set(SimSystems::Sense),
        );
    }
}

thread_local! {
    /// Each worker thread's ray casting buffers, kept from scan to scan (rayon's
    /// `for_each_init` would make new ones for every split of the work).
    static SCRATCH: std::cell::RefCell<LidarScratch> = std::cell::RefCell::default();
}

#[cfg(test)]
mod tests {
    use super::*;
    use rove_engine::math::Vec2;
    use rove_engine::rng::RngStream;
    use rove_engine::scene::LidarSpec;
    use rove_engine::world::{Segment, StaticWorld};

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
        let half_extents_m = Vec2::new(0.5, 0.3);
        let robots = BoxSet::new(vec![
            BoxObstacle {
                pose: Pose2::IDENTITY,
                half_extents_m,
            },
            BoxObstacle {
                pose: Pose2::new(2.0, 0.0, 0.0),
                half_extents_m,
            },
        ]);
        let mut scan = LaserScan::default();
        let mut rng = RngStream::from_seed(3);
        let occluders = Occluders {
            walls: &world,
            boxes: &robots,
            skip_box: Some(0),
        };
        simulate_scan(
            occluders,
            &Pose2::IDENTITY,
            &lidar,
            &mut rng,
            &mut LidarScratch::default(),
            &mut ScanHint::default(),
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
