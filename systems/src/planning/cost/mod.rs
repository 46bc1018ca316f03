//! Planning for robots on SLAM-style maps: a cost grid with the obstacles inflated by the robot's
//! footprint, and a weighted A* on it that takes and returns world coordinates.
//!
//! Costs follow Nav2's inflation layer: an obstacle cell is [`cost_values::LETHAL`], a cell whose
//! centre lies within the inscribed radius of an obstacle cell's centre is
//! [`cost_values::INSCRIBED`] (the robot would collide), and farther out the cost decays as
//! `252 * exp(-k * (d - r_inscribed))` until the inflation radius, beyond which it is 0. Both
//! lethal values are impassable.
//!
//! A step into a cell of cost `c` costs `step_length * (1 + cost_weight * c / 252)`, with
//! `step_length` 1 or sqrt(2) cells, so the plain octile distance is an admissible, consistent
//! heuristic and the search stays optimal for that cost. Costs are fixed point (a zero-cost
//! straight step is 1000), which lets the open list be a bucket queue; with `cost_weight == 0`
//! every passable step costs its length and the planner runs Jump Point Search on the passable
//! cells instead (optimal too, and much faster: the cost-agnostic mode for exploration). The cell path is then shortcut: a
//! straight segment between two of its cells replaces the cells between them only when every
//! cell the segment touches (all of them, corners included) is passable and no costlier than the
//! costliest cell of the part of the path it replaces.
//!
//! The pieces, re-exported here:
//! - `costmap`: the cost grid ([`CostGrid`], [`CostConfig`], [`InflationConfig`],
//!   [`UnknownCells`], [`cost_values`]) and the exact distance transform the inflation uses.
//! - `weighted`: the weighted A* ([`CostPlanner`], [`PathStats`], [`WorldPath`]) with its
//!   bucket queue.
//! - `shortcut`: the line-of-sight shortcutting of the cell path.

mod costmap;
mod shortcut;
mod weighted;

pub use costmap::{CostConfig, CostGrid, InflationConfig, UnknownCells, cost_values};
pub use weighted::{CostPlanner, PathStats, WorldPath};

/// Fixed-point scale of the weighted costs: a straight zero-cost step costs 1000.
pub(crate) const COST_SCALE: u32 = 1000;
/// `floor(1000 * sqrt(2))`: the heuristic's diagonal step, at most any diagonal step's cost.
const DIAGONAL_FLOOR: u32 = 1414;

#[cfg(test)]
mod test_support {
    //! An all-free occupancy map for the cost-grid and planner tests.

    use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
    use rove_engine::math::Vec2;

    pub(super) fn open_map(width: u32, height: u32, cell_m: f32) -> OccupancyGrid {
        OccupancyGrid::filled(
            GridGeometry::new(Vec2::ZERO, cell_m, width, height),
            Occupancy::Free,
        )
    }
}
