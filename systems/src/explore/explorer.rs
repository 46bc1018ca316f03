//! One robot's exploration state ([`Explorer`]) and the run's settings
//! ([`ExplorationSettings`]): plain data over the cores (goal selection, distance field,
//! planner, path follower), no ECS in them.

use super::distance_field::{DistanceField, DistanceFieldConfig};
use super::follow::{FollowConfig, FollowStatus, PathFollower};
use super::frontier::FrontierConfig;
use super::goals::{CoordinationConfig, GainModel, GoalConfig, GoalFeedback, GoalSelector};
use super::guard::{Obstacles, ScanMemory};
use crate::planning::{CostConfig, CostPlanner};
use bevy_ecs::prelude::*;
use rove_engine::math::{Pose2, Real, Vec2};
use rove_engine::scene::{ExplorationSpec, GainKind, Strategy};

/// Settings of exploration, one resource for the run.
#[derive(Resource, Clone, Debug)]
pub struct ExplorationSettings {
    /// How goals are chosen. Default `hungarian`.
    pub strategy: Strategy,
    /// The `mmpf` strategy's potential field.
    pub mmpf: MmpfConfig,
    /// The `rrt` strategy's tree.
    pub rrt: RrtConfig,
    /// Seed of the `rrt` strategy's random tree (the scene's seed).
    pub seed: u64,
    /// Single-robot goal choice.
    pub goal: GoalConfig,
    /// Multi-robot assignment.
    pub coordination: CoordinationConfig,
    /// Path following.
    pub follow: FollowConfig,
    /// How far paths and goals keep from walls, metres: the one source of the A* cost map's
    /// inflation, the goal distance field's inflation and the frontiers' goal clearance (their
    /// own clearance fields are overridden by it, see [`ExplorationSettings::cost_config`] and
    /// its siblings). Default 0.5 (between the Husky's inscribed 0.285 m and circumscribed
    /// 0.567 m radii, so it can still turn where it stops and still fits 1.2 m doors).
    pub clearance_m: Real,
    /// Frontier detection (its `goal_clearance_m` comes from `clearance_m`).
    pub frontier: FrontierConfig,
    /// Distance field used for goal costs (its `inflation_m` comes from `clearance_m`).
    pub field: DistanceFieldConfig,
    /// A* cost map (its inflation radius comes from `clearance_m`).
    pub cost: CostConfig,
    /// Goals are reconsidered this often, seconds (and at once when a robot reaches or fails
    /// its goal). Default 1.0.
    pub replan_period_secs: f64,
    /// Coverage is measured this often, seconds. Default 0.5.
    pub coverage_period_secs: f64,
    /// The robots' maps are merged (and the shared frontiers found) at most this often,
    /// seconds. Default 0.5 (goals are reconsidered every `replan_period_secs`).
    pub merge_period_secs: f64,
    /// End the run once the union coverage reaches this fraction. Default none.
    pub stop_at_coverage: Option<f64>,
    /// The run ends when every robot has found nothing to explore for this long, seconds.
    /// Default 65 (longer than the goal blacklist lasts, so blacklisted goals get retried).
    pub exhausted_for_secs: f64,
    /// A robot with a goal that stays within 0.5 m of one spot this long is stalled (counted in
    /// its metrics); stalled while its motion guard finds no safe motion at all, it is wedged,
    /// and the run ends when every exploring robot is, seconds. Default 60.
    pub wedged_after_secs: f64,
}

impl Default for ExplorationSettings {
    /// The cores' defaults, with a clearance for a Husky (see `clearance_m`).
    fn default() -> Self {
        let clearance_m = 0.5;
        let mut cost = CostConfig::default();
        cost.inflation.inscribed_radius_m = clearance_m;
        Self {
            strategy: Strategy::Hungarian,
            mmpf: MmpfConfig::default(),
            rrt: RrtConfig::default(),
            seed: 1,
            clearance_m,
            goal: GoalConfig::default(),
            coordination: CoordinationConfig::default(),
            follow: FollowConfig::default(),
            frontier: FrontierConfig {
                goal_clearance_m: clearance_m,
                ..FrontierConfig::default()
            },
            field: DistanceFieldConfig {
                inflation_m: clearance_m,
                start_search_m: 1.0,
                ..DistanceFieldConfig::default()
            },
            cost,
            replan_period_secs: 1.0,
            coverage_period_secs: 0.5,
            merge_period_secs: 0.5,
            stop_at_coverage: None,
            exhausted_for_secs: 65.0,
            wedged_after_secs: 60.0,
        }
    }
}

/// The `mmpf` strategy's potential field: a robot's potential at a frontier is its path
/// length there minus the frontier's gain (times `1 / cost_weight`), plus `repulsion_m` for
/// each teammate closer to the frontier than `radius_m` (scaled by how much closer).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MmpfConfig {
    /// A teammate closer than this to a frontier repels, metres. Default 7 (twice a 3.5 m
    /// gain radius).
    pub radius_m: Real,
    /// The repulsion of a teammate standing at the frontier, metres of path. Default 5.
    pub repulsion_m: Real,
}

impl Default for MmpfConfig {
    fn default() -> Self {
        Self {
            radius_m: 7.0,
            repulsion_m: 5.0,
        }
    }
}

/// The `rrt` strategy's tree.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RrtConfig {
    /// Growth steps per goal round. Default 400.
    pub iterations: u32,
    /// Step length, metres. Default 0.5.
    pub step_m: Real,
}

impl Default for RrtConfig {
    fn default() -> Self {
        Self {
            iterations: 400,
            step_m: 0.5,
        }
    }
}

impl ExplorationSettings {
    /// The settings of a scene's `exploration` section, for robots whose LiDAR reaches
    /// `lidar_range_m` (the gain radius unless the section gives one), with `seed` for the
    /// strategies that draw random numbers.
    pub fn from_spec(spec: &ExplorationSpec, lidar_range_m: Real, seed: u64) -> Self {
        let mut s = Self {
            strategy: spec.strategy,
            seed,
            ..Self::default()
        };
        let radius = spec.gain_radius_m.unwrap_or(lidar_range_m);
        s.goal.gain = match spec.gain {
            GainKind::Visible => GainModel::Visible {
                range_m: radius,
                rays: 90,
            },
            GainKind::Disc => GainModel::UnknownArea {
                radius_m: radius,
                cap_m2: 0.7 * core::f32::consts::PI * radius * radius,
                stride: ((radius / 3.0).ceil() as u32 * 2).max(2),
            },
            GainKind::FrontierLength => GainModel::FrontierLength,
        };
        s.goal.cost_weight_per_m = spec.cost_weight_per_m;
        s.goal.switch_margin = spec.hysteresis;
        s.coordination.cost_weight_per_m = spec.cost_weight_per_m;
        s.coordination.keep_bonus = spec.hysteresis;
        s.coordination.sensor_range_m = radius;
        s.mmpf = MmpfConfig {
            radius_m: spec.repulsion_radius_m.unwrap_or(2.0 * radius),
            repulsion_m: spec.repulsion_m,
        };
        s.rrt = RrtConfig {
            iterations: spec.rrt_iterations,
            step_m: spec.rrt_step_m,
        };
        s
    }

    /// The A* cost map's settings, inflated by `clearance_m`.
    pub fn cost_config(&self) -> CostConfig {
        let mut cost = self.cost;
        cost.inflation.inscribed_radius_m = self.clearance_m;
        cost
    }

    /// The goal distance field's settings, inflated by `clearance_m`.
    pub fn field_config(&self) -> DistanceFieldConfig {
        DistanceFieldConfig {
            inflation_m: self.clearance_m,
            ..self.field
        }
    }

    /// Frontier detection's settings, goals kept `clearance_m` from walls.
    pub fn frontier_config(&self) -> FrontierConfig {
        FrontierConfig {
            goal_clearance_m: self.clearance_m,
            ..self.frontier
        }
    }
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
    pub(crate) planner: CostPlanner,
    /// The current path, world metres.
    pub path: Vec<Vec2>,
    /// The current goal, world metres.
    pub target: Option<Vec2>,
    pub(crate) feedback: GoalFeedback,
    pub(crate) needs_plan: bool,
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
    /// What the motion guard checks commands against (reused buffer).
    pub(crate) obstacles: Obstacles,
    /// The recent scan returns near teammates, for the guard's blind sector.
    pub(crate) scan_memory: ScanMemory,
    /// Where and since when (sim seconds) the robot has stayed within
    /// [`WEDGED_RADIUS_M`] while it had a goal.
    pub(crate) still_since: Option<(Vec2, f64)>,
    /// Seconds spent stalled: with a goal, yet within [`WEDGED_RADIUS_M`] of one spot for
    /// longer than [`ExplorationSettings::wedged_after_secs`] (counted from that point on).
    pub stalled_secs: f64,
    /// When and where the robot was first found wedged (stalled, and the motion guard finds no
    /// safe motion at all), sim seconds.
    pub first_wedged: Option<(f64, Vec2)>,
    /// True while the robot is wedged.
    pub is_wedged: bool,
    /// What the path follower did at its last step (`Idle` before the first).
    pub follow_status: FollowStatus,
}

/// A robot that stays within this distance of one spot while it has a goal is not getting
/// anywhere, metres.
pub const WEDGED_RADIUS_M: Real = 0.5;

impl Explorer {
    /// An explorer with `settings` (the follower reads the robot's body as it is at each step).
    pub fn new(settings: &ExplorationSettings) -> Self {
        Self {
            selector: GoalSelector::new(settings.goal),
            follower: PathFollower::new(settings.follow),
            field: DistanceField::new(settings.field_config()),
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
            obstacles: Obstacles::default(),
            scan_memory: ScanMemory::default(),
            still_since: None,
            stalled_secs: 0.0,
            first_wedged: None,
            is_wedged: false,
            follow_status: FollowStatus::Idle,
        }
    }

    /// Tracks whether the robot at `position` is getting anywhere at `now` (sim seconds, ticks
    /// of `dt_secs`): with a goal, moving less than [`WEDGED_RADIUS_M`] for longer than
    /// `after_secs` makes it stalled; stalled while its motion guard finds no safe motion at all
    /// (`cannot_move`), wedged. Time without a goal does not count, but does not restart the
    /// count either: a robot whose every recovery fails at once and whose every replan succeeds
    /// has no path for a tick now and then, and is still going nowhere.
    pub fn track_progress(
        &mut self,
        now: f64,
        dt_secs: f64,
        position: Vec2,
        after_secs: f64,
        cannot_move: bool,
    ) {
        let busy = self.target.is_some() || self.commanded_goal.is_some() || !self.path.is_empty();
        let (anchor, since) = *self.still_since.get_or_insert((position, now));
        if (position - anchor).length() > WEDGED_RADIUS_M {
            self.still_since = Some((position, now));
            self.is_wedged = false;
            return;
        }
        if !busy {
            // Idle: the clock of this spot stops (and a wedged robot waiting for a plan is still
            // wedged).
            self.still_since = Some((anchor, since + dt_secs));
            return;
        }
        if now - since > after_secs {
            self.stalled_secs += dt_secs;
            self.is_wedged = cannot_move;
            if self.is_wedged && self.first_wedged.is_none() {
                self.first_wedged = Some((now, position));
            }
        }
    }

    /// Moves the goal, the path and the progress tracking by `new_from_old`: the robot's map
    /// frame was aligned with a team's (unknown starts), so they keep pointing at the same
    /// places. The goal selector starts afresh (its blacklist is of the old frame's places).
    pub fn move_frame(&mut self, new_from_old: &Pose2) {
        let moved = |p: &mut Vec2| *p = new_from_old.transform_point(*p);
        self.path.iter_mut().for_each(moved);
        self.target.as_mut().map(moved);
        self.commanded_goal.as_mut().map(moved);
        if let Some((p, _)) = &mut self.still_since {
            moved(p);
        }
        self.follower.move_frame(new_from_old);
        self.selector = GoalSelector::new(self.selector.config);
    }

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_robot_that_replans_in_place_is_still_found_stalled_and_an_idle_one_is_not() {
        let settings = ExplorationSettings::default();
        let dt = 0.025;
        let after = settings.wedged_after_secs;
        let ticks = ((after + 30.0) / dt) as usize;
        // Busy three ticks in four, idle (no path, replanning) the fourth, never moving.
        let mut cycling = Explorer::new(&settings);
        for i in 0..ticks {
            let now = i as f64 * dt;
            if i % 4 == 3 {
                cycling.path.clear();
            } else {
                cycling.path = vec![Vec2::ZERO, Vec2::new(3.0, 0.0)];
            }
            cycling.track_progress(now, dt, Vec2::new(1.0, 1.0), after, true);
        }
        assert!(
            cycling.is_wedged,
            "stalled for 3/4 of 90 s, the guard finding nothing"
        );
        assert!(cycling.stalled_secs > 5.0, "{}", cycling.stalled_secs);
        assert!(cycling.first_wedged.is_some());
        // Idle all along (nothing to do), never moving: never stalled.
        let mut idle = Explorer::new(&settings);
        for i in 0..ticks {
            idle.track_progress(i as f64 * dt, dt, Vec2::new(1.0, 1.0), after, true);
        }
        assert!(!idle.is_wedged && idle.stalled_secs == 0.0);
        // Moving on: the count starts again.
        let mut moving = Explorer::new(&settings);
        moving.path = vec![Vec2::ZERO, Vec2::new(30.0, 0.0)];
        for i in 0..ticks {
            let x = i as Real * dt as Real * 0.5;
            moving.track_progress(i as f64 * dt, dt, Vec2::new(x, 0.0), after, true);
        }
        assert!(!moving.is_wedged && moving.stalled_secs == 0.0);
    }
}
