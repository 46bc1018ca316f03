//! Information gain: how much a frontier is expected to reveal, by its length or by the unknown
//! area around its goal ([`GainModel`], [`information_gain`]). Both single-robot goal choice and
//! team assignment score frontiers with it.

use crate::explore::frontier::Frontier;
use rove_engine::grid::{Occupancy, OccupancyGrid};
use rove_engine::math::Real;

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
                        // Beyond the grid is unknown too (a shared map is cropped to what
                        // was seen).
                        if !g.contains(x, y)
                            || grid.cells[g.index(x as u32, y as u32)] == Occupancy::Unknown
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explore::goals::test_support::{corridor, frontiers_of};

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
