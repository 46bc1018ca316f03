//! The thin ECS adapter of exploration: merge the robots' SLAM maps into a shared map, find
//! its frontiers, give each robot a goal (one robot: [`GoalSelector`]; several: an optimal
//! Hungarian assignment over the shared frontiers), plan a path with A* on the inflated map,
//! follow it with pure pursuit, and measure coverage against the ground truth.
//!
//! Everything here reads only the robots' estimated poses and SLAM maps; the ground truth is
//! read by `measure_coverage` alone, to score.

use super::coverage::{CoverageSample, CoverageTracker, GroundTruthCoverage};
use super::distance_field::{DistanceField, DistanceFieldConfig};
use super::follow::{FollowConfig, FollowStatus, PathFollower};
use super::frontier::{FrontierConfig, FrontierMap};
use super::goals::{
    AssignmentProblem, CoordinationConfig, GoalConfig, GoalDecision, GoalFeedback, GoalSelector,
    assign_hungarian, assignment_costs, information_gain,
};
use super::merge::merge_trinary;
use crate::control::{WaypointTour, follow_waypoints};
use crate::planning::{CostConfig, CostGrid, CostPlanner};
use crate::record::MapSnapshot;
use crate::slam::system::{SlamState, update_maps};
use bevy_ecs::prelude::*;
use rayon::prelude::*;
use rove_engine::components::{
    Body, BodyVelocity, EstimatedPose, GroundTruthMap, Robot, RunOutcome, SimClock, VelocityCommand,
};
use rove_engine::grid::OccupancyGrid;
use rove_engine::math::{Real, Vec2};
use rove_engine::scan::LaserScan;
use rove_engine::sim::SimSystems;
use std::sync::Arc;

/// Settings of exploration, one resource for the run.
#[derive(Resource, Clone, Debug)]
pub struct ExplorationSettings {
    /// Single-robot goal choice.
    pub goal: GoalConfig,
    /// Multi-robot assignment.
    pub coordination: CoordinationConfig,
    /// Path following.
    pub follow: FollowConfig,
    /// Frontier detection.
    pub frontier: FrontierConfig,
    /// Distance field used for goal costs.
    pub field: DistanceFieldConfig,
    /// A* cost map (inflation).
    pub cost: CostConfig,
    /// Goals are reconsidered this often, seconds (and at once when a robot reaches or fails
    /// its goal). Default 1.0.
    pub replan_period_secs: f64,
    /// Coverage is measured this often, seconds. Default 0.5.
    pub coverage_period_secs: f64,
    /// End the run once the union coverage reaches this fraction. Default none.
    pub stop_at_coverage: Option<f64>,
    /// The run ends when every robot has found nothing to explore for this long, seconds.
    /// Default 65 (longer than the goal blacklist lasts, so blacklisted goals get retried).
    pub exhausted_for_secs: f64,
}

impl Default for ExplorationSettings {
    /// The cores' defaults, with clearances for a Husky: paths keep 0.5 m (between the
    /// inscribed 0.285 m and circumscribed 0.567 m radii, so the robot can still turn where it
    /// stops and still fits 1.2 m doors), goals 0.5 m from walls.
    fn default() -> Self {
        let mut cost = CostConfig::default();
        cost.inflation.inscribed_radius_m = 0.5;
        Self {
            goal: GoalConfig::default(),
            coordination: CoordinationConfig::default(),
            follow: FollowConfig::default(),
            frontier: FrontierConfig {
                goal_clearance_m: 0.5,
                ..FrontierConfig::default()
            },
            field: DistanceFieldConfig {
                inflation_m: 0.5,
                start_search_m: 1.0,
                ..DistanceFieldConfig::default()
            },
            cost,
            replan_period_secs: 1.0,
            coverage_period_secs: 0.5,
            stop_at_coverage: None,
            exhausted_for_secs: 65.0,
        }
    }
}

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
    cost: Option<CostGrid>,
    cost_version: u64,
}

/// One robot's exploration state.
#[derive(Component)]
pub struct Explorer {
    /// Goal choice with hysteresis and blacklist.
    pub selector: GoalSelector,
    /// Pure pursuit with recovery.
    pub follower: PathFollower,
    /// Distance field from the robot over the shared map (goal costs).
    pub field: DistanceField,
    planner: CostPlanner,
    /// The current path, world metres.
    pub path: Vec<Vec2>,
    /// The current goal, world metres.
    pub target: Option<Vec2>,
    feedback: GoalFeedback,
    needs_plan: bool,
    /// True once no reachable frontier is left for this robot.
    pub exhausted: bool,
    /// Since when (sim seconds) the robot has found nothing to explore.
    pub exhausted_since: Option<f64>,
    /// Goals chosen so far.
    pub goals_chosen: u32,
    /// Plans that failed (no path).
    pub plan_failures: u32,
    /// A goal given from outside (a scene event): driven to along an A* path on the shared
    /// map instead of a frontier, then exploration resumes.
    pub commanded_goal: Option<Vec2>,
}

impl Explorer {
    /// An explorer for a robot of `body` with `settings`.
    pub fn new(settings: &ExplorationSettings, body: &Body) -> Self {
        Self {
            selector: GoalSelector::new(settings.goal),
            follower: PathFollower::new(settings.follow, body.0),
            field: DistanceField::new(settings.field),
            planner: CostPlanner::new(),
            path: Vec::new(),
            target: None,
            feedback: GoalFeedback::None,
            needs_plan: true,
            exhausted: false,
            exhausted_since: None,
            goals_chosen: 0,
            plan_failures: 0,
            commanded_goal: None,
        }
    }
}

impl Explorer {
    /// Drops the current goal and path and asks for a new plan (used when a scripted goal
    /// overrides exploration, so the robot replans from where it is when it resumes).
    pub fn interrupt(&mut self) {
        self.commanded_goal = None;
        self.follower.clear();
        self.path.clear();
        self.target = None;
        self.feedback = GoalFeedback::None;
        self.needs_plan = true;
    }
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

/// Merges the robots' maps and refreshes the frontiers when any map changed (the `Map` phase,
/// after `update_maps`).
pub fn merge_maps(
    settings: Res<ExplorationSettings>,
    mut shared: ResMut<SharedMap>,
    robots: Query<(&Robot, &SlamState, &EstimatedPose, &Body)>,
) {
    let mut rows = crate::rows::gather(robots.iter());
    rows.sort_by_key(|r| r.0.index);
    let versions: Vec<u64> = rows.iter().map(|r| r.1.map_version).collect();
    if versions == shared.versions {
        return;
    }
    let grids: Vec<&OccupancyGrid> = rows.iter().filter_map(|r| r.1.grid.as_ref()).collect();
    if grids.is_empty() {
        return;
    }
    let merged = if grids.len() == 1 {
        Some(grids[0].clone())
    } else {
        merge_trinary(&grids).ok()
    };
    let Some(merged) = merged else { return };
    // A SLAM map ends where observation ends; frontiers at its edge need unknown cells beyond.
    let mut merged = pad_with_unknown(&merged, 8);
    // The robots see each other as obstacles; the team knows where its members are, so their
    // bodies are not obstacles to plan around (their maps keep them until scans clear them).
    for (_, _, estimate, body) in &rows {
        clear_footprint(
            &mut merged,
            &estimate.0,
            body.0.half_extents_m() + Vec2::splat(0.15),
        );
    }
    let frontiers = shared
        .frontiers
        .get_or_insert_with(|| FrontierMap::new(settings.frontier));
    frontiers.update(&merged, None);
    shared.grid = Some(merged);
    shared.versions = versions;
    shared.version += 1;
}

/// `grid` with `margin` unknown cells added on every side.
fn pad_with_unknown(grid: &OccupancyGrid, margin: u32) -> OccupancyGrid {
    let g = grid.geometry;
    let geometry = rove_engine::grid::GridGeometry::new(
        g.origin_m - Vec2::splat(margin as Real * g.cell_m),
        g.cell_m,
        g.width + 2 * margin,
        g.height + 2 * margin,
    );
    let mut out = OccupancyGrid::filled(geometry, rove_engine::grid::Occupancy::Unknown);
    for y in 0..g.height {
        let src = g.index(0, y);
        let dst = geometry.index(margin, y + margin);
        out.cells[dst..dst + g.width as usize]
            .copy_from_slice(&grid.cells[src..src + g.width as usize]);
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

fn exploring(tour: Option<&WaypointTour>) -> bool {
    tour.is_none_or(|t| t.is_done())
}

/// Plans a path for `explorer` to `goal` on the cost map, falling back to the distance field's
/// path; on failure the goal is reported as failed.
fn plan_to(explorer: &mut Explorer, cost: &CostGrid, from: Vec2, goal: Vec2, now: f64) {
    explorer.target = Some(goal);
    explorer.goals_chosen += 1;
    let mut path = std::mem::take(&mut explorer.path);
    let planned = explorer
        .planner
        .plan_into(cost, from, goal, &mut path)
        .is_ok()
        || explorer.field.extract_path(goal, &mut path);
    if planned && path.len() >= 2 {
        explorer.follower.set_path(&path);
    } else {
        explorer.plan_failures += 1;
        explorer.selector.report_failure(goal, now);
        explorer.follower.clear();
        path.clear();
    }
    explorer.path = path;
}

/// Gives the robots goals and paths (the `Plan` phase): every `replan_period_secs`, or at once
/// when a robot reached or failed its goal.
pub fn assign_goals(
    clock: Res<SimClock>,
    settings: Res<ExplorationSettings>,
    mut shared: ResMut<SharedMap>,
    mut last_round: Local<Option<f64>>,
    mut robots: Query<(&Robot, &EstimatedPose, Option<&WaypointTour>, &mut Explorer)>,
) {
    let now = clock.time_secs();
    let mut rows: Vec<_> = robots.iter_mut().filter(|r| exploring(r.2)).collect();
    rows.sort_by_key(|r| r.0.index);
    let urgent = rows.iter().any(|r| r.3.needs_plan);
    let due = last_round.is_none_or(|t| now - t >= settings.replan_period_secs - 1e-9);
    if rows.is_empty() || !(urgent || due) {
        return;
    }
    let shared = &mut *shared;
    let (Some(grid), Some(frontiers)) = (&shared.grid, &shared.frontiers) else {
        return;
    };
    *last_round = Some(now);
    if shared.cost.is_none() || shared.cost_version != shared.version {
        shared.cost = Some(CostGrid::build(grid, &settings.cost));
        shared.cost_version = shared.version;
    }
    let Some(cost) = &shared.cost else { return };
    // Commanded goals first: planned on the shared map, outside the frontier assignment.
    for (_, estimate, _, explorer) in rows.iter_mut() {
        let explorer = &mut **explorer;
        if let Some(goal) = explorer.commanded_goal {
            explorer.exhausted = false;
            let needs_plan = std::mem::replace(&mut explorer.needs_plan, false);
            explorer.feedback = GoalFeedback::None;
            if needs_plan || explorer.path.is_empty() {
                plan_to(explorer, cost, estimate.0.translation(), goal, now);
                if explorer.path.is_empty() {
                    // No path to it on the map: give it up and explore again.
                    explorer.commanded_goal = None;
                    explorer.needs_plan = true;
                }
            }
        }
    }
    rows.retain(|r| r.3.commanded_goal.is_none());
    if rows.is_empty() {
        return;
    }
    if rows.len() == 1 {
        let (_, estimate, _, explorer) = &mut rows[0];
        let explorer = &mut **explorer;
        let position = estimate.0.translation();
        let feedback = std::mem::replace(&mut explorer.feedback, GoalFeedback::None);
        let needs_plan = std::mem::replace(&mut explorer.needs_plan, false);
        let decision = explorer.selector.decide(
            now,
            grid,
            frontiers,
            position,
            &mut explorer.field,
            feedback,
        );
        match decision {
            GoalDecision::New { goal, .. } => {
                explorer.exhausted = false;
                plan_to(explorer, cost, position, goal.goal_m, now);
            }
            GoalDecision::Keep(goal) => {
                explorer.exhausted = false;
                if needs_plan || explorer.path.is_empty() {
                    plan_to(explorer, cost, position, goal.goal_m, now);
                }
            }
            GoalDecision::Exhausted { .. } => {
                explorer.exhausted = true;
                explorer.target = None;
                explorer.follower.clear();
                explorer.path.clear();
            }
        }
        return;
    }
    // Several robots: one distance field each over the shared map, then an optimal assignment.
    rows.par_iter_mut().for_each(|(_, estimate, _, explorer)| {
        explorer.field.compute(grid, estimate.0.translation());
    });
    let blacklist_radius = settings.goal.blacklist_radius_m;
    let targets: Vec<(Vec2, Real)> = frontiers
        .frontiers()
        .iter()
        .filter(|f| {
            !rows.iter().any(|r| {
                r.3.selector
                    .blacklist()
                    .contains(f.goal_m, blacklist_radius)
            })
        })
        .map(|f| (f.goal_m, information_gain(&settings.goal.gain, grid, f)))
        .collect();
    let targets_m: Vec<Vec2> = targets.iter().map(|t| t.0).collect();
    let gains: Vec<Real> = targets.iter().map(|t| t.1).collect();
    let fields: Vec<DistanceField> = rows
        .iter_mut()
        .map(|r| std::mem::replace(&mut r.3.field, DistanceField::new(settings.field)))
        .collect();
    let costs = assignment_costs(&fields, &targets_m);
    for (row, field) in rows.iter_mut().zip(fields) {
        row.3.field = field;
    }
    let match_m = settings.goal.goal_match_m;
    let current: Vec<Option<usize>> = rows
        .iter()
        .map(|r| {
            r.3.target.and_then(|t| {
                targets_m
                    .iter()
                    .enumerate()
                    .filter(|(_, p)| (**p - t).length() < match_m)
                    .min_by(|a, b| (*a.1 - t).length().total_cmp(&(*b.1 - t).length()))
                    .map(|(i, _)| i)
            })
        })
        .collect();
    let problem = AssignmentProblem {
        targets_m: &targets_m,
        gains: &gains,
        costs_m: &costs,
        robots: rows.len(),
        current: &current,
    };
    let assignment = assign_hungarian(&settings.coordination, &problem);
    for (k, (_, estimate, _, explorer)) in rows.iter_mut().enumerate() {
        let explorer = &mut **explorer;
        let position = estimate.0.translation();
        let failed = matches!(
            explorer.feedback,
            GoalFeedback::FollowFailed | GoalFeedback::PathBlocked
        );
        if failed && let Some(t) = explorer.target {
            explorer.selector.report_failure(t, now);
        }
        explorer.feedback = GoalFeedback::None;
        let needs_plan = std::mem::replace(&mut explorer.needs_plan, false);
        match assignment.get(k).copied().flatten() {
            Some(i) => {
                explorer.exhausted = false;
                let same = current[k] == Some(i);
                if !same || needs_plan || explorer.path.is_empty() {
                    plan_to(explorer, cost, position, targets_m[i], now);
                }
            }
            None => {
                // Not assigned (more robots than frontiers, or nothing reachable in the
                // assignment): choose on its own rather than stand idle.
                let decision = explorer.selector.decide(
                    now,
                    grid,
                    frontiers,
                    position,
                    &mut explorer.field,
                    GoalFeedback::None,
                );
                match decision.goal() {
                    Some(goal) => {
                        explorer.exhausted = false;
                        let goal_m = goal.goal_m;
                        if explorer
                            .target
                            .is_none_or(|t| (t - goal_m).length() > match_m)
                            || needs_plan
                            || explorer.path.is_empty()
                        {
                            plan_to(explorer, cost, position, goal_m, now);
                        }
                    }
                    None => {
                        explorer.exhausted = true;
                        explorer.target = None;
                        explorer.follower.clear();
                        explorer.path.clear();
                    }
                }
            }
        }
    }
}

/// Drives every exploring robot along its path (the `Act` phase), reading only its estimate
/// and its own scan.
#[expect(
    clippy::type_complexity,
    reason = "a system's query names the components it touches"
)]
pub fn follow_paths(
    clock: Res<SimClock>,
    mut robots: Query<(
        &EstimatedPose,
        &BodyVelocity,
        &LaserScan,
        Option<&WaypointTour>,
        &mut Explorer,
        &mut VelocityCommand,
    )>,
) {
    let now = clock.time_secs();
    for (estimate, velocity, scan, tour, mut explorer, mut command) in &mut robots {
        if !exploring(tour) {
            continue;
        }
        if explorer.exhausted {
            explorer.exhausted_since.get_or_insert(now);
        } else {
            explorer.exhausted_since = None;
        }
        let out = explorer
            .follower
            .step(now, &estimate.0, *velocity, Some(scan));
        *command = out.command;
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
pub fn measure_coverage(
    clock: Res<SimClock>,
    settings: Res<ExplorationSettings>,
    mut coverage: ResMut<CoverageState>,
    mut outcome: ResMut<RunOutcome>,
    robots: Query<(&Robot, &SlamState, Option<&Explorer>, Option<&WaypointTour>)>,
) {
    let now = clock.time_secs();
    if now - coverage.last_secs < settings.coverage_period_secs - 1e-9 && clock.tick > 0 {
        return;
    }
    coverage.last_secs = now;
    let mut rows = crate::rows::gather(robots.iter());
    rows.sort_by_key(|r| r.0.index);
    let grids: Vec<&OccupancyGrid> = rows.iter().filter_map(|r| r.1.grid.as_ref()).collect();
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
    }
}

/// Makes every robot explore: inserts the resources and gives each robot an [`Explorer`].
/// Robots need [`SlamState`] (see [`crate::slam::system::attach_slam`]).
pub fn attach_exploration(world: &mut World, settings: ExplorationSettings) {
    let truth = world.resource::<GroundTruthMap>().grid.clone();
    let robots: Vec<(Entity, Body)> = world
        .query::<(Entity, &Body)>()
        .iter(world)
        .map(|(e, b)| (e, *b))
        .collect();
    for (entity, body) in robots {
        world
            .entity_mut(entity)
            .insert(Explorer::new(&settings, &body));
    }
    world.insert_resource(CoverageState {
        ground_truth: GroundTruthCoverage::new(&truth),
        tracker: CoverageTracker::new(),
        latest: CoverageSample::default(),
        last_secs: f64::NEG_INFINITY,
    });
    world.insert_resource(SharedMap::default());
    world.insert_resource(settings);
}

/// Adds the exploration systems to a tick schedule.
pub fn add_exploration_systems(schedule: &mut Schedule) {
    schedule.add_systems(merge_maps.in_set(SimSystems::Map).after(update_maps));
    schedule.add_systems(assign_goals.in_set(SimSystems::Plan));
    schedule.add_systems(follow_paths.in_set(SimSystems::Act).after(follow_waypoints));
    schedule.add_systems(measure_coverage.in_set(SimSystems::Record));
}

/// Puts the exploration streams into the recording frame: each robot's plan, SLAM map and the
/// frontiers it may choose from, the merged map and the coverage (the `Record` phase, gather set).
pub fn gather_exploration_streams(
    mut frame: ResMut<crate::record::RecordFrame>,
    shared: Option<Res<SharedMap>>,
    coverage: Option<Res<CoverageState>>,
    robots: Query<(&Robot, &SlamState, Option<&Explorer>)>,
) {
    let frame = &mut *frame;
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
            r.map = Some(Arc::new(MapSnapshot::from_grid(grid)));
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
