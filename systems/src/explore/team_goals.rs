//! One round of goal assignment for the exploring robots of a team, plain and unit-tested:
//! commanded goals first (planned on the shared map, outside the frontier assignment); one
//! robot chooses its own goal ([`GoalSelector`](super::goals::GoalSelector)); several get an optimal assignment over the
//! shared frontiers (cost/gain, Hungarian), and a robot left without one chooses on its own
//! rather than stand idle. Every goal gets an A* path on the inflated cost map (or, failing
//! that, the distance field's path). The ECS system `assign_goals` only gathers the robots and
//! calls [`GoalRounds::run`].

use super::distance_field::DistanceField;
use super::explorer::{ExplorationSettings, Explorer};
use super::frontier::FrontierMap;
use super::goals::{
    AssignmentProblem, GoalDecision, GoalFeedback, assign_anticlockwise, assign_greedy_burgard,
    assign_hungarian, assign_nearest, assign_potential_field, assignment_costs, information_gain,
    information_gain_at,
};
use super::rrt::RrtFrontiers;
use crate::planning::{CostConfig, CostGrid};
use rayon::prelude::*;
use rove_engine::grid::OccupancyGrid;
use rove_engine::math::{Real, Vec2};
use rove_engine::scene::Strategy;
use std::sync::OnceLock;

/// One exploring robot in a round: where it believes it is, and its explorer.
pub struct TeamMember<'a> {
    /// The robot's estimated position, world metres.
    pub position_m: Vec2,
    /// The robot's estimated heading, radians.
    pub heading_rad: Real,
    /// Its exploration state, updated by the round.
    pub explorer: &'a mut Explorer,
}

/// The shared map a round plans on.
pub struct TeamMap<'a> {
    /// The merged trinary map.
    pub grid: &'a OccupancyGrid,
    /// Its frontiers.
    pub frontiers: &'a FrontierMap,
    /// Its A* cost map, built the first time a round plans a path (most rounds keep every
    /// goal and plan nothing).
    pub cost: &'a OnceLock<CostGrid>,
    /// The cost map's settings.
    pub cost_config: CostConfig,
}

impl TeamMap<'_> {
    /// The A* cost map of the shared map (built on first use).
    pub fn cost(&self) -> &CostGrid {
        self.cost
            .get_or_init(|| CostGrid::build(self.grid, &self.cost_config))
    }
}

/// When rounds run: every `replan_period_secs`, or at once when a robot asks (reached or failed
/// its goal, or was interrupted).
#[derive(Clone, Debug, Default)]
pub struct GoalRounds {
    last_round_secs: Option<f64>,
    /// The `rrt` strategy's tree (made on its first round).
    rrt: Option<RrtFrontiers>,
}

impl GoalRounds {
    /// True when a round is due at `now` (seconds) for a team of `members`: the period has
    /// passed since the last one, or a member `urgent`ly needs a plan and the team's
    /// [`urgent_gap_secs`](Self::urgent_gap_secs) has passed.
    pub fn is_due(&self, now: f64, period_secs: f64, urgent: bool, members: usize) -> bool {
        self.last_round_secs.is_none_or(|t| {
            let since = now - t;
            since >= period_secs - 1e-9
                || (urgent && since >= Self::urgent_gap_secs(period_secs, members) - 1e-9)
        })
    }

    /// Teams up to this size answer a robot that asks for a plan at once (in the same tick).
    pub const PROMPT_TEAM: usize = 8;

    /// The shortest time between two rounds that a robot's request starts early. A round costs
    /// one distance field over the shared map per member, and in a large team some member
    /// asks almost every tick, so rounds on request are spaced in proportion to the team
    /// beyond [`PROMPT_TEAM`](Self::PROMPT_TEAM) members: none up to it, the whole period from
    /// `PROMPT_TEAM + 64` members on (a swarm of 256 then runs a round a period, not a tick).
    pub fn urgent_gap_secs(period_secs: f64, members: usize) -> f64 {
        let beyond = members.saturating_sub(Self::PROMPT_TEAM).min(64);
        period_secs * beyond as f64 / 64.0
    }

    /// Runs one round at `now` over `members` (in robot index order).
    pub fn run(
        &mut self,
        now: f64,
        settings: &ExplorationSettings,
        map: &TeamMap<'_>,
        members: &mut Vec<TeamMember<'_>>,
    ) {
        self.last_round_secs = Some(now);
        plan_commanded_goals(now, map, members);
        members.retain(|m| m.explorer.commanded_goal.is_none());
        if settings.strategy == Strategy::Rrt {
            let rrt = self
                .rrt
                .get_or_insert_with(|| RrtFrontiers::new(settings.seed));
            let roots: Vec<Vec2> = members.iter().map(|m| m.position_m).collect();
            rrt.grow(
                map.grid,
                &roots,
                settings.rrt.iterations,
                settings.rrt.step_m,
            );
        }
        match (members.len(), settings.strategy) {
            (0, _) => {}
            // One robot: the utility choice with hysteresis (Burgard's and the optimal
            // assignment of one robot are that choice).
            (1, Strategy::Hungarian | Strategy::Greedy) => choose_alone(now, map, &mut members[0]),
            _ => assign_team(now, settings, map, self.rrt.as_ref(), members),
        }
    }
}

/// Plans a path for `explorer` to `goal` on the cost map, falling back to the distance field's
/// path; on failure the goal is reported as failed.
pub(crate) fn plan_to(explorer: &mut Explorer, cost: &CostGrid, from: Vec2, goal: Vec2, now: f64) {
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

/// Commanded goals: planned on the shared map, outside the frontier assignment; a goal with no
/// path is given up (the robot explores again).
fn plan_commanded_goals(now: f64, map: &TeamMap<'_>, members: &mut [TeamMember<'_>]) {
    for member in members.iter_mut() {
        let explorer = &mut *member.explorer;
        let Some(goal) = explorer.commanded_goal else {
            continue;
        };
        explorer.exhausted = false;
        let needs_plan = std::mem::replace(&mut explorer.needs_plan, false);
        explorer.feedback = GoalFeedback::None;
        if needs_plan || explorer.path.is_empty() {
            plan_to(explorer, map.cost(), member.position_m, goal, now);
            if explorer.path.is_empty() {
                explorer.commanded_goal = None;
                explorer.needs_plan = true;
            }
        }
    }
}

/// Marks an explorer as having nothing left to explore.
fn set_exhausted(explorer: &mut Explorer) {
    explorer.exhausted = true;
    explorer.target = None;
    explorer.follower.clear();
    explorer.path.clear();
}

/// A robot alone: its own goal choice, with hysteresis and feedback.
fn choose_alone(now: f64, map: &TeamMap<'_>, member: &mut TeamMember<'_>) {
    let explorer = &mut *member.explorer;
    let position = member.position_m;
    let feedback = std::mem::replace(&mut explorer.feedback, GoalFeedback::None);
    let needs_plan = std::mem::replace(&mut explorer.needs_plan, false);
    let decision = explorer.selector.decide(
        now,
        map.grid,
        map.frontiers,
        position,
        &mut explorer.field,
        feedback,
    );
    match decision {
        GoalDecision::New { goal, .. } => {
            explorer.exhausted = false;
            plan_to(explorer, map.cost(), position, goal.goal_m, now);
        }
        GoalDecision::Keep(goal) => {
            explorer.exhausted = false;
            if needs_plan || explorer.path.is_empty() {
                plan_to(explorer, map.cost(), position, goal.goal_m, now);
            }
        }
        GoalDecision::Exhausted { .. } => set_exhausted(explorer),
    }
}

/// Several robots: one distance field each over the shared map, then an optimal assignment of
/// the frontiers no member has blacklisted; a robot left without one chooses on its own.
fn assign_team(
    now: f64,
    settings: &ExplorationSettings,
    map: &TeamMap<'_>,
    rrt: Option<&RrtFrontiers>,
    members: &mut [TeamMember<'_>],
) {
    let grid = map.grid;
    // The first member derives the traversable cells; the others reuse them.
    if let Some((first, rest)) = members.split_first_mut() {
        first.explorer.field.compute(grid, first.position_m);
        let prepared = &first.explorer.field;
        rest.par_iter_mut().for_each(|m| {
            m.explorer.field.compute_like(prepared, grid, m.position_m);
        });
    }
    // Failed goals count against their place (blacklisted after a few), and so does a goal
    // reached that is still a frontier: driving there did not reveal it.
    let match_m = settings.goal.goal_match_m;
    let still_target = |t: Vec2| match (settings.strategy, rrt) {
        (Strategy::Rrt, Some(rrt)) => rrt.points().iter().any(|p| (*p - t).length() < match_m),
        _ => map
            .frontiers
            .frontiers()
            .iter()
            .any(|f| (f.goal_m - t).length() < match_m),
    };
    for m in members.iter_mut() {
        let explorer = &mut *m.explorer;
        let Some(t) = explorer.target else { continue };
        let failed = match explorer.feedback {
            GoalFeedback::FollowFailed | GoalFeedback::PathBlocked => true,
            GoalFeedback::Reached => still_target(t),
            _ => false,
        };
        if failed {
            explorer.selector.report_failure(t, now);
        }
    }
    let blacklist_radius = settings.goal.blacklist_radius_m;
    let blacklisted = |p: Vec2| {
        members.iter().any(|m| {
            m.explorer
                .selector
                .blacklist()
                .contains(p, blacklist_radius)
        })
    };
    // The targets: the grid's frontiers, or the tree's frontier points.
    let targets: Vec<(Vec2, Real)> = match (settings.strategy, rrt) {
        (Strategy::Rrt, Some(rrt)) => rrt
            .targets(1.0)
            .into_iter()
            .filter(|p| !blacklisted(*p))
            .map(|p| (p, information_gain_at(&settings.goal.gain, grid, p)))
            .collect(),
        _ => map
            .frontiers
            .frontiers()
            .iter()
            .filter(|f| !blacklisted(f.goal_m))
            .map(|f| (f.goal_m, information_gain(&settings.goal.gain, grid, f)))
            .collect(),
    };
    let targets_m: Vec<Vec2> = targets.iter().map(|t| t.0).collect();
    let gains: Vec<Real> = targets.iter().map(|t| t.1).collect();
    let fields: Vec<DistanceField> = members
        .iter_mut()
        .map(|m| {
            std::mem::replace(
                &mut m.explorer.field,
                DistanceField::new(settings.field_config()),
            )
        })
        .collect();
    let costs = assignment_costs(&fields, &targets_m);
    for (member, field) in members.iter_mut().zip(fields) {
        member.explorer.field = field;
    }
    let current: Vec<Option<usize>> = members
        .iter()
        .map(|m| {
            m.explorer.target.and_then(|t| {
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
        robots: members.len(),
        current: &current,
    };
    let c = &settings.coordination;
    let assignment = match settings.strategy {
        Strategy::Hungarian | Strategy::Rrt => assign_hungarian(c, &problem),
        Strategy::Greedy => assign_greedy_burgard(c, &problem),
        Strategy::Nearest => assign_nearest(c, &problem),
        Strategy::Anticlockwise => {
            let poses: Vec<(Vec2, Real)> = members
                .iter()
                .map(|m| (m.position_m, m.heading_rad))
                .collect();
            assign_anticlockwise(&problem, &poses)
        }
        Strategy::Mmpf => {
            let positions: Vec<Vec2> = members.iter().map(|m| m.position_m).collect();
            assign_potential_field(
                c,
                &problem,
                &positions,
                settings.mmpf.radius_m,
                settings.mmpf.repulsion_m,
            )
        }
    };
    for (k, member) in members.iter_mut().enumerate() {
        let explorer = &mut *member.explorer;
        let position = member.position_m;
        explorer.feedback = GoalFeedback::None;
        let needs_plan = std::mem::replace(&mut explorer.needs_plan, false);
        match assignment.get(k).copied().flatten() {
            Some(i) => {
                explorer.exhausted = false;
                let same = current[k] == Some(i);
                if !same || needs_plan || explorer.path.is_empty() {
                    plan_to(explorer, map.cost(), position, targets_m[i], now);
                }
            }
            None => {
                // Not assigned (more robots than frontiers, or nothing reachable in the
                // assignment): choose on its own rather than stand idle.
                let decision = explorer.selector.decide(
                    now,
                    grid,
                    map.frontiers,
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
                            plan_to(explorer, map.cost(), position, goal_m, now);
                        }
                    }
                    None => set_exhausted(explorer),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rove_engine::grid::{GridGeometry, Occupancy};

    /// A 20 x 6 m corridor at 0.1 m with walls along its long sides: known free from x = 2 to
    /// 18 m, unknown beyond both ends (a frontier at each end).
    fn corridor() -> OccupancyGrid {
        let mut grid = OccupancyGrid::filled(
            GridGeometry::new(Vec2::ZERO, 0.1, 200, 60),
            Occupancy::Unknown,
        );
        for x in 20..180 {
            for y in 0..60 {
                let wall = y == 0 || y == 59;
                grid.set(
                    x,
                    y,
                    if wall {
                        Occupancy::Occupied
                    } else {
                        Occupancy::Free
                    },
                );
            }
        }
        grid
    }

    struct Fixture {
        settings: ExplorationSettings,
        grid: OccupancyGrid,
        frontiers: FrontierMap,
        cost: OnceLock<CostGrid>,
    }

    impl Fixture {
        fn new(grid: OccupancyGrid) -> Self {
            let settings = ExplorationSettings::default();
            let mut frontiers = FrontierMap::new(settings.frontier_config());
            frontiers.update(&grid, None);
            let cost = OnceLock::from(CostGrid::build(&grid, &settings.cost_config()));
            Self {
                settings,
                grid,
                frontiers,
                cost,
            }
        }

        fn explorer(&self) -> Explorer {
            Explorer::new(&self.settings)
        }

        /// One round at `now` for explorers at `positions`.
        fn round(&self, rounds: &mut GoalRounds, now: f64, team: &mut [(Vec2, &mut Explorer)]) {
            let map = TeamMap {
                grid: &self.grid,
                frontiers: &self.frontiers,
                cost: &self.cost,
                cost_config: self.settings.cost_config(),
            };
            let mut members: Vec<TeamMember<'_>> = team
                .iter_mut()
                .map(|(position_m, explorer)| TeamMember {
                    position_m: *position_m,
                    heading_rad: 0.0,
                    explorer,
                })
                .collect();
            rounds.run(now, &self.settings, &map, &mut members);
        }
    }

    #[test]
    fn two_robots_take_the_two_ends_of_a_corridor_each_the_nearer() {
        let fixture = Fixture::new(corridor());
        assert!(
            fixture.frontiers.frontiers().len() >= 2,
            "a frontier at each end"
        );
        let (mut west, mut east) = (fixture.explorer(), fixture.explorer());
        let mut rounds = GoalRounds::default();
        fixture.round(
            &mut rounds,
            0.0,
            &mut [
                (Vec2::new(5.0, 3.0), &mut west),
                (Vec2::new(15.0, 3.0), &mut east),
            ],
        );
        let (w, e) = (
            west.target.expect("west has a goal"),
            east.target.expect("east has a goal"),
        );
        assert!(
            w.x < 5.0 && e.x > 15.0,
            "each takes its own end: {w:?}, {e:?}"
        );
        for explorer in [&west, &east] {
            assert!(explorer.path.len() >= 2, "a path to the goal");
            let end = *explorer.path.last().expect("a path");
            assert!(
                (end - explorer.target.expect("goal")).length() < 0.2,
                "the path ends at the goal"
            );
            assert!(!explorer.exhausted);
        }
    }

    #[test]
    fn a_commanded_goal_is_planned_outside_the_assignment() {
        let fixture = Fixture::new(corridor());
        let (mut commanded, mut other) = (fixture.explorer(), fixture.explorer());
        let goal = Vec2::new(10.0, 3.0);
        commanded.commanded_goal = Some(goal);
        let mut rounds = GoalRounds::default();
        fixture.round(
            &mut rounds,
            0.0,
            &mut [
                (Vec2::new(5.0, 3.0), &mut commanded),
                (Vec2::new(15.0, 3.0), &mut other),
            ],
        );
        assert_eq!(commanded.target, Some(goal), "driven to its commanded goal");
        assert!(commanded.path.len() >= 2);
        let t = other.target.expect("the other robot explores");
        assert!(t.x < 2.5 || t.x > 17.5, "a frontier at an end: {t:?}");
    }

    #[test]
    fn robots_are_exhausted_once_nothing_is_left_to_explore() {
        let mut known = corridor();
        for cell in known.cells.iter_mut() {
            if *cell == Occupancy::Unknown {
                *cell = Occupancy::Occupied;
            }
        }
        let fixture = Fixture::new(known);
        assert!(fixture.frontiers.frontiers().is_empty());
        for team_size in [1, 2] {
            let mut explorers: Vec<Explorer> = (0..team_size).map(|_| fixture.explorer()).collect();
            let mut team: Vec<(Vec2, &mut Explorer)> = explorers
                .iter_mut()
                .enumerate()
                .map(|(k, e)| (Vec2::new(5.0 + 5.0 * k as Real, 3.0), e))
                .collect();
            fixture.round(&mut GoalRounds::default(), 0.0, &mut team);
            assert!(
                explorers
                    .iter()
                    .all(|e| e.exhausted && e.target.is_none() && e.path.is_empty()),
                "{team_size} robot(s): nothing left"
            );
        }
    }

    #[test]
    fn rounds_run_every_period_or_at_once_when_asked() {
        let fixture = Fixture::new(corridor());
        let mut explorer = fixture.explorer();
        let mut rounds = GoalRounds::default();
        assert!(rounds.is_due(0.0, 1.0, false, 1), "the first round is due");
        fixture.round(
            &mut rounds,
            0.0,
            &mut [(Vec2::new(5.0, 3.0), &mut explorer)],
        );
        assert!(!rounds.is_due(0.5, 1.0, false, 1), "not before the period");
        assert!(
            rounds.is_due(0.5, 1.0, true, 1),
            "at once when a robot asks"
        );
        assert!(rounds.is_due(1.0, 1.0, false, 1), "after the period");
        // A team of 8 still gets its round at once; larger teams wait in proportion, up to
        // the period.
        assert!(rounds.is_due(0.025, 1.0, true, 8));
        assert!(
            !rounds.is_due(0.2, 1.0, true, 40),
            "a 40-robot team waits half a period"
        );
        assert!(rounds.is_due(0.5, 1.0, true, 40));
        assert!(
            !rounds.is_due(0.9, 1.0, true, 256),
            "a swarm waits the period"
        );
        assert!(rounds.is_due(1.0, 1.0, false, 256));
    }
}
