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
//!
//! The pieces, re-exported here:
//! - `gain`: information gain estimates ([`GainModel`], [`information_gain`]).
//! - `select`: one robot's goal choice ([`GoalSelector`], [`GoalConfig`], [`Blacklist`]).
//! - `team`: multi-robot assignment ([`CoordinationConfig`], [`AssignmentProblem`],
//!   [`assign_greedy_burgard`], [`assign_hungarian`], [`hungarian_min_cost`]).

mod gain;
mod select;
mod team;

pub use gain::{GainModel, information_gain, information_gain_at, visible_unknown_area};
pub use select::{
    ActiveGoal, Blacklist, Candidate, GoalConfig, GoalDecision, GoalFeedback, GoalSelector,
    ReplanReason,
};
pub use team::{
    AssignmentProblem, CoordinationConfig, assign_anticlockwise, assign_greedy_burgard,
    assign_hungarian, assign_nearest, assign_potential_field, assignment_costs,
    disc_overlap_fraction, hungarian_min_cost,
};

#[cfg(test)]
mod test_support {
    //! A corridor map with a frontier at each end, for the goal-choice and assignment tests.

    use crate::explore::distance_field::{DistanceField, DistanceFieldConfig};
    use crate::explore::frontier::{FrontierConfig, FrontierMap};
    use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
    use rove_engine::math::Vec2;

    /// A 10 x 4 m corridor of free space, unknown beyond both ends (x < 1 and x >= 9).
    pub(super) fn corridor() -> OccupancyGrid {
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

    pub(super) fn frontiers_of(map: &OccupancyGrid) -> FrontierMap {
        let mut f = FrontierMap::new(FrontierConfig::default());
        f.update(map, None);
        f
    }

    pub(super) fn field() -> DistanceField {
        DistanceField::new(DistanceFieldConfig::default())
    }
}
