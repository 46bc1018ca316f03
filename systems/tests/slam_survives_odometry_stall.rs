//! Regression: on MIT CSAIL the odometry stops for a few scans while the robot turns on the spot,
//! then reports the whole turn in one jump. Composing that jump onto an estimate that had already
//! followed the turn put the guess 0.7-1.5 rad off, beyond the matcher's reach, and the map broke.
//! The fix matches from the constant-velocity guess (and turned variants) too when the odometry
//! disagrees with the recent motion. (Without it, this test fails at scan 11.)

use rove_engine::math::{Pose2, wrap_angle};
use rove_systems::slam::synthetic::SegmentWorld;
use rove_systems::slam::{HectorConfig, HectorSlam};
use std::f32::consts::PI;

#[test]
fn slam_survives_odometry_that_stalls_during_a_turn_then_jumps() {
    let world = SegmentWorld::indoor();
    let mut slam = HectorSlam::new(HectorConfig::default()).expect("default config is valid");
    let start = Pose2::new(-6.0, -4.0, 0.0);
    let mut truth = start;
    let mut odom = start;
    let mut stalled = Pose2::IDENTITY;
    for k in 0..120 {
        // Drive 0.05 m per scan, turning 0.15 rad per scan in bursts of 8 scans.
        let turning = (k / 8) % 3 == 1;
        let step = Pose2::new(
            if turning { 0.0 } else { 0.05 },
            0.0,
            if turning { 0.15 } else { 0.0 },
        );
        truth = truth.compose(&step);
        // In a turn the odometry reports the first 2 scans, nothing for the next 4, then all of
        // it at once (as in MIT CSAIL's log).
        if turning && (2..6).contains(&(k % 8)) {
            stalled = stalled.compose(&step);
        } else {
            odom = odom.compose(&stalled).compose(&step);
            stalled = Pose2::IDENTITY;
        }
        let scan = world.scan(&truth, 361, -PI / 2.0, PI, 30.0);
        let update = slam.update(&scan, Some(odom));
        let error_m = (update.pose.translation() - truth.translation()).length();
        let error_rad = wrap_angle(update.pose.theta - truth.theta).abs();
        assert!(
            error_m < 0.1 && error_rad < 0.05,
            "scan {k}: {error_m:.3} m / {error_rad:.3} rad off ({:?}, alternative guess: {})",
            update.status,
            update.quality.alternative_guess
        );
    }
}
