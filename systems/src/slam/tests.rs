//! Tests of the orchestrator: a synthetic room with noisy odometry, and robustness against bad
//! input.

use super::synthetic::SegmentWorld;
use super::*;
use core::f32::consts::PI;

/// A tiny deterministic generator (xorshift64*), so the tests need no dependency.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40) as f32) / (1u64 << 24) as f32
    }

    /// Roughly normal, mean 0, std `sigma` (sum of six uniforms, variance 1/2).
    fn normal(&mut self, sigma: f32) -> f32 {
        let s: f32 = (0..6).map(|_| self.uniform()).sum::<f32>() - 3.0;
        s * sigma / core::f32::consts::FRAC_1_SQRT_2
    }
}

/// A loop through the room around the free-standing wall, with turns on the spot.
fn ground_truth_path() -> Vec<Pose2> {
    let mut poses = Vec::new();
    let waypoints = [
        (-6.0, -4.0),
        (5.5, -4.0),
        (8.0, -1.0),
        (8.5, 0.5),
        (0.0, 0.5),
        (-0.5, 4.5),
        (-7.5, 4.0),
        (-8.5, -3.0),
        (-6.0, -4.0),
    ];
    let step_m = 0.08;
    for pair in waypoints.windows(2) {
        let (a, b) = (
            Vec2::new(pair[0].0, pair[0].1),
            Vec2::new(pair[1].0, pair[1].1),
        );
        let heading = (b - a).to_angle();
        let steps = ((b - a).length() / step_m) as usize;
        // Turn on the spot first.
        if let Some(last) = poses.last().copied() {
            let last: Pose2 = last;
            let turn = wrap_angle(heading - last.theta);
            let turn_steps = (turn.abs() / 0.08).ceil() as usize;
            for k in 1..=turn_steps {
                poses.push(Pose2::new(
                    last.x,
                    last.y,
                    last.theta + turn * k as f32 / turn_steps as f32,
                ));
            }
        }
        for k in 0..steps {
            let p = a + (b - a) * (k as f32 / steps as f32);
            poses.push(Pose2::new(p.x, p.y, heading));
        }
    }
    poses
}

fn scan_at(world: &SegmentWorld, pose: &Pose2, rng: &mut Rng) -> LaserScan {
    let mut scan = world.scan(pose, 541, -0.75 * PI, 1.5 * PI, 30.0);
    for r in &mut scan.ranges_m {
        if r.is_finite() {
            *r += rng.normal(0.01);
        }
    }
    scan
}

#[test]
fn synthetic_room_tracks_pose_with_noisy_odometry() {
    let world = SegmentWorld::indoor();
    let truth = ground_truth_path();
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let mut slam = HectorSlam::new(HectorConfig::default()).expect("default config is valid");
    // Odometry: true motion with noise and a systematic turn bias, integrated.
    let mut odom = truth[0];
    let mut worst_slam = 0.0f32;
    let mut worst_odom = 0.0f32;
    for (i, pose) in truth.iter().enumerate() {
        if i > 0 {
            let d = truth[i - 1].between(pose);
            let noisy = Pose2::new(
                d.x * (1.0 + 0.05) + rng.normal(0.01),
                d.y + rng.normal(0.01),
                d.theta * 1.05 + 0.004 + rng.normal(0.01),
            );
            odom = odom.compose(&noisy);
        }
        let update = slam.update(&scan_at(&world, pose, &mut rng), Some(odom));
        // The map frame starts at the first odometry pose, which equals the first true pose.
        let error = (update.pose.translation() - pose.translation()).length();
        worst_slam = worst_slam.max(error);
        worst_odom = worst_odom.max((odom.translation() - pose.translation()).length());
        let angle_error = wrap_angle(update.pose.theta - pose.theta).abs();
        assert!(
            error < 0.15 && angle_error < 0.05,
            "scan {i}: SLAM error {error:.3} m / {angle_error:.3} rad ({:?}), true {pose:?}, got {:?}",
            update.status,
            update.pose
        );
    }
    assert!(
        worst_odom > 1.0,
        "the test's odometry must drift to be meaningful: {worst_odom}"
    );
    println!("worst SLAM error {worst_slam:.3} m, worst odometry error {worst_odom:.3} m");
    let map = slam.to_occupancy_grid(0.5, 0.5).expect("a map after scans");
    let (free, occupied, _) = map.counts();
    assert!(
        free > 10_000 && occupied > 1_000,
        "map has content: free {free}, occupied {occupied}"
    );
}

#[test]
fn pure_hector_without_odometry_tracks_slow_motion() {
    let world = SegmentWorld::indoor();
    let truth = ground_truth_path();
    let mut rng = Rng(7);
    let config = HectorConfig {
        use_odometry_guess: false,
        ..HectorConfig::default()
    };
    let mut slam = HectorSlam::new(config).expect("valid config");
    // Without odometry the map frame starts at the identity: compare relative to the first pose.
    for (i, pose) in truth.iter().take(300).enumerate() {
        let update = slam.update(&scan_at(&world, pose, &mut rng), None);
        let expected = truth[0].between(pose);
        let error = (update.pose.translation() - expected.translation()).length();
        assert!(error < 0.15, "scan {i}: {error} m ({:?})", update.status);
    }
}

#[test]
fn bad_input_never_panics() {
    let world = SegmentWorld::indoor();
    let mut rng = Rng(99);
    let config = HectorConfig {
        max_map_side_cells: 1024,
        initial_map_size_m: 10.0,
        ..HectorConfig::default()
    };
    let mut slam = HectorSlam::new(config).expect("valid config");
    let good = scan_at(&world, &Pose2::new(0.0, 0.0, 0.0), &mut rng);
    slam.update(&good, Some(Pose2::IDENTITY));
    let mut weird = good.clone();
    for (i, r) in weird.ranges_m.iter_mut().enumerate() {
        *r = match i % 6 {
            0 => f32::NAN,
            1 => -1.0,
            2 => f32::NEG_INFINITY,
            3 => 1e30,
            4 => f32::MAX,
            _ => *r,
        };
    }
    let odoms = [
        Some(Pose2::new(f32::NAN, 0.0, 0.0)),
        Some(Pose2::new(1e30, -1e30, 0.0)),
        Some(Pose2::new(0.1, 0.0, f32::INFINITY)),
        None,
        Some(Pose2::new(5e5, 5e5, 1.0)),
        Some(Pose2::new(-5e5, 5e5, 1.0)),
        Some(Pose2::new(0.0, 0.0, 0.0)),
    ];
    for odom in odoms {
        for scan in [&good, &weird] {
            let update = slam.update(scan, odom);
            assert!(update.pose.is_finite(), "pose stays finite: {update:?}");
        }
    }
    let mut nan_angles = good.clone();
    nan_angles.angle_min_rad = f32::NAN;
    assert_eq!(
        slam.update(&nan_angles, None).status,
        MatchStatus::InvalidInput
    );
    let empty = LaserScan {
        ranges_m: Vec::new(),
        ..good.clone()
    };
    assert_eq!(slam.update(&empty, None).status, MatchStatus::TooFewPoints);
    let map = slam.map().expect("map exists");
    assert!(map.finest().geometry().width <= 1024 && map.finest().geometry().height <= 1024);
}

#[test]
fn driving_off_the_map_grows_it_then_clips() {
    let world = SegmentWorld::indoor();
    let mut rng = Rng(3);
    let config = HectorConfig {
        initial_map_size_m: 8.0,
        max_map_side_cells: 2048,
        ..HectorConfig::default()
    };
    let mut slam = HectorSlam::new(config).expect("valid config");
    let scan = scan_at(&world, &Pose2::new(0.0, 0.0, 0.3), &mut rng);
    // Odometry claims a straight run of 2 m per scan for 200 m: the map grows to its limit, then
    // scans beyond it are clipped.
    for k in 0..100 {
        let update = slam.update(&scan, Some(Pose2::new(2.0 * k as f32, 0.5 * k as f32, 0.3)));
        assert!(update.pose.is_finite());
    }
    let g = *slam.map().expect("map").finest().geometry();
    assert!(
        g.width <= 2048 && g.height <= 2048 && g.width > 160,
        "grew within the limit: {g:?}"
    );
}

#[test]
fn slam_is_send() {
    fn assert_send<T: Send + Sync>() {}
    assert_send::<HectorSlam>();
}

/// A featureless corridor: across it the scan fixes the pose; along it only odometry can. The
/// grid still holds some false information along the walls (grazing beams hit them sparsely, so
/// the mapped walls are dotted), which makes hector "stick" at first; once the Hessian shows the
/// weak direction (ratio below `degenerate_eigen_ratio`) the update is flagged degenerate and
/// follows the odometry along the corridor.
#[test]
fn featureless_corridor_is_reported_degenerate_and_follows_odometry_along_it() {
    let mut world = SegmentWorld::default();
    world
        .segments
        .push((Vec2::new(-200.0, -1.525), Vec2::new(200.0, -1.525)));
    world
        .segments
        .push((Vec2::new(-200.0, 1.525), Vec2::new(200.0, 1.525)));
    let mut rng = Rng(11);
    let config = HectorConfig {
        range_max_m: 8.0,
        ..HectorConfig::default()
    };
    let mut slam = HectorSlam::new(config).expect("valid config");
    let mut degenerate = 0;
    let steps = 150;
    let mut previous: Option<(Pose2, Pose2)> = None;
    for k in 0..steps {
        let truth = Pose2::new(0.1 * k as f32, 0.2 * (k as f32 * 0.05).sin(), 0.0);
        // Odometry overestimates the distance by 5 % but is otherwise right.
        let odom = Pose2::new(truth.x * 1.05, truth.y, 0.0);
        let update = slam.update(&scan_at(&world, &truth, &mut rng), Some(odom));
        assert!(
            (update.pose.y - truth.y).abs() < 0.1,
            "scan {k}: lateral error {:?} vs {truth:?}",
            update.pose
        );
        assert!(
            update.pose.theta.abs() < 0.03,
            "scan {k}: heading error {:?}",
            update.pose
        );
        if update.status == MatchStatus::Degenerate {
            degenerate += 1;
            let (last_pose, last_odom) = previous.expect("the first scan is never degenerate");
            let moved = update.pose.x - last_pose.x;
            let odom_moved = odom.x - last_odom.x;
            assert!(
                (moved - odom_moved).abs() < 0.02,
                "scan {k}: degenerate update follows odometry: {moved} vs {odom_moved}"
            );
        }
        previous = Some((update.pose, odom));
    }
    assert!(
        degenerate > steps / 4,
        "the corridor is flagged degenerate: {degenerate} of {steps} scans"
    );
}

#[test]
fn no_return_beams_clear_up_to_their_range_and_mark_nothing() {
    let config = HectorConfig {
        min_points: 1,
        ..HectorConfig::default()
    };
    let clear_m = config.no_return_clear_range_m;
    let mut slam = HectorSlam::new(config).expect("valid config");
    // 181 beams over 180 degrees: a wall hit straight ahead (beam 90) at 3 m, nothing elsewhere.
    let mut ranges_m = vec![Real::INFINITY; 181];
    for r in &mut ranges_m[85..=95] {
        *r = 3.0;
    }
    let scan = LaserScan {
        angle_min_rad: -PI / 2.0,
        angle_increment_rad: PI / 180.0,
        range_min_m: 0.0,
        range_max_m: 30.0,
        ranges_m,
        stamp_secs: 0.0,
        stamp_tick: None,
    };
    let update = slam.update(&scan, None);
    assert!(update.map_updated);
    let map = slam.to_occupancy_grid(0.5, 0.5).expect("a map");
    use rove_engine::grid::Occupancy;
    // Beam 0 points along -y (no return): free to the clear range, unknown beyond.
    assert_eq!(
        map.at_world(Vec2::new(0.0, -0.5 * clear_m)),
        Occupancy::Free
    );
    assert_eq!(
        map.at_world(Vec2::new(0.0, -(clear_m + 1.0))),
        Occupancy::Unknown
    );
    assert_eq!(
        map.at_world(Vec2::new(3.02, 0.0)),
        Occupancy::Occupied,
        "the wall hit"
    );
    let (_, occupied, _) = map.counts();
    assert!(
        occupied <= 12,
        "only the 11 hits mark cells occupied: {occupied}"
    );
}

#[test]
fn match_then_update_map_equals_update() {
    let world = SegmentWorld::indoor();
    let truth = ground_truth_path();
    let (mut rng_a, mut rng_b) = (Rng(5), Rng(5));
    let mut one = HectorSlam::new(HectorConfig::default()).expect("valid config");
    let mut two = HectorSlam::new(HectorConfig::default()).expect("valid config");
    for pose in truth.iter().take(120) {
        let a = one.update(&scan_at(&world, pose, &mut rng_a), Some(*pose));
        let mut b = two.match_scan(&scan_at(&world, pose, &mut rng_b), Some(*pose));
        b.map_updated |= two.update_map();
        assert!(
            !two.update_map(),
            "a second update_map for the same scan does nothing"
        );
        assert_eq!(a, b, "the two-phase API gives the same results");
    }
}

/// A scan of `beams` no-return beams over 180 degrees.
fn empty_scan(beams: usize) -> LaserScan {
    LaserScan {
        angle_min_rad: -PI / 2.0,
        angle_increment_rad: PI / (beams - 1) as Real,
        range_min_m: 0.0,
        range_max_m: 30.0,
        ranges_m: vec![Real::INFINITY; beams],
        stamp_secs: 0.0,
        stamp_tick: None,
    }
}

#[test]
fn open_space_beyond_the_lidar_is_mapped_at_the_odometry_pose() {
    // Nothing within reach (Explore-Bench's 3.5 m LiDAR in a large room): no point to match,
    // but the no-return beams still clear the space around the robot, at the odometry pose.
    let mut slam = HectorSlam::new(HectorConfig::default()).expect("valid config");
    let clear_m = HectorConfig::default().no_return_clear_range_m;
    let first = slam.update(&empty_scan(181), Some(Pose2::IDENTITY));
    assert!(first.map_updated, "the first scan seeds the map: {first:?}");
    let moved = Pose2::new(2.0, 0.0, 0.0);
    let second = slam.update(&empty_scan(181), Some(moved));
    assert_eq!(second.status, MatchStatus::TooFewPoints);
    assert!(second.map_updated, "mapped although unmatched: {second:?}");
    assert!(
        (second.pose.x - 2.0).abs() < 1e-6,
        "follows odometry: {second:?}"
    );
    let map = slam.to_occupancy_grid(0.5, 0.5).expect("a map");
    assert_eq!(
        map.at_world(Vec2::new(clear_m + 1.0, 0.0)),
        rove_engine::grid::Occupancy::Free,
        "cleared from the second pose, beyond the first scan's reach"
    );

    // Hector's behaviour: such scans are ignored and no map starts.
    let mut hector = HectorSlam::new(HectorConfig {
        map_unmatched_scans: false,
        ..HectorConfig::default()
    })
    .expect("valid config");
    let update = hector.update(&empty_scan(181), Some(Pose2::IDENTITY));
    assert!(!update.map_updated);
    assert!(hector.to_occupancy_grid(0.5, 0.5).is_none());
}
