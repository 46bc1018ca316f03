//! Autonomous frontier exploration: the plain algorithm cores, with no ECS in them.
//!
//! - [`frontier`]: frontier cells (free cells next to unknown ones) clustered into frontiers,
//!   recomputed incrementally where the map changed.
//! - [`cost`]: the [`cost::PathCost`] trait goal choice takes path costs through, and
//!   [`cost::DistanceField`], an 8-connected Dijkstra (Dial bucket queue) distance transform
//!   from the robot that gives costs to every frontier in one pass.
//! - [`goals`]: one robot's goal choice (utility = gain - lambda * cost, hysteresis, blacklist,
//!   replan reasons) and multi-robot assignment (Burgard et al. 2005 greedy with discounting,
//!   and an optimal Hungarian assignment).
//! - [`follow`]: pure pursuit path following within the robot's limits, with a scan safety check
//!   and a recovery state machine.
//! - [`coverage`]: coverage and overlap metrics against the ground truth, T_90 / T_99, and a
//!   coverage-over-time PNG.
//! - [`merge`]: merging several robots' maps that share the world frame.

pub mod cost;
pub mod coverage;
pub mod follow;
pub mod frontier;
pub mod goals;
pub mod merge;
