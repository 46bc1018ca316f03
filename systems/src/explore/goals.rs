//! Goal choice: which frontier a robot drives to.
//!
//! One robot: [`GoalSelector`] scores every frontier by utility = gain - lambda * path cost,
//! keeps its current goal until another one is better by a margin (it never drops a goal that
//! is still a reachable frontier for any other reason), blacklists goals that turned out
//! unreachable or failed repeatedly (entries expire, so the goal is retried later), and says
//! why it replans. [`GoalDecision::Exhausted`] is the termination signal.
//!
//! Several robots: [`assign_greedy_burgard`] (Burgard et al. 2005, "Coordinated multi-robot
//! exploration": each assigned target discounts the utility of the targets its sensor would
//! also cover) and [`assign_hungarian`] (the optimal one-to-one assignment of the same
//! utilities, by Kuhn-Munkres, [`hungarian_min_cost`]). Both are deterministic: ties go to the
//! lower robot index, then the lower target index.

use super::distance_field::{DistanceField, PathCost};
use super::follow::FollowStatus;
use super::frontier::{Frontier, FrontierMap};
use rove_engine::grid::{Occupancy, OccupancyGrid};
use rove_engine::math::{Real, Vec2};

/// How the information gain of a frontier is estimated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GainModel {
    /// The frontier's length, metres (cells times the cell side).
    FrontierLength,
    /// The unknown area within `radius_m` of the goal, m^2, capped at `cap_m2`; every
    /// `stride`-th cell in x and y is counted (and weighted by `stride^2`).
    UnknownArea {
        /// Radius around the goal, metres.
        radius_m: Real,
        /// Largest gain, m^2.
        cap_m2: Real,
        /// Sampling stride in cells (1 counts every cell).
        stride: u32,
    },
}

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

/// The information gain of a frontier under `model`.
pub fn information_gain(model: &GainModel, grid: &OccupancyGrid, frontier: &Frontier) -> Real {
    let g = &grid.geometry;
    match *model {
        GainModel::FrontierLength => frontier.length_m(g),
        GainModel::UnknownArea {
            radius_m,
            cap_m2,
            stride,
        } => {
            let stride = stride.max(1) as i64;
            let (cx, cy) = (frontier.goal_cell.0 as i64, frontier.goal_cell.1 as i64);
            let r = (radius_m / g.cell_m).floor() as i64;
            let r2 = r * r;
            let mut unknown = 0u64;
            // Sample on the lattice of multiples of the stride around the goal cell.
            let start = -(r / stride) * stride;
            let mut dy = start;
            while dy <= r {
                let mut dx = start;
                while dx <= r {
                    if dx * dx + dy * dy <= r2 {
                        let (x, y) = (cx + dx, cy + dy);
                        if g.contains(x, y)
                            && grid.cells[g.index(x as u32, y as u32)] == Occupancy::Unknown
                        {
                            unknown += 1;
                        }
                    }
                    dx += stride;
                }
                dy += stride;
            }
            let area = unknown as Real * (stride * stride) as Real * g.cell_m * g.cell_m;
            area.min(cap_m2)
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

/// Settings of multi-robot assignment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoordinationConfig {
    /// lambda: gain units given up per metre of path. Default 0.5.
    pub cost_weight_per_m: Real,
    /// Sensor range used for the overlap of two targets, metres. Default 3.0.
    pub sensor_range_m: Real,
    /// Fraction of a target's gain removed when another robot is sent to the same place
    /// (scaled by the overlap of the two sensor discs). Default 1.0.
    pub discount: Real,
    /// With more robots than targets, the robots left over share targets (greedy: a target
    /// may be chosen again after discounting). Default true.
    pub allow_shared_targets: bool,
    /// Hysteresis: utility added to each robot's current target
    /// ([`AssignmentProblem::current`]), gain units. Default 2.0.
    pub keep_bonus: Real,
}

impl Default for CoordinationConfig {
    fn default() -> Self {
        Self {
            cost_weight_per_m: 0.5,
            sensor_range_m: 3.0,
            discount: 1.0,
            allow_shared_targets: true,
            keep_bonus: 2.0,
        }
    }
}

/// The inputs of a multi-robot assignment.
#[derive(Clone, Copy, Debug)]
pub struct AssignmentProblem<'a> {
    /// Target points, world metres.
    pub targets_m: &'a [Vec2],
    /// Information gain of each target.
    pub gains: &'a [Real],
    /// Path costs, metres, row-major `robots x targets`; `None` where unreachable.
    pub costs_m: &'a [Option<Real>],
    /// Number of robots (rows).
    pub robots: usize,
    /// Each robot's current target, for hysteresis ([`CoordinationConfig::keep_bonus`]); may be
    /// empty (no robot has one) or shorter than `robots`.
    pub current: &'a [Option<usize>],
}

impl AssignmentProblem<'_> {
    fn cost(&self, robot: usize, target: usize) -> Option<Real> {
        self.costs_m[robot * self.targets_m.len() + target]
    }

    fn bonus(&self, config: &CoordinationConfig, robot: usize, target: usize) -> Real {
        if self.current.get(robot).copied().flatten() == Some(target) {
            config.keep_bonus
        } else {
            0.0
        }
    }
}

/// The row-major `robots x targets` cost matrix of an [`AssignmentProblem`] from one distance
/// field per robot (each computed from that robot's position on the shared map).
pub fn assignment_costs(fields: &[DistanceField], targets_m: &[Vec2]) -> Vec<Option<Real>> {
    fields
        .iter()
        .flat_map(|field| targets_m.iter().map(move |t| field.cost_m_to(*t)))
        .collect()
}

/// The fraction of a disc of radius `r` covered by another disc of radius `r` whose centre is
/// `d` away: 1 at `d = 0`, 0 from `d = 2r` on.
pub fn disc_overlap_fraction(d: Real, r: Real) -> Real {
    if r <= 0.0 || d >= 2.0 * r {
        return 0.0;
    }
    let q = (d / (2.0 * r)).clamp(0.0, 1.0);
    (2.0 / core::f32::consts::PI) * (q.acos() - q * (1.0 - q * q).sqrt())
}

/// Burgard et al. 2005 greedy assignment: repeatedly gives the (robot, target) pair of highest
/// `U_t - lambda * cost` to that robot, then lowers the utility of every target `t'` by
/// `discount * overlap(t, t') * gain_t'`. Returns each robot's target index; `None` for a
/// robot that reaches no target (or finds every target taken when sharing is off).
pub fn assign_greedy_burgard(
    config: &CoordinationConfig,
    problem: &AssignmentProblem,
) -> Vec<Option<usize>> {
    let n_targets = problem.targets_m.len();
    let mut utility: Vec<Real> = problem.gains.to_vec();
    let mut taken = vec![false; n_targets];
    let mut assignment: Vec<Option<usize>> = vec![None; problem.robots];
    for _ in 0..problem.robots {
        let mut best: Option<(usize, usize, Real)> = None;
        for (r, assigned) in assignment.iter().enumerate() {
            if assigned.is_some() {
                continue;
            }
            for t in 0..n_targets {
                if taken[t] && !config.allow_shared_targets {
                    continue;
                }
                let Some(cost) = problem.cost(r, t) else {
                    continue;
                };
                let score =
                    utility[t] - config.cost_weight_per_m * cost + problem.bonus(config, r, t);
                if best.is_none_or(|b| score > b.2) {
                    best = Some((r, t, score));
                }
            }
        }
        let Some((r, t, _)) = best else { break };
        assignment[r] = Some(t);
        taken[t] = true;
        for (k, u) in utility.iter_mut().enumerate() {
            let overlap = disc_overlap_fraction(
                (problem.targets_m[k] - problem.targets_m[t]).length(),
                config.sensor_range_m,
            );
            *u -= config.discount * overlap * problem.gains[k];
        }
    }
    assignment
}

/// The assignment of highest total utility `gain - lambda * cost` with each target given to at
/// most one robot (Kuhn-Munkres). Robots left over when there are more robots than targets get
/// their best target by utility if sharing is allowed. Unreachable pairs are never assigned.
pub fn assign_hungarian(
    config: &CoordinationConfig,
    problem: &AssignmentProblem,
) -> Vec<Option<usize>> {
    let (rows, cols) = (problem.robots, problem.targets_m.len());
    if rows == 0 {
        return Vec::new();
    }
    if cols == 0 {
        return vec![None; rows];
    }
    let mut utilities = vec![None; rows * cols];
    let mut max_abs: f64 = 1.0;
    for r in 0..rows {
        for t in 0..cols {
            if let Some(c) = problem.cost(r, t) {
                let u = (problem.gains[t] - config.cost_weight_per_m * c
                    + problem.bonus(config, r, t)) as f64;
                max_abs = max_abs.max(u.abs());
                utilities[r * cols + t] = Some(u);
            }
        }
    }
    // An unreachable pair costs more than any set of reachable ones.
    let forbidden = max_abs * 4.0 * (rows.max(cols) as f64 + 1.0);
    let cost: Vec<f64> = utilities
        .iter()
        .map(|u| u.map_or(forbidden, |u| -u))
        .collect();
    let mut assignment = hungarian_min_cost(&cost, rows, cols);
    for (r, a) in assignment.iter_mut().enumerate() {
        if let Some(t) = *a
            && utilities[r * cols + t].is_none()
        {
            *a = None;
        }
    }
    if config.allow_shared_targets && rows > cols {
        for r in 0..rows {
            if assignment[r].is_some() {
                continue;
            }
            let mut best: Option<(usize, f64)> = None;
            for t in 0..cols {
                if let Some(u) = utilities[r * cols + t]
                    && best.is_none_or(|b| u > b.1)
                {
                    best = Some((t, u));
                }
            }
            assignment[r] = best.map(|b| b.0);
        }
    }
    assignment
}

/// Kuhn-Munkres (Hungarian algorithm with potentials, O(n^2 m)) on a rectangular `rows x cols`
/// row-major cost matrix: the assignment of least total cost with each row given at most one
/// column and each column at most one row; every row gets a column when `rows <= cols`,
/// otherwise every column gets a row. Returns each row's column. Deterministic: ties go to the
/// lower index. Costs must be finite.
pub fn hungarian_min_cost(cost: &[f64], rows: usize, cols: usize) -> Vec<Option<usize>> {
    assert_eq!(
        cost.len(),
        rows * cols,
        "the cost matrix holds rows * cols entries"
    );
    if rows == 0 || cols == 0 {
        return vec![None; rows];
    }
    if rows > cols {
        let transposed: Vec<f64> = (0..cols * rows)
            .map(|k| cost[(k % rows) * cols + k / rows])
            .collect();
        let by_col = hungarian_min_cost(&transposed, cols, rows);
        let mut by_row = vec![None; rows];
        for (c, r) in by_col.iter().enumerate() {
            if let Some(r) = r {
                by_row[*r] = Some(c);
            }
        }
        return by_row;
    }
    let (n, m) = (rows, cols);
    let a = |i: usize, j: usize| cost[(i - 1) * m + (j - 1)];
    let mut u = vec![0.0f64; n + 1];
    let mut v = vec![0.0f64; m + 1];
    let mut p = vec![0usize; m + 1];
    let mut way = vec![0usize; m + 1];
    let mut minv = vec![0.0f64; m + 1];
    let mut used = vec![false; m + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0usize;
        minv.fill(f64::INFINITY);
        used.fill(false);
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0usize;
            for j in 1..=m {
                if !used[j] {
                    let cur = a(i0, j) - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut by_row = vec![None; n];
    for j in 1..=m {
        if p[j] != 0 {
            by_row[p[j] - 1] = Some(j - 1);
        }
    }
    by_row
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explore::distance_field::DistanceFieldConfig;
    use crate::explore::frontier::FrontierConfig;
    use rove_engine::grid::GridGeometry;
    use rove_engine::rng::RngStream;

    /// A 10 x 4 m corridor of free space, unknown beyond both ends (x < 1 and x >= 9).
    fn corridor() -> OccupancyGrid {
        let mut map = OccupancyGrid::filled(
            GridGeometry::new(Vec2::ZERO, 0.1, 100, 40),
            Occupancy::Unknown,
        );
        for y in 5..35 {
            for x in 10..90 {
                map.set(x, y, Occupancy::Free);
            }
        }
        for x in 10..90 {
            map.set(x, 4, Occupancy::Occupied);
            map.set(x, 35, Occupancy::Occupied);
        }
        map
    }

    fn frontiers_of(map: &OccupancyGrid) -> FrontierMap {
        let mut f = FrontierMap::new(FrontierConfig::default());
        f.update(map, None);
        f
    }

    fn field() -> DistanceField {
        DistanceField::new(DistanceFieldConfig::default())
    }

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

    #[test]
    fn burgard_spreads_robots_out() {
        // Two robots side by side, two targets close together on the left and one far right.
        let targets = [
            Vec2::new(0.0, 0.0),
            Vec2::new(0.5, 0.0),
            Vec2::new(20.0, 0.0),
        ];
        let gains = [10.0, 10.0, 10.0];
        let robots = [Vec2::new(5.0, 0.0), Vec2::new(5.0, 1.0)];
        let costs: Vec<Option<Real>> = robots
            .iter()
            .flat_map(|r| targets.iter().map(move |t| Some((*t - *r).length())))
            .collect();
        let problem = AssignmentProblem {
            targets_m: &targets,
            gains: &gains,
            costs_m: &costs,
            robots: 2,
            current: &[],
        };
        let greedy = assign_greedy_burgard(&CoordinationConfig::default(), &problem);
        assert_eq!(greedy[0], Some(1), "robot 0 takes the nearest target");
        assert_eq!(
            greedy[1],
            Some(2),
            "robot 1 goes far instead of next to robot 0's target: {greedy:?}"
        );
        let no_discount = assign_greedy_burgard(
            &CoordinationConfig {
                discount: 0.0,
                ..Default::default()
            },
            &problem,
        );
        assert_eq!(
            no_discount,
            vec![Some(1), Some(1)],
            "without coordination both go to the same place"
        );
    }

    #[test]
    fn two_robots_on_a_shared_map_take_both_ends() {
        let map = corridor();
        let frontiers = frontiers_of(&map);
        let targets: Vec<Vec2> = frontiers.frontiers().iter().map(|f| f.goal_m).collect();
        let gains: Vec<Real> = frontiers
            .frontiers()
            .iter()
            .map(|f| information_gain(&GainModel::FrontierLength, &map, f))
            .collect();
        // Both robots are nearer the left end; robot 1 only slightly.
        let mut fields = vec![field(), field()];
        fields[0].compute(&map, Vec2::new(3.0, 2.0));
        fields[1].compute(&map, Vec2::new(4.5, 2.0));
        let costs = assignment_costs(&fields, &targets);
        let problem = AssignmentProblem {
            targets_m: &targets,
            gains: &gains,
            costs_m: &costs,
            robots: 2,
            current: &[],
        };
        let config = CoordinationConfig::default();
        assert_eq!(
            assign_greedy_burgard(&config, &problem),
            vec![Some(0), Some(1)],
            "the second robot goes to the other end"
        );
        assert_eq!(assign_hungarian(&config, &problem), vec![Some(0), Some(1)]);
        // Hysteresis: robots already driving to the other ends keep them.
        let current = [Some(1), Some(0)];
        let keep = AssignmentProblem {
            current: &current,
            ..problem
        };
        assert_eq!(
            assign_greedy_burgard(&config, &keep),
            vec![Some(1), Some(0)]
        );
        assert_eq!(assign_hungarian(&config, &keep), vec![Some(1), Some(0)]);
    }

    #[test]
    fn hungarian_handles_unreachable_and_surplus_robots() {
        let targets = [Vec2::ZERO, Vec2::new(10.0, 0.0)];
        let gains = [5.0, 5.0];
        let costs = [Some(1.0), None, Some(2.0), Some(3.0), None, None];
        let problem = AssignmentProblem {
            targets_m: &targets,
            gains: &gains,
            costs_m: &costs,
            robots: 3,
            current: &[],
        };
        let a = assign_hungarian(&CoordinationConfig::default(), &problem);
        assert_eq!(
            a,
            vec![Some(0), Some(1), None],
            "robot 2 reaches nothing; robot 1 takes the far one"
        );
    }

    #[test]
    fn hungarian_matches_pathfinding_kuhn_munkres() {
        let mut rng = RngStream::from_seed(3);
        for trial in 0..40 {
            let rows = 1 + (rng.uniform() * 6.0) as usize;
            let cols = rows + (rng.uniform() * 4.0) as usize;
            let weights: Vec<i64> = (0..rows * cols)
                .map(|_| (rng.uniform() * 100.0) as i64)
                .collect();
            let matrix = pathfinding::matrix::Matrix::from_vec(rows, cols, weights.clone())
                .expect("rows * cols");
            let (best, _) = pathfinding::kuhn_munkres::kuhn_munkres(&matrix);
            let cost: Vec<f64> = weights.iter().map(|w| -(*w as f64)).collect();
            let ours = hungarian_min_cost(&cost, rows, cols);
            let total: i64 = ours
                .iter()
                .enumerate()
                .map(|(r, c)| weights[r * cols + c.expect("every row assigned")])
                .sum();
            assert_eq!(total, best, "trial {trial}: {rows}x{cols}");
            let mut cols_used: Vec<usize> = ours.iter().flatten().copied().collect();
            cols_used.sort_unstable();
            cols_used.dedup();
            assert_eq!(cols_used.len(), rows, "one column per row");
            // The transposed problem gives the same total.
            let transposed: Vec<f64> = (0..rows * cols)
                .map(|k| cost[(k % rows) * cols + k / rows])
                .collect();
            let by_col = hungarian_min_cost(&transposed, cols, rows);
            let total_t: i64 = by_col
                .iter()
                .enumerate()
                .filter_map(|(c, r)| r.map(|r| weights[r * cols + c]))
                .sum();
            assert_eq!(total_t, best, "trial {trial} transposed");
        }
    }

    #[test]
    fn unknown_area_gain_is_capped_and_strided() {
        let map = corridor();
        let frontiers = frontiers_of(&map);
        let f = &frontiers.frontiers()[0];
        let fine = information_gain(
            &GainModel::UnknownArea {
                radius_m: 2.0,
                cap_m2: 100.0,
                stride: 1,
            },
            &map,
            f,
        );
        let coarse = information_gain(
            &GainModel::UnknownArea {
                radius_m: 2.0,
                cap_m2: 100.0,
                stride: 2,
            },
            &map,
            f,
        );
        assert!(
            fine > 3.0 && fine < 12.6,
            "part of a 2 m disc is unknown: {fine}"
        );
        assert!(
            (fine - coarse).abs() / fine < 0.15,
            "stride 2 estimates the same area: {fine} vs {coarse}"
        );
        let capped = information_gain(
            &GainModel::UnknownArea {
                radius_m: 2.0,
                cap_m2: 1.0,
                stride: 1,
            },
            &map,
            f,
        );
        assert_eq!(capped, 1.0);
    }
}
