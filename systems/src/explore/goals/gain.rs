//! Information gain: how much a frontier is expected to reveal, by its length or by the unknown
//! area around its goal ([`GainModel`], [`information_gain`]). Both single-robot goal choice and
//! team assignment score frontiers with it.

use crate::explore::frontier::Frontier;
use rove_engine::grid::{Occupancy, OccupancyGrid};
use rove_engine::math::{Real, Vec2, floor_i64};

/// How the information gain of a frontier is estimated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GainModel {
    /// The unknown area a sensor of `range_m` would see from the goal, m^2: `rays` rays cast
    /// over the map in steps of one cell, stopped by occupied cells (unknown cells and the
    /// space beyond the grid are taken as see-through and unknown); each unknown sample
    /// counts the area of its piece of the ray's sector (`r * dtheta * dr`), so cells near
    /// the goal, crossed by many rays, are not counted many times.
    Visible {
        /// The sensor's range, metres.
        range_m: Real,
        /// Rays over the full circle.
        rays: u32,
    },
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
    match *model {
        GainModel::FrontierLength => frontier.length_m(&grid.geometry),
        _ => information_gain_at(model, grid, frontier.goal_m),
    }
}

/// The information gain of a goal point under `model` (a point has no frontier length: 1 m
/// under [`GainModel::FrontierLength`]).
pub fn information_gain_at(model: &GainModel, grid: &OccupancyGrid, goal_m: Vec2) -> Real {
    let g = &grid.geometry;
    match *model {
        GainModel::FrontierLength => 1.0,
        GainModel::Visible { range_m, rays } => visible_unknown_area(grid, goal_m, range_m, rays),
        GainModel::UnknownArea {
            radius_m,
            cap_m2,
            stride,
        } => {
            let stride = stride.max(1) as i64;
            let c = g.world_to_grid(goal_m);
            let (cx, cy) = (c.x.floor() as i64, c.y.floor() as i64);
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

/// The unknown area seen from `from_m` by `rays` rays of `range_m` over `grid`, m^2 (see
/// [`GainModel::Visible`]).
pub fn visible_unknown_area(grid: &OccupancyGrid, from_m: Vec2, range_m: Real, rays: u32) -> Real {
    let g = &grid.geometry;
    let rays = rays.max(8);
    let d_theta = core::f32::consts::TAU / rays as Real;
    let dr = g.cell_m;
    let steps = (range_m / dr).ceil() as u32;
    let mut area = 0.0;
    for k in 0..rays {
        let (s, c) = (k as Real * d_theta).sin_cos();
        let dir = Vec2::new(c, s);
        for i in 1..=steps {
            let r = (i as Real - 0.5) * dr;
            let p = g.world_to_grid(from_m + dir * r);
            let (x, y) = (floor_i64(p.x), floor_i64(p.y));
            let cell = if g.contains(x, y) {
                grid.cells[g.index(x as u32, y as u32)]
            } else {
                Occupancy::Unknown
            };
            match cell {
                Occupancy::Occupied => break,
                Occupancy::Unknown => area += r * d_theta * dr,
                Occupancy::Free => {}
            }
        }
    }
    area
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explore::goals::test_support::{corridor, frontiers_of};

    #[test]
    fn visible_gain_is_the_unknown_area_in_sight() {
        use rove_engine::grid::GridGeometry;
        // All unknown: the full disc.
        let g = GridGeometry::new(Vec2::ZERO, 0.05, 200, 200);
        let mut map = OccupancyGrid::filled(g, Occupancy::Unknown);
        let centre = Vec2::new(5.0, 5.0);
        let disc = core::f32::consts::PI * 3.0 * 3.0;
        let all = visible_unknown_area(&map, centre, 3.0, 180);
        assert!((all - disc).abs() / disc < 0.03, "{all} vs {disc}");
        // A wall 1 m to the east hides what lies behind it: about a third of the disc is
        // behind a wall that long... here a wall across the whole grid, so the east part
        // beyond x = 6 m is out of sight.
        for y in 0..200 {
            map.set(120, y, Occupancy::Occupied);
        }
        let walled = visible_unknown_area(&map, centre, 3.0, 180);
        // The segment of a 3 m disc beyond a chord 1 m from the centre: r^2 acos(d/r) - d sqrt(r^2-d^2).
        let (r, d): (Real, Real) = (3.0, 1.0);
        let hidden = r * r * (d / r).acos() - d * (r * r - d * d).sqrt();
        let expected = disc - hidden;
        assert!(
            (walled - expected).abs() / expected < 0.05,
            "{walled} vs {expected}"
        );
        // Known free cells are no gain.
        let free = OccupancyGrid::filled(g, Occupancy::Free);
        assert_eq!(visible_unknown_area(&free, centre, 3.0, 180), 0.0);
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
