//! The thin ECS adapter of Hector SLAM: each robot runs its own [`HectorSlam`]; scans are matched
//! in the `Estimate` phase (in parallel across robots) and integrated in the `Map` phase. The
//! estimate between scans is the last SLAM pose composed with the odometry since that scan.

use super::{HectorConfig, HectorSlam, MatchStatus, SlamUpdate};
use crate::setup::HasPoseEstimator;
use bevy_ecs::prelude::*;
use rayon::prelude::*;
use rove_engine::components::{EstimatedPose, Lidar, Odometry, Robot, SimClock};
use rove_engine::grid::OccupancyGrid;
use rove_engine::math::Pose2;
use rove_engine::scan::LaserScan;
use rove_engine::sim::SimSystems;

/// One robot's SLAM: the algorithm, its last result, and its map as a trinary grid (refreshed
/// whenever the map changes) for planning, exploration and recording.
#[derive(Component)]
pub struct SlamState {
    /// The algorithm.
    pub slam: HectorSlam,
    /// The result of the last matched scan.
    pub last_update: Option<SlamUpdate>,
    /// Odometry pose at the last matched scan.
    pub odom_at_scan: Pose2,
    /// The finest map level, thresholded (occupied above 0.5, free below 0.5).
    pub grid: Option<OccupancyGrid>,
    /// Increments whenever `grid` changes.
    pub map_version: u64,
    /// Scans whose match was degenerate or rejected (fell back to odometry).
    pub poor_matches: u32,
}

impl SlamState {
    /// SLAM for a robot with `lidar`, using `config` with the range limits set from the LiDAR.
    pub fn new(mut config: HectorConfig, lidar: &Lidar) -> Self {
        config.range_max_m = config.range_max_m.min(lidar.spec.range_max_m);
        config.range_min_m = config.range_min_m.max(lidar.spec.range_min_m);
        let slam = HectorSlam::new(config)
            .expect("HectorConfig::default with LiDAR ranges from a validated scene is valid");
        Self {
            slam,
            last_update: None,
            odom_at_scan: Pose2::IDENTITY,
            grid: None,
            map_version: 0,
            poor_matches: 0,
        }
    }
}

/// Matches every fresh scan against its robot's map and writes the estimate (the `Estimate`
/// phase). Robots without a fresh scan dead-reckon from their last SLAM pose.
pub fn match_scans(
    clock: Res<SimClock>,
    mut robots: Query<
        (
            &Robot,
            &LaserScan,
            &Odometry,
            &mut SlamState,
            &mut EstimatedPose,
        ),
        With<HasPoseEstimator>,
    >,
) {
    let now = clock.time_secs();
    let mut rows: Vec<_> = robots.iter_mut().collect();
    rows.sort_by_key(|r| r.0.index);
    rows.par_iter_mut()
        .for_each(|(_, scan, odom, state, estimate)| {
            if scan.stamp_secs == now && !scan.ranges_m.is_empty() {
                let update = state.slam.match_scan(scan, Some(odom.pose));
                if matches!(
                    update.status,
                    MatchStatus::Degenerate | MatchStatus::Rejected
                ) {
                    state.poor_matches += 1;
                }
                state.odom_at_scan = odom.pose;
                estimate.0 = update.pose;
                state.last_update = Some(update);
            } else if state.last_update.is_some() {
                let since_scan = state.odom_at_scan.between(&odom.pose);
                estimate.0 = state.slam.pose().compose(&since_scan);
            } else {
                estimate.0 = odom.pose;
            }
        });
}

/// Integrates the matched scans into the maps and refreshes the trinary grids (the `Map` phase).
pub fn update_maps(mut robots: Query<(&Robot, &mut SlamState)>) {
    let mut rows: Vec<_> = robots.iter_mut().collect();
    rows.sort_by_key(|r| r.0.index);
    rows.par_iter_mut().for_each(|(_, state)| {
        let seeded =
            state.last_update.as_ref().is_some_and(|u| u.map_updated) && state.grid.is_none();
        let updated = state.slam.update_map();
        if updated || seeded {
            state.grid = state.slam.to_occupancy_grid(0.5, 0.5);
            state.map_version += 1;
        }
    });
}

/// Gives every robot in the world its own SLAM (`config` for all), so that its estimate comes
/// from SLAM instead of dead reckoning.
pub fn attach_slam(world: &mut World, config: &HectorConfig) {
    let robots: Vec<(Entity, Lidar)> = world
        .query::<(Entity, &Lidar)>()
        .iter(world)
        .map(|(e, l)| (e, l.clone()))
        .collect();
    for (entity, lidar) in robots {
        world
            .entity_mut(entity)
            .insert((SlamState::new(config.clone(), &lidar), HasPoseEstimator));
    }
}

/// Adds the SLAM systems to a tick schedule.
pub fn add_slam_systems(schedule: &mut Schedule) {
    schedule.add_systems(match_scans.in_set(SimSystems::Estimate));
    schedule.add_systems(update_maps.in_set(SimSystems::Map));
}
