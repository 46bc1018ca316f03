//! One robot's goal choice: [`GoalSelector`] scores every frontier by utility = gain - lambda *
//! path cost, keeps its current goal until another one is better by a margin (hysteresis), counts
//! failures and blacklists places that failed or turned out unreachable ([`Blacklist`], entries
//! expire), and says why it replans ([`ReplanReason`]); [`GoalDecision::Exhausted`] is the
//! termination signal.

use super::gain::{GainModel, information_gain};
use crate::explore::distance_field::PathCost;
use crate::explore::follow::FollowStatus;
use crate::explore::frontier::FrontierMap;
use rove_engine::grid::OccupancyGrid;
use rove_engine::math::{Real, Vec2};

/// Settings of one robot's goal choice.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GoalConfig {
    /// The gain estimate. Default `UnknownArea { radius_m: 3.0, cap_m2: 20.0, stride: 2 }`.
    pub gain: GainModel,
    /// lambda: gain units given up per metre of path. Default 0.5 (m^2 per m).
    pub cost_weight_per_m: Real,
    /// A new goal replaces the current one only when its utility is higher by this much, gain
    /// units. Default 2.0.
    pub switch_margin: Real,
    /// The current goal is still a frontier while a frontier cell lies within this distance of
    /// it, metres. Default 0.5.
    pub goal_match_m: Real,
    /// The goal is reached when the robot is this close to it, metres. Default 0.5.
    pub reached_m: Real,
    /// Radius around a blacklisted goal within which frontier goals are skipped, metres.
    /// Default 1.0.
    pub blacklist_radius_m: Real,
    /// A blacklist entry expires after this long and the goal is retried, seconds. Default 60.
    pub blacklist_timeout_secs: f64,
    /// Failures (blocked path, failed following, no progress, reached but still a frontier) at
    /// one place before it is blacklisted; an unreachable goal is blacklisted at once. Default 2.
    pub failures_before_blacklist: u32,
    /// The goal fails when the path cost to it has not dropped by `progress_min_m` for this
    /// long, seconds. Default 15.
    pub no_progress_secs: f64,
    /// The drop in path cost that counts as progress, metres. Default 0.25.
    pub progress_min_m: Real,
}

impl Default for GoalConfig {
    fn default() -> Self {
        Self {
            gain: GainModel::UnknownArea {
                radius_m: 3.0,
                cap_m2: 20.0,
                stride: 2,
            },
            cost_weight_per_m: 0.5,
            switch_margin: 2.0,
            goal_match_m: 0.5,
            reached_m: 0.5,
            blacklist_radius_m: 1.0,
            blacklist_timeout_secs: 60.0,
            failures_before_blacklist: 2,
            no_progress_secs: 15.0,
            progress_min_m: 0.25,
        }
    }
}

/// Places not to go to for a while.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Blacklist {
    entries: Vec<(Vec2, f64)>,
}

impl Blacklist {
    /// Adds a place that expires at `expires_at_secs`.
    pub fn add(&mut self, point_m: Vec2, expires_at_secs: f64) {
        self.entries.push((point_m, expires_at_secs));
    }

    /// Drops the entries expired at `now_secs`.
    pub fn expire(&mut self, now_secs: f64) {
        self.entries.retain(|e| e.1 > now_secs);
    }

    /// True when a live entry lies within `radius_m` of `point_m`.
    pub fn contains(&self, point_m: Vec2, radius_m: Real) -> bool {
        self.entries
            .iter()
            .any(|(p, _)| (*p - point_m).length() <= radius_m)
    }

    /// The live entries: place and expiry time.
    pub fn entries(&self) -> &[(Vec2, f64)] {
        &self.entries
    }

    /// Number of live entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

/// One scored frontier.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// Index into [`FrontierMap::frontiers`].
    pub frontier_index: usize,
    /// The goal point, world metres.
    pub goal_m: Vec2,
    /// Information gain.
    pub gain: Real,
    /// Path cost, metres; `None` when unreachable.
    pub cost_m: Option<Real>,
    /// True when the goal is blacklisted.
    pub blacklisted: bool,
    /// gain - lambda * cost; `NEG_INFINITY` when unreachable or blacklisted.
    pub utility: Real,
}

/// A goal being driven to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActiveGoal {
    /// The goal point, world metres (stays put while the goal is kept).
    pub goal_m: Vec2,
    /// Index of the frontier it belongs to in the latest [`FrontierMap`].
    pub frontier_index: usize,
    /// Latest utility.
    pub utility: Real,
    /// Latest path cost, metres.
    pub cost_m: Real,
    /// When it was chosen, seconds.
    pub chosen_at_secs: f64,
}

/// What the path follower reports about the current goal.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum GoalFeedback {
    /// Nothing to report.
    #[default]
    None,
    /// The end of the path was reached.
    Reached,
    /// The path is blocked (an obstacle the map did not know, or a robot).
    PathBlocked,
    /// Following failed after recovery (the follower asks for a replan).
    FollowFailed,
}

impl GoalFeedback {
    /// What a follower status means for the goal: `Reached` and `NeedsReplan` (as
    /// `FollowFailed`) are reported, everything else is not (the follower handles being
    /// blocked itself, escalating to `NeedsReplan`).
    pub fn from_follow_status(status: FollowStatus) -> Self {
        match status {
            FollowStatus::Reached => GoalFeedback::Reached,
            FollowStatus::NeedsReplan => GoalFeedback::FollowFailed,
            _ => GoalFeedback::None,
        }
    }
}

/// Why a new goal was chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ReplanReason {
    /// There was no goal.
    NoGoal,
    /// The goal was reached.
    GoalReached,
    /// The goal is no longer next to a frontier.
    GoalDisappeared,
    /// No path leads to the goal any more (blacklisted).
    GoalUnreachable,
    /// The follower found the path blocked.
    PathBlocked,
    /// The follower gave up after recovery.
    FollowFailed,
    /// No progress towards the goal for [`GoalConfig::no_progress_secs`].
    NoProgress,
    /// Another frontier became better by more than the switch margin.
    BetterGoal,
}

/// The outcome of one goal-choice step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GoalDecision {
    /// Keep driving to the current goal (the path may be kept).
    Keep(ActiveGoal),
    /// Drive to a new goal: plan a new path.
    New {
        /// The new goal.
        goal: ActiveGoal,
        /// Why the old one (if any) was dropped.
        reason: ReplanReason,
    },
    /// No reachable, non-blacklisted frontier is left: exploration is done (unless
    /// blacklist entries expire: see [`GoalSelector::blacklist`]).
    Exhausted {
        /// Why the last goal (if any) was dropped.
        reason: ReplanReason,
    },
}

impl GoalDecision {
    /// The goal to drive to, if any.
    pub fn goal(&self) -> Option<&ActiveGoal> {
        match self {
            GoalDecision::Keep(goal) | GoalDecision::New { goal, .. } => Some(goal),
            GoalDecision::Exhausted { .. } => None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Tracked {
    goal: ActiveGoal,
    best_cost_m: Real,
    last_progress_secs: f64,
}

/// One robot's goal choice, with its hysteresis, blacklist and progress state.
#[derive(Clone, Debug, Default)]
pub struct GoalSelector {
    /// The settings.
    pub config: GoalConfig,
    blacklist: Blacklist,
    failures: Vec<(Vec2, u32)>,
    current: Option<Tracked>,
    candidates: Vec<Candidate>,
    goal_points: Vec<Vec2>,
}

impl GoalSelector {
    /// A selector with no goal.
    pub fn new(config: GoalConfig) -> Self {
        Self {
            config,
            ..Self::default()
        }
    }

    /// The current goal, if any.
    pub fn current(&self) -> Option<&ActiveGoal> {
        self.current.as_ref().map(|t| &t.goal)
    }

    /// The blacklist.
    pub fn blacklist(&self) -> &Blacklist {
        &self.blacklist
    }

    /// The candidates scored by the last [`GoalSelector::decide`], in frontier order.
    pub fn candidates(&self) -> &[Candidate] {
        &self.candidates
    }

    /// Drops the current goal without blacklisting it.
    pub fn clear_goal(&mut self) {
        self.current = None;
    }

    /// Records a failure at `goal_m`; blacklists the place once it failed
    /// [`GoalConfig::failures_before_blacklist`] times.
    pub fn report_failure(&mut self, goal_m: Vec2, now_secs: f64) {
        let radius = self.config.blacklist_radius_m;
        let count = match self
            .failures
            .iter_mut()
            .find(|(p, _)| (*p - goal_m).length() <= radius)
        {
            Some(entry) => {
                entry.1 += 1;
                entry.1
            }
            None => {
                self.failures.push((goal_m, 1));
                1
            }
        };
        if count >= self.config.failures_before_blacklist {
            self.blacklist_now(goal_m, now_secs);
        }
    }

    /// Blacklists `goal_m` now (and forgets its failures).
    pub fn blacklist_now(&mut self, goal_m: Vec2, now_secs: f64) {
        let radius = self.config.blacklist_radius_m;
        self.failures
            .retain(|(p, _)| (*p - goal_m).length() > radius);
        self.blacklist
            .add(goal_m, now_secs + self.config.blacklist_timeout_secs);
    }

    /// One goal-choice step at `now_secs` for a robot at `robot_m` on its map `grid` with its
    /// frontiers, taking path costs from `path_cost` (one call per step, for every frontier
    /// goal and the current goal).
    pub fn decide(
        &mut self,
        now_secs: f64,
        grid: &OccupancyGrid,
        frontiers: &FrontierMap,
        robot_m: Vec2,
        path_cost: &mut impl PathCost,
        feedback: GoalFeedback,
    ) -> GoalDecision {
        let config = self.config;
        self.blacklist.expire(now_secs);
        self.goal_points.clear();
        self.goal_points
            .extend(frontiers.frontiers().iter().map(|f| f.goal_m));
        if let Some(t) = &self.current {
            self.goal_points.push(t.goal.goal_m);
        }
        let costs = path_cost.cost_to_many(grid, robot_m, &self.goal_points);
        self.candidates.clear();
        for (k, f) in frontiers.frontiers().iter().enumerate() {
            let gain = information_gain(&config.gain, grid, f);
            let cost_m = costs.get(k).copied().flatten();
            let blacklisted = self.blacklist.contains(f.goal_m, config.blacklist_radius_m);
            let utility = match cost_m {
                Some(c) if !blacklisted => gain - config.cost_weight_per_m * c,
                _ => Real::NEG_INFINITY,
            };
            self.candidates.push(Candidate {
                frontier_index: k,
                goal_m: f.goal_m,
                gain,
                cost_m,
                blacklisted,
                utility,
            });
        }

        // Should the current goal be dropped, and why?
        let mut reason = ReplanReason::NoGoal;
        if let Some(mut t) = self.current.take() {
            let cost_now = costs.get(frontiers.frontiers().len()).copied().flatten();
            let matched = frontiers.nearest_frontier(t.goal.goal_m, config.goal_match_m);
            let reached = feedback == GoalFeedback::Reached
                || (robot_m - t.goal.goal_m).length() <= config.reached_m;
            let drop = if reached {
                if matched.is_some() {
                    // Standing at it did not clear it: count that against the place.
                    self.report_failure(t.goal.goal_m, now_secs);
                }
                Some(ReplanReason::GoalReached)
            } else if feedback == GoalFeedback::PathBlocked {
                self.report_failure(t.goal.goal_m, now_secs);
                Some(ReplanReason::PathBlocked)
            } else if feedback == GoalFeedback::FollowFailed {
                self.report_failure(t.goal.goal_m, now_secs);
                Some(ReplanReason::FollowFailed)
            } else if matched.is_none() {
                Some(ReplanReason::GoalDisappeared)
            } else if cost_now.is_none() {
                self.blacklist_now(t.goal.goal_m, now_secs);
                Some(ReplanReason::GoalUnreachable)
            } else if self
                .blacklist
                .contains(t.goal.goal_m, config.blacklist_radius_m)
            {
                Some(ReplanReason::GoalUnreachable)
            } else {
                let cost = cost_now.unwrap_or(Real::INFINITY);
                if cost < t.best_cost_m - config.progress_min_m {
                    t.best_cost_m = cost;
                    t.last_progress_secs = now_secs;
                }
                if now_secs - t.last_progress_secs > config.no_progress_secs {
                    self.report_failure(t.goal.goal_m, now_secs);
                    Some(ReplanReason::NoProgress)
                } else {
                    None
                }
            };
            match drop {
                Some(r) => reason = r,
                None => {
                    let (frontier_index, _) = matched.unwrap_or((0, 0.0));
                    let cost = cost_now.unwrap_or(Real::INFINITY);
                    t.goal.frontier_index = frontier_index;
                    t.goal.cost_m = cost;
                    t.goal.utility =
                        self.candidates[frontier_index].gain - config.cost_weight_per_m * cost;
                    // Hysteresis: switch only to a clearly better frontier elsewhere.
                    let better = self
                        .best_candidate(|c| c.frontier_index != frontier_index)
                        .filter(|c| c.utility > t.goal.utility + config.switch_margin);
                    match better {
                        Some(c) => {
                            let goal = self.adopt(c, now_secs);
                            return GoalDecision::New {
                                goal,
                                reason: ReplanReason::BetterGoal,
                            };
                        }
                        None => {
                            self.current = Some(t);
                            return GoalDecision::Keep(t.goal);
                        }
                    }
                }
            }
        }
        // Dropping the goal may have blacklisted places: skip them now.
        for c in &mut self.candidates {
            if !c.blacklisted && self.blacklist.contains(c.goal_m, config.blacklist_radius_m) {
                c.blacklisted = true;
                c.utility = Real::NEG_INFINITY;
            }
        }
        match self.best_candidate(|_| true) {
            Some(c) => {
                let goal = self.adopt(c, now_secs);
                GoalDecision::New { goal, reason }
            }
            None => GoalDecision::Exhausted { reason },
        }
    }

    /// The candidate of highest finite utility passing `filter`; ties to the lower index.
    fn best_candidate(&self, filter: impl Fn(&Candidate) -> bool) -> Option<Candidate> {
        let mut best: Option<Candidate> = None;
        for c in self
            .candidates
            .iter()
            .filter(|c| c.utility.is_finite() && filter(c))
        {
            if best.is_none_or(|b| c.utility > b.utility) {
                best = Some(*c);
            }
        }
        best
    }

    fn adopt(&mut self, c: Candidate, now_secs: f64) -> ActiveGoal {
        let cost = c.cost_m.unwrap_or(Real::INFINITY);
        let goal = ActiveGoal {
            goal_m: c.goal_m,
            frontier_index: c.frontier_index,
            utility: c.utility,
            cost_m: cost,
            chosen_at_secs: now_secs,
        };
        self.current = Some(Tracked {
            goal,
            best_cost_m: cost,
            last_progress_secs: now_secs,
        });
        goal
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explore::goals::test_support::{corridor, field, frontiers_of};
    use rove_engine::grid::Occupancy;

    #[test]
    fn picks_the_nearer_end_and_keeps_it() {
        let map = corridor();
        let frontiers = frontiers_of(&map);
        assert_eq!(frontiers.frontiers().len(), 2);
        let mut selector = GoalSelector::new(GoalConfig::default());
        let mut costs = field();
        let decision = selector.decide(
            0.0,
            &map,
            &frontiers,
            Vec2::new(3.0, 2.0),
            &mut costs,
            GoalFeedback::None,
        );
        let GoalDecision::New {
            goal,
            reason: ReplanReason::NoGoal,
        } = decision
        else {
            panic!("{decision:?}")
        };
        assert!(goal.goal_m.x < 2.0, "the left end is nearer: {goal:?}");
        // Having driven past the middle, the right end is nearer, but not by the margin yet.
        let decision = selector.decide(
            1.0,
            &map,
            &frontiers,
            Vec2::new(5.5, 2.0),
            &mut costs,
            GoalFeedback::None,
        );
        assert!(
            matches!(decision, GoalDecision::Keep(g) if g.goal_m == goal.goal_m),
            "hysteresis keeps it: {decision:?}"
        );
        // Far to the right, the other end wins by more than the margin.
        let decision = selector.decide(
            2.0,
            &map,
            &frontiers,
            Vec2::new(8.0, 2.0),
            &mut costs,
            GoalFeedback::None,
        );
        assert!(
            matches!(decision, GoalDecision::New { reason: ReplanReason::BetterGoal, goal } if goal.goal_m.x > 8.0),
            "{decision:?}"
        );
    }

    #[test]
    fn failures_blacklist_and_expire() {
        let map = corridor();
        let frontiers = frontiers_of(&map);
        let config = GoalConfig::default();
        let mut selector = GoalSelector::new(config);
        let mut costs = field();
        let robot = Vec2::new(3.0, 2.0);
        let first = *selector
            .decide(0.0, &map, &frontiers, robot, &mut costs, GoalFeedback::None)
            .goal()
            .expect("a goal");
        let d = selector.decide(
            1.0,
            &map,
            &frontiers,
            robot,
            &mut costs,
            GoalFeedback::PathBlocked,
        );
        assert!(
            matches!(d, GoalDecision::New { reason: ReplanReason::PathBlocked, goal } if goal.goal_m == first.goal_m),
            "one failure is forgiven: {d:?}"
        );
        let d = selector.decide(
            2.0,
            &map,
            &frontiers,
            robot,
            &mut costs,
            GoalFeedback::FollowFailed,
        );
        let GoalDecision::New {
            goal,
            reason: ReplanReason::FollowFailed,
        } = d
        else {
            panic!("{d:?}")
        };
        assert!(
            goal.goal_m.x > 8.0,
            "the second failure blacklists the left end: {goal:?}"
        );
        assert_eq!(selector.blacklist().len(), 1);
        selector.report_failure(goal.goal_m, 3.0);
        selector.report_failure(goal.goal_m, 3.0);
        let d = selector.decide(4.0, &map, &frontiers, robot, &mut costs, GoalFeedback::None);
        assert!(
            matches!(d, GoalDecision::Exhausted { .. }),
            "both ends blacklisted: {d:?}"
        );
        let d = selector.decide(
            2.0 + config.blacklist_timeout_secs + 0.5,
            &map,
            &frontiers,
            robot,
            &mut costs,
            GoalFeedback::None,
        );
        assert!(
            matches!(d, GoalDecision::New { goal, .. } if goal.goal_m.x < 2.0),
            "the first entry expired: {d:?}"
        );
    }

    #[test]
    fn disappeared_reached_and_no_progress() {
        let map = corridor();
        let frontiers = frontiers_of(&map);
        let mut selector = GoalSelector::new(GoalConfig {
            gain: GainModel::FrontierLength,
            ..Default::default()
        });
        let mut costs = field();
        let robot = Vec2::new(3.0, 2.0);
        let goal = *selector
            .decide(0.0, &map, &frontiers, robot, &mut costs, GoalFeedback::None)
            .goal()
            .expect("a goal");
        // The left end gets mapped: its frontier disappears.
        let mut explored = map.clone();
        for y in 5..35 {
            for x in 0..10 {
                explored.set(x, y, Occupancy::Free);
            }
            explored.set(0, y, Occupancy::Occupied);
        }
        for x in 0..10 {
            explored.set(x, 4, Occupancy::Occupied);
            explored.set(x, 35, Occupancy::Occupied);
        }
        let fewer = frontiers_of(&explored);
        let d = selector.decide(
            1.0,
            &explored,
            &fewer,
            robot,
            &mut costs,
            GoalFeedback::None,
        );
        assert!(
            matches!(
                d,
                GoalDecision::New {
                    reason: ReplanReason::GoalDisappeared,
                    ..
                }
            ),
            "{d:?}"
        );
        // Standing still for too long is no progress.
        let d = selector.decide(
            20.0,
            &explored,
            &fewer,
            robot,
            &mut costs,
            GoalFeedback::None,
        );
        assert!(
            matches!(
                d,
                GoalDecision::New {
                    reason: ReplanReason::NoProgress,
                    ..
                }
            ),
            "{d:?}"
        );
        // Reaching it.
        let target = selector.current().expect("a goal").goal_m;
        let d = selector.decide(
            21.0,
            &explored,
            &fewer,
            target,
            &mut costs,
            GoalFeedback::None,
        );
        assert!(
            matches!(
                d,
                GoalDecision::New {
                    reason: ReplanReason::GoalReached,
                    ..
                } | GoalDecision::Exhausted {
                    reason: ReplanReason::GoalReached
                }
            ),
            "{d:?}"
        );
        assert!(goal.goal_m.x < 2.0);
    }

    #[test]
    fn closures_are_path_costs() {
        let map = corridor();
        let frontiers = frontiers_of(&map);
        let mut selector = GoalSelector::new(GoalConfig::default());
        let mut straight_line =
            |_: &OccupancyGrid, start: Vec2, goals: &[Vec2]| -> Vec<Option<Real>> {
                goals.iter().map(|g| Some((*g - start).length())).collect()
            };
        let d = selector.decide(
            0.0,
            &map,
            &frontiers,
            Vec2::new(7.0, 2.0),
            &mut straight_line,
            GoalFeedback::None,
        );
        assert!(
            matches!(d, GoalDecision::New { goal, .. } if goal.goal_m.x > 8.0),
            "{d:?}"
        );
    }
}
