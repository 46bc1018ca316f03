//! One robot's exploration state ([`Explorer`]) and the run's settings
//! ([`ExplorationSettings`]): plain data over the cores (goal selection, distance field,
//! planner, path follower), no ECS in them.

use super::distance_field::{DistanceField, DistanceFieldConfig};
use super::follow::{FollowConfig, PathFollower};
use super::frontier::FrontierConfig;
use super::goals::{CoordinationConfig, GoalConfig, GoalFeedback, GoalSelector};
use crate::planning::{CostConfig, CostPlanner};
use bevy_ecs::prelude::*;
use rove_engine::math::{Real, Vec2};

/// Settings of exploration, one resource for the run.
#[derive(Resource, Clone, Debug)]
pub struct ExplorationSettings {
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
    /// End the run once the union coverage reaches this fraction. Default none.
    pub stop_at_coverage: Option<f64>,
    /// The run ends when every robot has found nothing to explore for this long, seconds.
    /// Default 65 (longer than the goal blacklist lasts, so blacklisted goals get retried).
    pub exhausted_for_secs: f64,
}

impl Default for ExplorationSettings {
    /// The cores' defaults, with a clearance for a Husky (see `clearance_m`).
    fn default() -> Self {
        let clearance_m = 0.5;
        let mut cost = CostConfig::default();
        cost.inflation.inscribed_radius_m = clearance_m;
        Self {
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
            stop_at_coverage: None,
            exhausted_for_secs: 65.0,
        }
    }
}

impl ExplorationSettings {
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
}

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
