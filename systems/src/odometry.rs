//! Wheel odometry: the true motion of each tick, corrupted by drift that grows with distance
//! and rotation, integrated into a pose distinct from ground truth.

use crate::robots::HasPoseEstimator;
use bevy_ecs::prelude::*;
use rayon::prelude::*;
use rove_engine::components::{EstimatedPose, GroundTruthPose, Odometry, RobotRngs};
use rove_engine::math::{Pose2, Real};
use rove_engine::rng::RngStream;
use rove_engine::scene::OdometryNoise;

/// The motion of one tick as the wheels report it. The error's variance grows linearly with
/// the distance and angle moved (a random walk), so its spread after travelling `d` metres is
/// `trans_per_m * sqrt(d)` whatever the step size.
pub fn noisy_delta(true_delta: &Pose2, noise: &OdometryNoise, rng: &mut RngStream) -> Pose2 {
    let trans = true_delta.translation().length();
    let rot = true_delta.theta.abs();
    if trans < 1e-9 && rot < 1e-9 {
        return *true_delta;
    }
    let sigma_trans = noise.trans_per_m * trans.sqrt() + noise.trans_per_rad * rot.sqrt();
    let sigma_rot = noise.rot_per_rad * rot.sqrt() + noise.rot_per_m * trans.sqrt();
    let along = (rng.normal() as Real) * sigma_trans;
    let dtheta = (rng.normal() as Real) * sigma_rot;
    let dir = if trans > 1e-9 {
        true_delta.translation() / trans
    } else {
        rove_engine::math::Vec2::X
    };
    Pose2::new(
        true_delta.x + dir.x * along,
        true_delta.y + dir.y * along,
        true_delta.theta + dtheta,
    )
}

pub use rove_engine::components::PreviousPose;

/// Integrates the tick's noisy motion into each robot's odometry (the `Integrate` phase,
/// after `integrate_motion`).
pub fn update_odometry(
    mut robots: Query<(
        &GroundTruthPose,
        &mut PreviousPose,
        &mut Odometry,
        &mut RobotRngs,
    )>,
) {
    // Each robot reads and writes only its own components and random stream: the same result
    // on any number of threads.
    let mut rows = crate::rows::gather(robots.iter_mut());
    rows.par_iter_mut()
        .with_min_len(64)
        .for_each(|(truth, previous, odom, rngs)| {
            let true_delta = previous.0.between(&truth.0);
            let noise = odom.noise;
            let delta = noisy_delta(&true_delta, &noise, &mut rngs.odometry);
            odom.pose = odom.pose.compose(&delta);
            previous.0 = truth.0;
        });
}

/// Dead reckoning: robots without a pose estimator believe their odometry (the `Integrate`
/// phase, after `update_odometry`, so the estimate is of the same instant as the odometry).
pub fn estimate_pose_from_odometry(
    mut robots: Query<(&Odometry, &mut EstimatedPose), Without<HasPoseEstimator>>,
) {
    for (odom, mut est) in &mut robots {
        est.0 = odom.pose;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drift_grows_like_the_square_root_of_distance() {
        let noise = OdometryNoise {
            trans_per_m: 0.02,
            trans_per_rad: 0.0,
            rot_per_rad: 0.0,
            rot_per_m: 0.0,
        };
        let mut errors = Vec::new();
        for seed in 0..400 {
            let mut rng = RngStream::from_seed(seed);
            let mut odom = Pose2::IDENTITY;
            for _ in 0..400 {
                odom = odom.compose(&noisy_delta(&Pose2::new(0.025, 0.0, 0.0), &noise, &mut rng));
            }
            errors.push(odom.x - 10.0);
        }
        let rms = (errors.iter().map(|e| e * e).sum::<f32>() / errors.len() as f32).sqrt();
        let expected = 0.02 * 10f32.sqrt();
        assert!(
            (rms - expected).abs() < 0.2 * expected,
            "rms {rms} expected {expected}"
        );
    }

    #[test]
    fn no_motion_no_drift() {
        let mut rng = RngStream::from_seed(1);
        assert_eq!(
            noisy_delta(&Pose2::IDENTITY, &OdometryNoise::default(), &mut rng),
            Pose2::IDENTITY
        );
    }
}
