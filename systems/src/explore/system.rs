//! The thin ECS adapter of exploration: merge the robots' SLAM maps into a shared map, find
//! its frontiers, give each robot a goal (one robot: [`GoalSelector`](super::goals::GoalSelector); several: an optimal
//! Hungarian assignment over the shared frontiers), plan a path with A* on the inflated map,
//! follow it with pure pursuit, and measure coverage against the ground truth.
//!
//! Everything here reads only the robots' estimated poses and SLAM maps; the ground truth is
//! read by `measure_coverage` alone, to score.

use super::coverage::{CoverageSample, CoverageTracker, GroundTruthCoverage};
pub use super::explorer::{ExplorationSettings, Explorer};
use super::follow::FollowStatus;
use super::frontier::FrontierMap;
use super::goals::GoalFeedback;
use super::guard::TeammateFootprint;
use super::merge::{merge_trinary, transform_trinary};
use super::team_goals::{GoalRounds, TeamMap, TeamMember};
use crate::body::BodySystems;
use crate::control::WaypointTour;
use crate::planning::CostGrid;
use crate::record::{
    EventLevel, MapSnapshot, MergedMapFeed, RecordEvent, RecordFrame, RecordSystems,
};
use crate::robots::TrueMapFrame;
use crate::slam::system::{SlamState, SlamSystems, TeamFrames};
use bevy_ecs::prelude::*;
use rove_engine::components::{
    Body, BodyVelocity, EstimatedPose, GroundTruthMap, Lidar, Odometry, Robot, RunOutcome,
    SimClock, VelocityCommand,
};
use rove_engine::grid::OccupancyGrid;
use rove_engine::math::{Pose2, Real, Vec2};
use rove_engine::scan::LaserScan;
use rove_engine::sim::{SimPlugin, SimSystems, Simulation};
use std::collections::BTreeMap;
use std::sync::{Arc, OnceLock};

/// The map the robots share: the merge of every robot's SLAM map, its frontiers and A* costs.
#[derive(Resource, Default)]
pub struct SharedMap {
    /// The merged trinary map, once any robot has one.
    pub grid: Option<OccupancyGrid>,
    /// The robots' map versions the merge was made from.
    pub versions: Vec<u64>,
    /// Increments with every merge.
    pub version: u64,
    /// The frontiers of the merged map.
    pub frontiers: Option<FrontierMap>,
    /// The A* cost map of `grid`, built when a round first needs it.
    cost: OnceLock<CostGrid>,
    cost_version: u64,
    /// When the last merge was made, sim seconds.
    merged_at_secs: Option<f64>,
}

/// Coverage over time against the ground truth (scoring only).
#[derive(Resource)]
pub struct CoverageState {
    ground_truth: GroundTruthCoverage,
    /// Union coverage over time.
    pub tracker: CoverageTracker,
    /// The latest measurement.
    pub latest: CoverageSample,
    last_secs: f64,
}

impl CoverageState {
    /// Measures against a new ground truth from now on (the geometry changed: a door opened,
    /// an obstacle moved); the coverage history is kept.
    pub fn set_ground_truth(&mut self, reachable_free: &OccupancyGrid) {
        self.ground_truth = GroundTruthCoverage::new(reachable_free);
    }
}

/// The shared maps of the teams that are not the first, by the lowest robot index of each
/// (without known starts, robots not yet aligned with the first team explore in teams of their
/// own, alone at first). Empty with known starts: every robot is in the first team, whose map
/// is [`SharedMap`].
#[derive(Resource, Default)]
pub struct TeamMaps {
    /// Each team's shared map, in its leader's frame.
    pub by_leader: BTreeMap<u32, SharedMap>,
}

/// One robot's part in a team merge: its SLAM, its estimate in the team's frame, its body, and
/// the team's frame from its own (`None`: the same frame).
type MergeMember<'a> = (&'a SlamState, Pose2, &'a Body, Option<Pose2>);

/// Merges the robots' maps and refreshes the frontiers when any map changed (the `Map` phase,
/// after `update_maps` and the frame alignment). Without known starts each team of aligned
/// robots gets its own merge, in its leader's frame.
pub fn merge_maps(
    clock: Res<SimClock>,
    settings: Res<ExplorationSettings>,
    mut shared: ResMut<SharedMap>,
    mut teams: ResMut<TeamMaps>,
    frames: Option<Res<TeamFrames>>,
    mut trails: Local<Trails>,
    robots: Query<(&Robot, &SlamState, &EstimatedPose, &Body)>,
) {
    let now = clock.time_secs();
    let mut rows = crate::rows::gather(robots.iter());
    rows.sort_by_key(|r| r.0.index);
    let Some(frames) = frames else {
        let members: Vec<MergeMember<'_>> = rows.iter().map(|r| (r.1, r.2.0, r.3, None)).collect();
        let versions: Vec<u64> = rows.iter().map(|r| r.1.map_version).collect();
        merge_team(&mut shared, now, &settings, &members, versions, &[]);
        return;
    };
    let alignment = &frames.alignment;
    // Until the whole team shares one frame, every robot's trail (its own estimates) is kept:
    // the teammates that did not know where it was mapped its body as a wall there.
    if !alignment.pairs_to_search().is_empty()
        && trails
            .last_secs
            .is_none_or(|t| now - t >= Trails::PERIOD_SECS - 1e-9)
    {
        trails.last_secs = Some(now);
        for (robot, _, estimate, body) in &rows {
            let trail = trails.by_robot.entry(robot.index).or_default();
            if trail.len() < Trails::MAX_POSES {
                trail.push((estimate.0, body.0.half_extents_m()));
            }
        }
    }
    let mut leaders: Vec<u32> = rows.iter().map(|r| alignment.leader(r.0.index)).collect();
    leaders.sort_unstable();
    leaders.dedup();
    teams
        .by_leader
        .retain(|l, _| leaders.contains(l) && Some(l) != leaders.first());
    for (k, &leader) in leaders.iter().enumerate() {
        let members: Vec<MergeMember<'_>> = rows
            .iter()
            .filter(|r| alignment.leader(r.0.index) == leader)
            .map(|r| {
                let t = alignment.team_from_robot(r.0.index);
                let t = (r.0.index != leader).then_some(t);
                (r.1, t.map_or(r.2.0, |t| t.compose(&r.2.0)), r.3, t)
            })
            .collect();
        let mut versions: Vec<u64> = members.iter().map(|m| m.0.map_version).collect();
        versions.push(alignment.version());
        // The members' trails, in the team's frame: their bodies stood there, so it is free.
        let free: Vec<(Pose2, Vec2)> = rows
            .iter()
            .filter(|r| alignment.leader(r.0.index) == leader)
            .flat_map(|r| {
                let t = alignment.team_from_robot(r.0.index);
                trails
                    .by_robot
                    .get(&r.0.index)
                    .into_iter()
                    .flatten()
                    .map(move |(pose, half)| (t.compose(pose), *half))
            })
            .collect();
        let target = if k == 0 {
            &mut *shared
        } else {
            teams.by_leader.entry(leader).or_default()
        };
        merge_team(target, now, &settings, &members, versions, &free);
    }
}

/// Where each robot has been (its estimates in its own frame, with its half extents) while
/// the team did not share one frame (unknown starts): its teammates, not knowing where it was,
/// mapped its body as a wall there, and the merged map clears those places again.
#[derive(Default)]
pub struct Trails {
    by_robot: BTreeMap<u32, Vec<(Pose2, Vec2)>>,
    last_secs: Option<f64>,
}

impl Trails {
    /// A pose is kept this often, seconds.
    pub const PERIOD_SECS: f64 = 0.25;
    /// At most this many poses per robot (a minute).
    pub const MAX_POSES: usize = 240;
}

/// Merges one team's maps into `shared` (see [`merge_maps`]) when its `versions` changed and
/// the merge period has passed.
fn merge_team(
    shared: &mut SharedMap,
    now: f64,
    settings: &ExplorationSettings,
    members: &[MergeMember<'_>],
    versions: Vec<u64>,
    free: &[(Pose2, Vec2)],
) {
    if shared.grid.is_some()
        && shared
            .merged_at_secs
            .is_some_and(|t| now - t < settings.merge_period_secs - 1e-9)
    {
        return;
    }
    if versions == shared.versions {
        return;
    }
    // Maps in another frame are resampled into the team's, on the lattice of the first map.
    let lattice = members
        .iter()
        .find_map(|m| m.0.grid.as_ref().filter(|_| m.3.is_none()))
        .map(|g| g.geometry.origin_m);
    let moved: Vec<Option<OccupancyGrid>> = members
        .iter()
        .map(|m| {
            let (grid, t) = (m.0.grid.as_ref()?, m.3?);
            let lattice = lattice.unwrap_or(grid.geometry.origin_m);
            Some(transform_trinary(&crop_to_known(grid, 1, 1), &t, lattice))
        })
        .collect();
    let grids: Vec<&OccupancyGrid> = members
        .iter()
        .zip(&moved)
        .filter_map(|(m, moved)| moved.as_ref().or(m.0.grid.as_ref()))
        .collect();
    if grids.is_empty() {
        return;
    }
    let merged = if grids.len() == 1 {
        Some(grids[0].clone())
    } else {
        merge_trinary(&grids).ok()
    };
    let Some(merged) = merged else { return };
    // Planning needs only the observed part of the maps (a SLAM map is sized for any run, most
    // of it unknown), with unknown cells around it: frontiers at its edge need them.
    let mut merged = crop_to_known(&merged, 20, 32);
    // The robots see each other as obstacles; the team knows where its members are, so their
    // bodies are not obstacles to plan around (their maps keep them until scans clear them).
    for (_, estimate, body, _) in members {
        clear_footprint(
            &mut merged,
            estimate,
            body.0.half_extents_m() + Vec2::splat(0.15),
        );
    }
    for (pose, half_extents_m) in free {
        clear_footprint(&mut merged, pose, *half_extents_m + Vec2::splat(0.15));
    }
    let frontiers = shared
        .frontiers
        .get_or_insert_with(|| FrontierMap::new(settings.frontier_config()));
    frontiers.update(&merged, None);
    shared.grid = Some(merged);
    shared.versions = versions;
    shared.version += 1;
    shared.merged_at_secs = Some(now);
}

/// The part of `grid` around its known (free or occupied) cells: their bounding box grown by
/// `margin` cells on every side (beyond `grid`'s own edge too, as unknown cells), its corners
/// rounded out to multiples of `align` cells so that it keeps its geometry while exploration
/// stays inside. A grid with no known cell is returned padded whole.
pub fn crop_to_known(grid: &OccupancyGrid, margin: u32, align: u32) -> OccupancyGrid {
    use rove_engine::grid::{GridGeometry, Occupancy};
    let g = grid.geometry;
    let (w, h) = (g.width as i64, g.height as i64);
    let (mut x0, mut y0, mut x1, mut y1) = (w, h, -1i64, -1i64);
    for y in 0..h {
        let row = &grid.cells[(y * w) as usize..((y + 1) * w) as usize];
        let Some(first) = row.iter().position(|c| *c != Occupancy::Unknown) else {
            continue;
        };
        let last = row
            .iter()
            .rposition(|c| *c != Occupancy::Unknown)
            .unwrap_or(first);
        x0 = x0.min(first as i64);
        x1 = x1.max(last as i64);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x1 < 0 {
        (x0, y0, x1, y1) = (0, 0, w - 1, h - 1);
    }
    let (m, a) = (margin as i64, align.max(1) as i64);
    let lo = |v: i64| (v - m).div_euclid(a) * a;
    let hi = |v: i64| (v + m + 1 + a - 1).div_euclid(a) * a;
    let (cx0, cy0, cx1, cy1) = (lo(x0), lo(y0), hi(x1), hi(y1));
    let geometry = GridGeometry::new(
        g.origin_m + Vec2::new(cx0 as Real, cy0 as Real) * g.cell_m,
        g.cell_m,
        (cx1 - cx0) as u32,
        (cy1 - cy0) as u32,
    );
    let mut out = OccupancyGrid::filled(geometry, Occupancy::Unknown);
    let (sx0, sx1) = (cx0.max(0), cx1.min(w));
    for y in cy0.max(0)..cy1.min(h) {
        if sx1 <= sx0 {
            break;
        }
        let src = (y * w + sx0) as usize;
        let dst = ((y - cy0) * (cx1 - cx0) + (sx0 - cx0)) as usize;
        let n = (sx1 - sx0) as usize;
        out.cells[dst..dst + n].copy_from_slice(&grid.cells[src..src + n]);
    }
    out
}

/// Marks the cells under a rectangle (pose, half extents) free.
fn clear_footprint(
    grid: &mut OccupancyGrid,
    pose: &rove_engine::math::Pose2,
    half_extents_m: Vec2,
) {
    let g = grid.geometry;
    let reach = half_extents_m.length();
    let lo = g
        .world_to_grid(pose.translation() - Vec2::splat(reach))
        .floor();
    let hi = g
        .world_to_grid(pose.translation() + Vec2::splat(reach))
        .ceil();
    let inverse = pose.inverse();
    for y in lo.y as i64..=hi.y as i64 {
        for x in lo.x as i64..=hi.x as i64 {
            if !g.contains(x, y) {
                continue;
            }
            let local = inverse.transform_point(g.cell_center(x as u32, y as u32));
            if local.x.abs() <= half_extents_m.x && local.y.abs() <= half_extents_m.y {
                grid.set(x, y, rove_engine::grid::Occupancy::Free);
            }
        }
    }
}

/// True for a robot that explores now (no unfinished scripted tour).
fn exploring(tour: Option<&WaypointTour>) -> bool {
    tour.is_none_or(|t| t.is_done())
}

/// The components `assign_goals` reads and writes, per robot.
#[derive(bevy_ecs::query::QueryData)]
#[query_data(mutable)]
pub struct GoalRow {
    robot: &'static Robot,
    estimate: &'static EstimatedPose,
    tour: Option<&'static WaypointTour>,
    explorer: &'static mut Explorer,
}

/// Gives the exploring robots goals and paths (the `Plan` phase): a [`GoalRounds`] round every
/// `replan_period_secs`, or at once when a robot reached or failed its goal. Without known
/// starts each team of aligned robots has its rounds on its own shared map, in its leader's
/// frame; the goal and path of a robot whose team (or its frame) changed are moved into the
/// new frame.
#[expect(
    clippy::too_many_arguments,
    reason = "a system's parameters name the resources it touches"
)]
pub fn assign_goals(
    clock: Res<SimClock>,
    settings: Res<ExplorationSettings>,
    mut shared: ResMut<SharedMap>,
    mut teams: ResMut<TeamMaps>,
    frames: Option<Res<TeamFrames>>,
    mut rounds: Local<GoalRounds>,
    mut team_rounds: Local<BTreeMap<u32, GoalRounds>>,
    mut frame_seen: Local<BTreeMap<u32, (u32, Pose2)>>,
    mut robots: Query<GoalRow>,
) {
    let now = clock.time_secs();
    let mut rows: Vec<GoalRowItem<'_, '_>> =
        robots.iter_mut().filter(|r| exploring(r.tour)).collect();
    rows.sort_by_key(|r| r.robot.index);
    let Some(frames) = frames else {
        run_team_round(now, &settings, &mut shared, &mut rounds, &mut rows, |_| {
            None
        });
        return;
    };
    let alignment = &frames.alignment;
    for row in &mut rows {
        let index = row.robot.index;
        let frame = (alignment.leader(index), alignment.team_from_robot(index));
        if let Some(seen) = frame_seen.insert(index, frame)
            && seen != frame
        {
            // The robot keeps driving to the same place, now in the team's frame; the team's
            // next round reassigns it.
            row.explorer.move_frame(&frame.1.compose(&seen.1.inverse()));
        }
    }
    let mut leaders: Vec<u32> = rows
        .iter()
        .map(|r| alignment.leader(r.robot.index))
        .collect();
    leaders.sort_unstable();
    leaders.dedup();
    let first = alignment.robots().next();
    team_rounds.retain(|l, _| leaders.contains(l));
    for leader in leaders {
        let mut members: Vec<GoalRowItem<'_, '_>> = Vec::new();
        let mut k = 0;
        while k < rows.len() {
            if alignment.leader(rows[k].robot.index) == leader {
                members.push(rows.remove(k));
            } else {
                k += 1;
            }
        }
        let to_team = |index: u32| (index != leader).then(|| alignment.team_from_robot(index));
        if Some(leader) == first {
            run_team_round(
                now,
                &settings,
                &mut shared,
                &mut rounds,
                &mut members,
                to_team,
            );
        } else {
            let map = teams.by_leader.entry(leader).or_default();
            let rounds = team_rounds.entry(leader).or_default();
            run_team_round(now, &settings, map, rounds, &mut members, to_team);
        }
    }
}

/// One team's goal round on its shared map, when due; `team_from` gives a member's team frame
/// from its own (`None`: the same).
fn run_team_round(
    now: f64,
    settings: &ExplorationSettings,
    shared: &mut SharedMap,
    rounds: &mut GoalRounds,
    rows: &mut [GoalRowItem<'_, '_>],
    team_from: impl Fn(u32) -> Option<Pose2>,
) {
    let urgent = rows.iter().any(|r| r.explorer.needs_plan);
    if rows.is_empty() || !rounds.is_due(now, settings.replan_period_secs, urgent, rows.len()) {
        return;
    }
    if shared.cost_version != shared.version {
        shared.cost = OnceLock::new();
        shared.cost_version = shared.version;
    }
    let (Some(grid), Some(frontiers)) = (&shared.grid, &shared.frontiers) else {
        return;
    };
    let map = TeamMap {
        grid,
        frontiers,
        cost: &shared.cost,
        cost_config: settings.cost_config(),
    };
    let mut members: Vec<TeamMember<'_>> = rows
        .iter_mut()
        .map(|row| {
            let estimate =
                team_from(row.robot.index).map_or(row.estimate.0, |t| t.compose(&row.estimate.0));
            TeamMember {
                position_m: estimate.translation(),
                heading_rad: estimate.theta,
                explorer: &mut row.explorer,
            }
        })
        .collect();
    rounds.run(now, settings, &map, &mut members);
}

/// The components `follow_paths` reads and writes, per robot.
#[derive(bevy_ecs::query::QueryData)]
#[query_data(mutable)]
pub struct FollowerRow {
    robot: &'static Robot,
    slam: Option<&'static SlamState>,
    estimate: &'static EstimatedPose,
    velocity: &'static BodyVelocity,
    scan: &'static LaserScan,
    odometry: Option<&'static Odometry>,
    body: &'static Body,
    tour: Option<&'static WaypointTour>,
    explorer: &'static mut Explorer,
    command: &'static mut VelocityCommand,
}

/// Drives every exploring robot along its path (the `Act` phase), reading only its estimate,
/// its own scan, its own SLAM map, its body as it is now and its teammates' estimated poses
/// (the motion guard's obstacles).
pub fn follow_paths(
    clock: Res<SimClock>,
    settings: Res<ExplorationSettings>,
    frames: Option<Res<TeamFrames>>,
    team: Query<(&Robot, &EstimatedPose, &Body, &BodyVelocity)>,
    mut robots: Query<FollowerRow>,
) {
    let now = clock.time_secs();
    let alignment = frames.as_ref().map(|f| &f.alignment);
    // A robot's team (its leader) and its team's frame from its own; with known starts one
    // team in the world frame.
    let team_of = |index: u32| -> (u32, Option<Pose2>) {
        match alignment {
            None => (0, None),
            Some(a) => {
                let leader = a.leader(index);
                (leader, (index != leader).then(|| a.team_from_robot(index)))
            }
        }
    };
    let in_team = |t: Option<Pose2>, pose: Pose2| t.map_or(pose, |t| t.compose(&pose));
    // Where each teammate may still be before it stops: travelling and turning (in its team's
    // frame; only teammates of one team know where the others are).
    let mut teammates: Vec<(u32, u32, TeammateFootprint)> = team
        .iter()
        .map(|(r, e, b, v)| {
            let (leader, t) = team_of(r.index);
            (
                r.index,
                leader,
                TeammateFootprint::new(in_team(t, e.0), &b.0, *v),
            )
        })
        .collect();
    teammates.sort_by_key(|t| t.0);
    for row in &mut robots {
        let FollowerRowItem {
            robot,
            slam,
            estimate,
            velocity,
            scan,
            odometry,
            body,
            tour,
            mut explorer,
            mut command,
        } = row;
        if !exploring(tour) {
            continue;
        }
        // The explorer's path and goals are in the team's frame.
        let (leader, team_from_robot) = team_of(robot.index);
        let estimate = EstimatedPose(in_team(team_from_robot, estimate.0));
        let estimate = &estimate;
        let own_estimate = in_team(team_from_robot.map(|t| t.inverse()), estimate.0);
        if explorer.exhausted {
            explorer.exhausted_since.get_or_insert(now);
        } else {
            explorer.exhausted_since = None;
        }
        let explorer = &mut *explorer;
        let cannot_move = explorer.follower.wedged();
        explorer.track_progress(
            now,
            clock.dt_secs,
            estimate.0.translation(),
            settings.wedged_after_secs,
            cannot_move,
        );
        let obstacles = &mut explorer.obstacles;
        obstacles.begin(&body.0, &explorer.follower.config.guard);
        obstacles.add_scan(scan, explorer.follower.config.guard.touching_m());
        if let Some(grid) = slam.and_then(|s| s.grid.as_ref()) {
            // The blind sector behind, from the robot's own map: its cells as squares, 3 cm
            // nearer still for the estimate's error (1 cm and a degree or two, over the
            // footprint's half-metre reach).
            let fov_half = 0.5 * (scan.angle_increment_rad * scan.ranges_m.len() as Real);
            obstacles.add_memory(grid, &own_estimate, fov_half - 0.1, 0.03);
            // And what a turning corner reaches that no beam sees (a wall seen edge-on).
            let guard = &explorer.follower.config.guard;
            let near_m = body.0.circumscribed_radius_m() + guard.margin_m + 0.05;
            obstacles.add_unseen_near(grid, &own_estimate, scan, near_m, 0.1);
        }
        for (index, mate_leader, mate) in &teammates {
            if *index != robot.index && *mate_leader == leader {
                obstacles.add_teammate(&estimate.0, mate, 0.05);
            }
        }
        if let Some(odometry) = odometry {
            // Walls and teammates seen before they passed behind, placed by this robot's own
            // odometry (2 cm nearer for its drift over a few metres).
            let others: Vec<TeammateFootprint> = teammates
                .iter()
                .filter(|(index, mate_leader, _)| *index != robot.index && *mate_leader == leader)
                .map(|(_, _, mate)| *mate)
                .collect();
            let within_m = obstacles.within_m();
            let fov_half = 0.5 * (scan.angle_increment_rad * scan.ranges_m.len() as Real) - 0.1;
            let pose = &odometry.pose;
            let memory = &mut explorer.scan_memory;
            memory.remember(now, pose, &estimate.0, scan, fov_half, &others, within_m);
            memory.add_to(obstacles, pose, fov_half, 0.02);
        }
        let out = explorer.follower.step_guarded(
            now,
            &estimate.0,
            *velocity,
            Some(scan),
            Some(&explorer.obstacles),
            &body.0,
        );
        *command = out.command;
        explorer.follow_status = out.status;
        match out.status {
            FollowStatus::Reached if explorer.commanded_goal.is_some() => {
                // The commanded goal is reached: explore again.
                explorer.commanded_goal = None;
                explorer.needs_plan = true;
                explorer.follower.clear();
            }
            FollowStatus::Reached => {
                explorer.feedback = GoalFeedback::Reached;
                explorer.needs_plan = true;
                explorer.follower.clear();
            }
            FollowStatus::NeedsReplan => {
                explorer.feedback = GoalFeedback::FollowFailed;
                explorer.needs_plan = true;
                explorer.follower.clear();
            }
            _ => {}
        }
    }
}

/// Measures coverage of every robot's map and of their union against the ground truth, and ends
/// the run at the coverage target or when no robot has anything left to explore (the `Record`
/// phase).
#[expect(
    clippy::type_complexity,
    reason = "a system's query names the components it touches"
)]
pub fn measure_coverage(
    clock: Res<SimClock>,
    settings: Res<ExplorationSettings>,
    mut coverage: ResMut<CoverageState>,
    mut outcome: ResMut<RunOutcome>,
    robots: Query<(
        &Robot,
        &SlamState,
        Option<&Explorer>,
        Option<&WaypointTour>,
        Option<&TrueMapFrame>,
    )>,
) {
    let now = clock.time_secs();
    if now - coverage.last_secs < settings.coverage_period_secs - 1e-9 && clock.tick > 0 {
        return;
    }
    coverage.last_secs = now;
    let mut rows = crate::rows::gather(robots.iter());
    rows.sort_by_key(|r| r.0.index);
    // A map in a robot's own frame is scored in the world through the truth (scoring only).
    let in_world_frame: Vec<OccupancyGrid> = rows
        .iter()
        .filter_map(|r| {
            let (grid, frame) = (r.1.grid.as_ref()?, r.4?);
            Some(transform_trinary(
                &crop_to_known(grid, 1, 1),
                &frame.world_from_map,
                Vec2::ZERO,
            ))
        })
        .collect();
    let grids: Vec<&OccupancyGrid> = if in_world_frame.is_empty() {
        rows.iter().filter_map(|r| r.1.grid.as_ref()).collect()
    } else {
        in_world_frame.iter().collect()
    };
    if grids.len() < rows.len() {
        return;
    }
    let coverage = &mut *coverage;
    coverage
        .ground_truth
        .measure_into(&grids, &mut coverage.latest);
    let union = coverage.latest.union;
    coverage.tracker.record(now, union);
    if outcome.0.is_some() {
        return;
    }
    if let Some(target) = settings.stop_at_coverage
        && union >= target
    {
        outcome.0 = Some(format!("coverage target {:.0}% reached", target * 100.0));
        return;
    }
    let explorers: Vec<&Explorer> = rows
        .iter()
        .filter(|r| exploring(r.3))
        .filter_map(|r| r.2)
        .collect();
    // Exhaustion must last: a robot briefly boxed in by its own inflated map, or whose goals are
    // all blacklisted for a while, finds nothing for a moment; that is not the end.
    let settled = |e: &&Explorer| {
        e.exhausted_since
            .is_some_and(|t| now - t >= settings.exhausted_for_secs)
    };
    if !explorers.is_empty() && explorers.iter().all(settled) {
        outcome.0 = Some("explored: no reachable frontier left".to_string());
        return;
    }
    // Every exploring robot wedged (with a goal, not moving from one spot for a minute): the run
    // says so instead of spinning to the time limit.
    if !explorers.is_empty() && explorers.iter().all(|e| e.is_wedged) {
        let places: Vec<String> = rows
            .iter()
            .filter(|r| exploring(r.3))
            .filter_map(|r| {
                let (t, p) = r.2?.first_wedged?;
                Some(format!(
                    "{} at ({:.1}, {:.1}) since {t:.0} s",
                    r.0.name, p.x, p.y
                ))
            })
            .collect();
        outcome.0 = Some(format!("wedged: {}", places.join(", ")));
    }
}

/// The systems of the exploration plugin, for other plugins to order against.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ExploreSystems {
    /// `merge_maps`: the shared map and its frontiers (`Map`, after SLAM's map updates).
    MergeMaps,
    /// `assign_goals`: goals and paths (`Plan`).
    AssignGoals,
    /// `follow_paths`: velocity commands (`Act`, after the waypoint tours).
    FollowPaths,
    /// `measure_coverage`: coverage against the ground truth and the run's end (`Record`,
    /// before the recording gathers its streams).
    MeasureCoverage,
    /// `gather_exploration_streams`: plans, maps, frontiers, coverage and the followers' state
    /// changes into the recording frame (`Record`, in `RecordSystems::Gather`).
    GatherStreams,
}

/// Gives a robot its explorer as it appears (scene robots and scripted spawns alike).
fn attach_explorer(
    add: On<Add<Robot>>,
    settings: Res<ExplorationSettings>,
    clock: Res<SimClock>,
    lidars: Query<&Lidar>,
    mut commands: Commands,
) {
    let mut explorer = Explorer::new(&settings);
    let guard = &mut explorer.follower.config.guard;
    guard.control_period_secs = clock.dt_secs as Real;
    if let Ok(lidar) = lidars.get(add.event().entity) {
        guard.range_noise_m = lidar.spec.noise_std_m;
    }
    commands.entity(add.event().entity).insert(explorer);
}

/// Frontier exploration for every robot: the shared map, goal assignment, planning, path
/// following and coverage. Needs the SLAM plugin (the robots' maps) and the `GroundTruthMap`
/// resource (coverage is scored against it).
#[derive(Clone, Debug, Default)]
pub struct ExplorePlugin {
    /// The settings of the run.
    pub settings: ExplorationSettings,
}

impl SimPlugin for ExplorePlugin {
    fn build(self, sim: &mut Simulation) {
        let truth = sim.world.resource::<GroundTruthMap>().grid.clone();
        sim.world.insert_resource(CoverageState {
            ground_truth: GroundTruthCoverage::new(&truth),
            tracker: CoverageTracker::new(),
            latest: CoverageSample::default(),
            last_secs: f64::NEG_INFINITY,
        });
        sim.world.insert_resource(SharedMap::default());
        sim.world.insert_resource(TeamMaps::default());
        sim.world.insert_resource(self.settings);
        sim.world.insert_resource(MergedMapFeed);
        sim.world.add_observer(attach_explorer);
        sim.schedule
            .configure_sets(ExploreSystems::MeasureCoverage.before(RecordSystems::Core));
        sim.add_systems((
            merge_maps
                .in_set(ExploreSystems::MergeMaps)
                .in_set(SimSystems::Map)
                .after(SlamSystems::UpdateMaps)
                .after(SlamSystems::AlignFrames),
            assign_goals
                .in_set(ExploreSystems::AssignGoals)
                .in_set(SimSystems::Plan),
            follow_paths
                .in_set(ExploreSystems::FollowPaths)
                .in_set(SimSystems::Act)
                .after(BodySystems::FollowWaypoints),
            measure_coverage
                .in_set(ExploreSystems::MeasureCoverage)
                .in_set(SimSystems::Record),
            gather_exploration_streams
                .in_set(ExploreSystems::GatherStreams)
                .in_set(RecordSystems::Gather)
                .in_set(SimSystems::Record)
                .after(ExploreSystems::MeasureCoverage)
                .after(SlamSystems::Record)
                .run_if(resource_exists::<RecordFrame>),
        ));
    }
}

/// A line of the event log for a follower that changed from `before` to `now`, with its level.
fn follow_change(before: FollowStatus, now: FollowStatus) -> (EventLevel, String) {
    let level = match now {
        FollowStatus::Blocked | FollowStatus::Recovering(_) | FollowStatus::NeedsReplan => {
            EventLevel::Warn
        }
        _ => EventLevel::Info,
    };
    (level, format!("follower: {before:?} -> {now:?}"))
}

/// The last follower state and wedged flag `gather_exploration_streams` logged, by robot index.
#[derive(Default)]
pub struct LoggedFollowStates(Vec<(u32, FollowStatus, bool)>);

/// Unknown cells kept around the known part of a robot's SLAM map in the recording (as the
/// merged map's crop keeps 20).
const ROBOT_MAP_MARGIN_CELLS: u32 = 20;
/// A recorded robot map's corners are on multiples of this many cells (as the merged map's), so
/// that its geometry changes only when exploration leaves it.
const ROBOT_MAP_ALIGN_CELLS: u32 = 32;

/// Puts the exploration streams into the recording frame: each robot's plan, SLAM map (its
/// known part, [`MapSnapshot::from_grid_cropped`]) and the frontiers it may choose from, the merged map and the coverage, and the event log's lines
/// for every change of a path follower's state and of a robot being wedged (the `Record`
/// phase, gather set).
pub fn gather_exploration_streams(
    mut frame: ResMut<RecordFrame>,
    shared: Option<Res<SharedMap>>,
    coverage: Option<Res<CoverageState>>,
    robots: Query<(&Robot, &SlamState, Option<&Explorer>)>,
    mut logged: Local<LoggedFollowStates>,
) {
    let frame = &mut *frame;
    let mut rows: Vec<(u32, &str, FollowStatus, bool)> = robots
        .iter()
        .filter_map(|(robot, _, e)| {
            e.map(|e| {
                (
                    robot.index,
                    robot.name.as_str(),
                    e.follow_status,
                    e.is_wedged,
                )
            })
        })
        .collect();
    rows.sort_by_key(|r| r.0);
    for (index, name, status, wedged) in rows {
        let slot = match logged.0.binary_search_by_key(&index, |l| l.0) {
            Ok(k) => k,
            Err(k) => {
                logged.0.insert(k, (index, FollowStatus::Idle, false));
                k
            }
        };
        let (_, last_status, last_wedged) = logged.0[slot];
        if status != last_status {
            let (level, text) = follow_change(last_status, status);
            frame.events.push(RecordEvent {
                source: name.to_string(),
                level,
                text,
            });
        }
        if wedged != last_wedged {
            frame.events.push(RecordEvent {
                source: name.to_string(),
                level: if wedged {
                    EventLevel::Warn
                } else {
                    EventLevel::Info
                },
                text: if wedged {
                    "wedged: no safe motion left".to_string()
                } else {
                    "no longer wedged".to_string()
                },
            });
        }
        logged.0[slot] = (index, status, wedged);
    }
    let frontier_points: Option<Vec<Vec2>> = shared
        .as_ref()
        .and_then(|s| s.frontiers.as_ref())
        .map(|f| f.frontiers().iter().map(|f| f.goal_m).collect());
    let maps_due = frame.maps_due;
    for (robot, slam, explorer) in &robots {
        let Some(r) = frame.robot_mut(robot.index) else {
            continue;
        };
        if let Some(explorer) = explorer {
            r.plan = Some(explorer.path.clone());
            r.frontiers = frontier_points.clone();
        }
        if maps_due && let Some(grid) = &slam.grid {
            r.map = Some(Arc::new(MapSnapshot::from_grid_cropped(
                grid,
                ROBOT_MAP_MARGIN_CELLS,
                ROBOT_MAP_ALIGN_CELLS,
            )));
        }
    }
    if maps_due && let Some(grid) = shared.as_ref().and_then(|s| s.grid.as_ref()) {
        frame.merged_map = Some(Arc::new(MapSnapshot::from_grid(grid)));
    }
    if let Some(coverage) = coverage
        && !coverage.tracker.samples().is_empty()
    {
        frame.coverage_fraction = Some(coverage.tracker.latest());
    }
}

#[cfg(test)]
mod tests {
    use super::crop_to_known;
    use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
    use rove_engine::math::Vec2;

    #[test]
    fn the_shared_map_is_cropped_to_what_was_seen_with_unknown_around_it() {
        let g = GridGeometry::new(Vec2::new(-10.0, -10.0), 0.05, 400, 400);
        let mut grid = OccupancyGrid::filled(g, Occupancy::Unknown);
        // A seen patch in the middle, and one cell at the grid's lower-left corner.
        for y in 190..210 {
            for x in 150..260 {
                grid.set(x, y, Occupancy::Free);
            }
        }
        grid.set(200, 200, Occupancy::Occupied);
        let crop = crop_to_known(&grid, 8, 32);
        let c = crop.geometry;
        assert!(c.width < 200 && c.height < 100, "{}x{}", c.width, c.height);
        assert_eq!(c.width % 32, 0);
        // Every cell keeps its world position and value.
        for (x, y) in [(150, 190), (259, 209), (200, 200), (140, 185)] {
            let p = g.cell_center(x, y);
            let (cx, cy) = c.cell_of(p).expect("inside the crop");
            assert_eq!(crop.get(cx as i64, cy as i64), grid.get(x as i64, y as i64));
        }
        // At least the margin of unknown cells around the seen part.
        let (cx, cy) = c.cell_of(g.cell_center(150, 190)).unwrap();
        assert!(cx >= 8 && cy >= 8);
        grid.set(0, 0, Occupancy::Free);
        let crop = crop_to_known(&grid, 8, 32);
        let (cx, cy) = crop.geometry.cell_of(g.cell_center(0, 0)).unwrap();
        assert!(cx >= 8 && cy >= 8, "padded beyond the grid's own edge");
        assert_eq!(crop.get(cx as i64 - 1, cy as i64), Occupancy::Unknown);
    }
}
