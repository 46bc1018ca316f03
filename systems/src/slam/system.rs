//! The thin ECS adapter of Hector SLAM ([`SlamPlugin`]): each robot runs its own [`HectorSlam`],
//! attached when the robot appears; fresh scans are matched in the `Estimate` phase (in parallel
//! across robots) and integrated in the `Map` phase. After motion (`Integrate`) the estimate is
//! carried to the end of the tick: the last SLAM pose composed with the odometry since that
//! scan, so that the estimate, the odometry and the ground truth recorded for a tick are of
//! one instant.

use super::alignment::{
    AlignmentConfig, FrameAlignment, MatchRejection, TeammateMap, match_to_teammate,
};
use super::{GraphSlam, HectorConfig, HectorMatcher, LoopClosureConfig, MatchStatus, SlamUpdate};
use crate::body::BodySystems;
use crate::record::{RecordFrame, RecordSystems, SlamGraphSnapshot};
use crate::robots::HasPoseEstimator;
use bevy_ecs::prelude::*;
use rayon::prelude::*;
use rove_engine::components::{Body, EstimatedPose, Lidar, Odometry, Robot, SimClock};
use rove_engine::grid::OccupancyGrid;
use rove_engine::math::{Pose2, Real, Vec2};
use rove_engine::scan::LaserScan;
use rove_engine::sim::{SimPlugin, SimSystems, Simulation};

/// One robot's SLAM: the algorithm, its last result, and its map as a trinary grid (refreshed
/// whenever the map changes) for planning, exploration and recording.
#[derive(Component)]
pub struct SlamState {
    /// The algorithm: Hector SLAM, with the pose-graph back end when loop closure is on.
    pub slam: GraphSlam,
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
    /// The last scan with teammates' returns masked out (reused buffer).
    masked_scan: LaserScan,
    /// The odometry prior's weights of the configuration, and whether the stronger
    /// [`UNALIGNED_PRIOR`] is in force (see [`match_scans`]).
    prior: ((f64, f64), bool),
}

/// The odometry prior's weights `(translation, rotation)` of a robot that cannot yet mask
/// teammates out of its scans (unknown starts, early in the run, not aligned with every
/// teammate): a teammate in its first scan that drives off drags the match along, and the
/// prior holds it to the odometry (the short-range LiDAR's weights).
pub const UNALIGNED_PRIOR: (f64, f64) = (1.0, 5.0);

impl SlamState {
    /// SLAM for a robot with `lidar`, using `config` with the range limits set from the LiDAR and
    /// tuned for a simulated LiDAR at its scan rate with odometry that never stalls (see below).
    pub fn new(
        mut config: HectorConfig,
        loop_closure: Option<LoopClosureConfig>,
        lidar: &Lidar,
    ) -> Self {
        config.range_max_m = config.range_max_m.min(lidar.spec.range_max_m);
        config.range_min_m = config.range_min_m.max(lidar.spec.range_min_m);
        // A short-range LiDAR (3.5 m) would match only hits within 2.5 m with the default 1 m
        // margin: keep the margin to at most 15% of the range.
        config.match_range_margin_m = config.match_range_margin_m.min(0.15 * config.range_max_m);
        // Between two scans the odometry prediction is off by millimetres; a match that moves it
        // by decimetres has slid along a wall it only half sees. Cap the correction per scan at
        // what 4 m/s and 4 rad/s of error could do in one scan period (40 Hz: 0.1 m, 0.1 rad).
        let period_secs = 1.0 / lidar.spec.rate_hz.max(1e-3);
        config.max_correction_m = config.max_correction_m.min(4.0 * period_secs);
        config.max_correction_rad = config.max_correction_rad.min(4.0 * period_secs);
        // The alternative starting guesses guard against odometry that stalls and then jumps (MIT
        // CSAIL's). Simulated odometry never stalls, and a poor match from a guess turned by
        // 0.15 rad throws the heading off by that much: match from the odometry prediction only.
        config.alternative_guess_m = Real::INFINITY;
        config.alternative_guess_rad = Real::INFINITY;
        // A short-range LiDAR (Explore-Bench's 3.5 m) often sees one wall or a corridor only:
        // match against the odometry prediction too (Cartographer's prior terms), so that what
        // the scan leaves loose does not drag the estimate along. A long-range scan holds the
        // pose on its own, and there the prior only slows real corrections (office: 0.036 m
        // RMSE without, 0.064 m with).
        if config.range_max_m < SHORT_RANGE_LIDAR_M {
            config.prior_translation_weight = 1.0;
            config.prior_rotation_weight = 5.0;
        }
        // Loop-closure candidates: submaps within the LiDAR's reach (at most 10 m).
        let loop_closure = loop_closure.map(|mut c| {
            c.candidate_distance_m = c.candidate_distance_m.min(config.range_max_m.max(3.0));
            c
        });
        let slam = GraphSlam::new(config, loop_closure)
            .expect("HectorConfig::default with LiDAR ranges from a validated scene is valid");
        let prior = (
            (
                slam.config().prior_translation_weight,
                slam.config().prior_rotation_weight,
            ),
            false,
        );
        Self {
            slam,
            prior,
            last_update: None,
            odom_at_scan: Pose2::IDENTITY,
            grid: None,
            map_version: 0,
            poor_matches: 0,
            masked_scan: LaserScan::default(),
        }
    }
}

/// A LiDAR shorter than this, metres, gets the odometry prior in its scan matching (see
/// [`SlamState::new`]).
pub const SHORT_RANGE_LIDAR_M: Real = 10.0;

/// Extra margin around a teammate's footprint inside which returns are taken for the teammate,
/// metres (covers a tick of motion and the estimates' errors).
pub const TEAMMATE_MASK_MARGIN_M: Real = 0.25;

/// Copies `scan` into `out` with every return that falls on a teammate marked invalid (NaN: not
/// mapped, not matched, not clearing). `sensor_in_world` is the scanning robot's pose estimate;
/// `teammates` are the others' estimated poses and half extents. Returns whether any return was
/// masked. A moving teammate mapped as a wall would otherwise leave trails that close corridors
/// in the shared map.
pub fn mask_teammates(
    scan: &LaserScan,
    sensor_in_world: &Pose2,
    teammates: &[(Pose2, Vec2)],
    out: &mut LaserScan,
) -> bool {
    out.clone_from(scan);
    if teammates.is_empty() {
        return false;
    }
    let reach = scan.range_max_m
        + teammates
            .iter()
            .map(|(_, h)| h.length() + TEAMMATE_MASK_MARGIN_M)
            .fold(0.0, Real::max);
    let near: Vec<(Pose2, Vec2)> = teammates
        .iter()
        .filter(|(p, _)| (p.translation() - sensor_in_world.translation()).length() <= reach)
        .map(|(p, h)| (p.inverse(), *h + Vec2::splat(TEAMMATE_MASK_MARGIN_M)))
        .collect();
    if near.is_empty() {
        return false;
    }
    let mut masked = false;
    for (i, range) in out.ranges_m.iter_mut().enumerate() {
        if !scan.is_hit(i) {
            continue;
        }
        let (sin, cos) = scan.beam_angle_rad(i).sin_cos();
        let hit_in_world = sensor_in_world.transform_point(Vec2::new(cos, sin) * *range);
        let on_teammate = near.iter().any(|(world_to_mate, half)| {
            let local = world_to_mate.transform_point(hit_in_world);
            local.x.abs() <= half.x && local.y.abs() <= half.y
        });
        if on_teammate {
            *range = Real::NAN;
            masked = true;
        }
    }
    masked
}

/// Matches every fresh scan against its robot's map and writes the estimate (the `Estimate`
/// phase). Between scans the estimate is carried forward by [`propagate_estimates`].
#[expect(
    clippy::type_complexity,
    reason = "a system's query names the components it touches"
)]
pub fn match_scans(
    clock: Res<SimClock>,
    frames: Option<Res<TeamFrames>>,
    mut robots: Query<
        (
            &Robot,
            &LaserScan,
            &Odometry,
            &Body,
            &mut SlamState,
            &mut EstimatedPose,
        ),
        With<HasPoseEstimator>,
    >,
) {
    let tick = clock.tick;
    if !robots.iter().any(|r| r.1.is_fresh_at(tick)) {
        return;
    }
    // Where the teammates believe they are (what a team would share), before any moves.
    let mut team: Vec<(u32, Pose2, Vec2)> = robots
        .iter()
        .map(|(robot, _, _, body, _, estimate)| (robot.index, estimate.0, body.0.half_extents_m()))
        .collect();
    team.sort_by_key(|t| t.0);
    // Without known starts, early in the run: the robots not yet aligned with every teammate.
    let unaligned: Vec<u32> = frames
        .as_ref()
        .filter(|f| clock.time_secs() < f.alignment.config().early_secs)
        .map(|f| f.alignment.pairs_to_search().iter().map(|p| p.0).collect())
        .unwrap_or_default();
    let mut rows = crate::rows::gather(robots.iter_mut());
    rows.sort_by_key(|r| r.0.index);
    rows.par_iter_mut()
        .for_each(|(robot, scan, odom, _, state, estimate)| {
            if !scan.is_fresh_at(tick) {
                return;
            }
            let state = &mut **state;
            let guarded = unaligned.contains(&robot.index);
            if guarded != state.prior.1 {
                let (base, _) = state.prior;
                let (t, r) = if guarded {
                    (base.0.max(UNALIGNED_PRIOR.0), base.1.max(UNALIGNED_PRIOR.1))
                } else {
                    base
                };
                state.slam.set_prior_weights(t, r);
                state.prior.1 = guarded;
            }
            // A robot alone matches its scan as it is (no copy on the hot path).
            let masked = team.len() > 1 && {
                // Without known starts, only the teammates aligned with it, in its frame.
                let teammates: Vec<(Pose2, Vec2)> = team
                    .iter()
                    .filter(|t| t.0 != robot.index)
                    .filter_map(|t| match &frames {
                        None => Some((t.1, t.2)),
                        Some(f) => f
                            .alignment
                            .a_from_b(robot.index, t.0)
                            .map(|own_from_mate| (own_from_mate.compose(&t.1), t.2)),
                    })
                    .collect();
                mask_teammates(scan, &estimate.0, &teammates, &mut state.masked_scan)
            };
            let to_match: &LaserScan = if masked { &state.masked_scan } else { scan };
            let update = state.slam.match_scan(to_match, Some(odom.pose));
            if matches!(
                update.status,
                MatchStatus::Degenerate | MatchStatus::Rejected
            ) {
                state.poor_matches += 1;
            }
            state.odom_at_scan = odom.pose;
            estimate.0 = update.pose;
            state.last_update = Some(update);
        });
}

/// Carries every SLAM robot's estimate to the end of the tick (the `Integrate` phase, after
/// the odometry): the last SLAM pose composed with the odometry since that scan; before the
/// first scan, the odometry itself.
pub fn propagate_estimates(
    mut robots: Query<(&Odometry, &SlamState, &mut EstimatedPose), With<HasPoseEstimator>>,
) {
    for (odom, state, mut estimate) in &mut robots {
        estimate.0 = if state.last_update.is_some() {
            let since_scan = state.odom_at_scan.between(&odom.pose);
            state.slam.pose().compose(&since_scan)
        } else {
            odom.pose
        };
    }
}

/// Integrates the matched scans into the maps and refreshes the trinary grids (the `Map` phase).
pub fn update_maps(mut robots: Query<(&Robot, &mut SlamState)>) {
    let mut rows = crate::rows::gather(robots.iter_mut());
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

/// The team's frame alignment when the robots do not know where their teammates started (the
/// resource exists only then): the clusters of aligned robots and what the searches need.
#[derive(Resource)]
pub struct TeamFrames {
    /// Which robots are aligned, and how.
    pub alignment: FrameAlignment,
    /// The refinement's matcher (the robots' front-end settings, from the first robot seen).
    matcher: Option<HectorMatcher>,
    /// Each robot's map prepared for global matching, with the map version it was made from.
    maps: std::collections::BTreeMap<u32, (u64, TeammateMap)>,
    last_search_secs: Option<f64>,
}

impl TeamFrames {
    /// No robot aligned yet.
    pub fn new(config: AlignmentConfig) -> Self {
        Self {
            alignment: FrameAlignment::new(config),
            matcher: None,
            maps: std::collections::BTreeMap::new(),
            last_search_secs: None,
        }
    }
}

/// Inter-robot loop closures (the `Map` phase, after `update_maps`): every
/// `search_period_secs`, each robot's latest matched scan is matched against the map of every
/// teammate it is not aligned with (see [`super::alignment`]), in parallel over the pairs, and
/// the verified matches are added in robot order.
pub fn align_frames(
    clock: Res<SimClock>,
    mut frames: ResMut<TeamFrames>,
    robots: Query<(&Robot, &SlamState)>,
) {
    let now = clock.time_secs();
    let frames = &mut *frames;
    let period = frames.alignment.search_period_at(now);
    if frames
        .last_search_secs
        .is_some_and(|t| now - t < period - 1e-9)
    {
        return;
    }
    let mut rows = crate::rows::gather(robots.iter());
    rows.sort_by_key(|r| r.0.index);
    for (robot, _) in &rows {
        frames.alignment.add_robot(robot.index);
    }
    let pairs = frames.alignment.pairs_to_search();
    // Only robots with a map and a scan matched into it take part.
    let ready = |state: &SlamState| {
        state.slam.map().is_some()
            && state
                .last_update
                .as_ref()
                .is_some_and(|u| matches!(u.status, MatchStatus::Matched | MatchStatus::FirstScan))
    };
    let row_of = |index: u32| rows.iter().find(|r| r.0.index == index).map(|r| r.1);
    let pairs: Vec<(u32, u32)> = pairs
        .into_iter()
        .filter(|&(a, b)| row_of(a).is_some_and(ready) && row_of(b).is_some_and(ready))
        .collect();
    if pairs.is_empty() {
        return;
    }
    frames.last_search_secs = Some(now);
    if frames.matcher.is_none() {
        frames.matcher = Some(HectorMatcher::new(rows[0].1.slam.config()));
    }
    // Refresh the target maps that changed.
    let config = frames.alignment.config().clone();
    let mut targets: Vec<u32> = pairs.iter().map(|p| p.1).collect();
    targets.dedup();
    targets.sort_unstable();
    targets.dedup();
    for t in targets {
        let state = row_of(t).expect("a ready robot has a row");
        let stale = frames
            .maps
            .get(&t)
            .is_none_or(|(version, _)| *version != state.map_version);
        if stale && let Some(pyramid) = state.slam.map() {
            frames
                .maps
                .insert(t, (state.map_version, TeammateMap::new(pyramid, &config)));
        }
    }
    let matcher = frames.matcher.as_ref().expect("set above");
    let maps = &frames.maps;
    let results: Vec<(u32, u32, Pose2, Result<Pose2, MatchRejection>)> = pairs
        .par_iter()
        .map(|&(a, b)| {
            let source = row_of(a).expect("a ready robot has a row");
            let target = row_of(b).expect("a ready robot has a row");
            let (hits, _) = source.slam.front_end().last_scan_points();
            let pose = source.slam.pose();
            let result = match (maps.get(&b), target.slam.map()) {
                (Some((_, mate)), Some(pyramid)) => {
                    match_to_teammate(&config, matcher, hits, mate, pyramid)
                }
                _ => Err(MatchRejection::NoMatch),
            };
            (a, b, pose, result)
        })
        .collect();
    for (a, b, pose, result) in results {
        match result {
            Ok(in_target) => {
                frames.alignment.add_match(a, b, pose, in_target, now);
            }
            Err(why) => frames.alignment.record_rejection(why),
        }
    }
}

/// Puts every robot's pose graph into the recording frame on the ticks its back end optimised
/// it (the `Record` phase, gather set).
pub fn gather_slam_streams(
    mut frame: ResMut<RecordFrame>,
    robots: Query<(&Robot, &SlamState)>,
    mut recorded: Local<std::collections::BTreeMap<u32, usize>>,
) {
    for (robot, state) in &robots {
        let Some(back) = state.slam.back_end() else {
            continue;
        };
        let optimizations = back.stats().optimizations;
        if recorded.get(&robot.index).copied().unwrap_or(0) == optimizations {
            continue;
        }
        let Some(r) = frame.robot_mut(robot.index) else {
            continue;
        };
        recorded.insert(robot.index, optimizations);
        r.slam_graph = Some(std::sync::Arc::new(SlamGraphSnapshot {
            trajectory: (0..back.keyframes().len())
                .map(|k| back.keyframe_pose(k))
                .collect(),
            loop_closures: back
                .closures()
                .iter()
                .map(|c| {
                    (
                        back.keyframe_pose(c.from_keyframe),
                        back.keyframe_pose(c.to_keyframe),
                    )
                })
                .collect(),
        }));
    }
}

/// The SLAM configuration every robot's [`SlamState`] starts from (its LiDAR then sets the
/// range limits, see [`SlamState::new`]).
#[derive(Resource, Clone, Debug)]
pub struct SlamSettings {
    /// The front end's.
    pub config: HectorConfig,
    /// The back end's; `None` runs Hector alone.
    pub loop_closure: Option<LoopClosureConfig>,
}

/// The systems of the SLAM plugin, for other plugins to order against.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SlamSystems {
    /// `match_scans` (`Estimate`).
    Match,
    /// `update_maps`: the robots' maps and trinary grids are current after it (`Map`).
    UpdateMaps,
    /// `propagate_estimates` (`Integrate`, after the odometry).
    Propagate,
    /// `gather_slam_streams` (`Record`, gather set).
    Record,
    /// `align_frames` (`Map`, after `UpdateMaps`; only without known starts): the team's frame
    /// alignment is current after it.
    AlignFrames,
}

/// Gives a robot its SLAM as it appears (scene robots and scripted spawns alike).
fn attach_slam(
    add: On<Add<Robot>>,
    settings: Res<SlamSettings>,
    lidars: Query<&Lidar>,
    mut commands: Commands,
) {
    let entity = add.event().entity;
    if let Ok(lidar) = lidars.get(entity) {
        commands.entity(entity).insert((
            SlamState::new(
                settings.config.clone(),
                settings.loop_closure.clone(),
                lidar,
            ),
            HasPoseEstimator,
        ));
    }
}

/// Hector SLAM for every robot, with the pose-graph back end when `loop_closure` is given: its
/// estimate comes from scan matching instead of dead reckoning.
#[derive(Clone, Debug, Default)]
pub struct SlamPlugin {
    /// The configuration every robot starts from.
    pub config: HectorConfig,
    /// The back end's configuration; `None` runs Hector alone.
    pub loop_closure: Option<LoopClosureConfig>,
    /// Without known starts, the frame alignment's settings (the [`TeamFrames`] resource and
    /// `align_frames`); `None` when every robot's map frame is the world frame.
    pub alignment: Option<AlignmentConfig>,
}

impl SimPlugin for SlamPlugin {
    fn build(self, sim: &mut Simulation) {
        if let Some(config) = self.alignment {
            sim.world.insert_resource(TeamFrames::new(config));
            sim.add_systems(
                align_frames
                    .in_set(SlamSystems::AlignFrames)
                    .in_set(SimSystems::Map)
                    .after(SlamSystems::UpdateMaps),
            );
        }
        sim.world.insert_resource(SlamSettings {
            config: self.config,
            loop_closure: self.loop_closure,
        });
        sim.world.add_observer(attach_slam);
        sim.add_systems((
            match_scans
                .in_set(SlamSystems::Match)
                .in_set(SimSystems::Estimate),
            update_maps
                .in_set(SlamSystems::UpdateMaps)
                .in_set(SimSystems::Map),
            propagate_estimates
                .in_set(SlamSystems::Propagate)
                .in_set(SimSystems::Integrate)
                .after(BodySystems::Odometry),
            gather_slam_streams
                .in_set(SlamSystems::Record)
                .in_set(RecordSystems::Gather)
                .in_set(SimSystems::Record)
                .run_if(resource_exists::<RecordFrame>),
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn returns_on_a_teammate_are_masked_and_the_rest_kept() {
        // Beams straight ahead and to the left, both hitting at 3 m; a teammate stands 3 m ahead.
        let scan = LaserScan {
            angle_min_rad: 0.0,
            angle_increment_rad: std::f32::consts::FRAC_PI_2,
            range_min_m: 0.1,
            range_max_m: 30.0,
            ranges_m: vec![3.0, 3.0],
            stamp_secs: 0.0,
            stamp_tick: None,
        };
        let teammate = (Pose2::new(3.3, 0.0, 0.0), Vec2::new(0.49, 0.285));
        let mut out = LaserScan::default();
        assert!(mask_teammates(
            &scan,
            &Pose2::IDENTITY,
            &[teammate],
            &mut out
        ));
        assert!(
            out.ranges_m[0].is_nan(),
            "the hit on the teammate is dropped"
        );
        assert_eq!(out.ranges_m[1], 3.0, "the wall to the left is kept");
        // Alone, or with a teammate out of reach, the scan is unchanged.
        assert!(!mask_teammates(&scan, &Pose2::IDENTITY, &[], &mut out));
        assert_eq!(out, scan);
        let far = (Pose2::new(100.0, 0.0, 0.0), Vec2::new(0.49, 0.285));
        assert!(!mask_teammates(&scan, &Pose2::IDENTITY, &[far], &mut out));
        assert_eq!(out, scan);
    }
}
