//! Occupancy grids: the geometry of a regular grid and a trinary (free / occupied / unknown) grid.
//!
//! Conventions that bite:
//! - `origin_m` is the world position of the **lower-left corner** of cell `(0, 0)`.
//! - Cell `(x, y)` covers `[origin.x + x*cell, origin.x + (x+1)*cell) x [origin.y + y*cell, ...)`;
//!   row `y = 0` is the **bottom** row (world y grows with the row index). Image formats whose row 0
//!   is the top (PGM, PNG, Moving AI) are flipped when read or written.
//! - Cells are stored row-major: `index = y * width + x`.

use crate::math::{Real, Vec2};
use serde::{Deserialize, Serialize};

/// The shape and placement of a regular grid in the world.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridGeometry {
    /// World position of the lower-left corner of cell (0, 0), metres.
    pub origin_m: Vec2,
    /// Side of one square cell, metres.
    pub cell_m: Real,
    /// Number of columns.
    pub width: u32,
    /// Number of rows.
    pub height: u32,
}

impl GridGeometry {
    /// A grid geometry from its parts.
    pub fn new(origin_m: Vec2, cell_m: Real, width: u32, height: u32) -> Self {
        Self {
            origin_m,
            cell_m,
            width,
            height,
        }
    }

    /// Number of cells.
    #[inline]
    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// True for a grid with no cells.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Width and height in metres.
    #[inline]
    pub fn size_m(&self) -> Vec2 {
        Vec2::new(
            self.width as Real * self.cell_m,
            self.height as Real * self.cell_m,
        )
    }

    /// Continuous cell coordinates of a world point (cell (0,0) spans [0,1) x [0,1)).
    #[inline]
    pub fn world_to_grid(&self, point_in_world: Vec2) -> Vec2 {
        (point_in_world - self.origin_m) / self.cell_m
    }

    /// The cell containing a world point, or `None` outside the grid.
    #[inline]
    pub fn cell_of(&self, point_in_world: Vec2) -> Option<(u32, u32)> {
        let g = self.world_to_grid(point_in_world);
        if g.x >= 0.0 && g.y >= 0.0 && g.x < self.width as Real && g.y < self.height as Real {
            Some((g.x as u32, g.y as u32))
        } else {
            None
        }
    }

    /// World position of the centre of cell `(x, y)`.
    #[inline]
    pub fn cell_center(&self, x: u32, y: u32) -> Vec2 {
        self.origin_m + (Vec2::new(x as Real, y as Real) + 0.5) * self.cell_m
    }

    /// Row-major index of cell `(x, y)`; the caller guarantees it is inside.
    #[inline]
    pub fn index(&self, x: u32, y: u32) -> usize {
        y as usize * self.width as usize + x as usize
    }

    /// Cell coordinates of a row-major index.
    #[inline]
    pub fn coords(&self, cell_index: usize) -> (u32, u32) {
        (
            (cell_index % self.width as usize) as u32,
            (cell_index / self.width as usize) as u32,
        )
    }

    /// True when `(x, y)` (signed) lies inside the grid.
    #[inline]
    pub fn contains(&self, x: i64, y: i64) -> bool {
        x >= 0 && y >= 0 && x < self.width as i64 && y < self.height as i64
    }
}

/// The state of one cell of a trinary occupancy grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Occupancy {
    /// Never observed.
    Unknown = 0,
    /// Observed free.
    Free = 1,
    /// Observed occupied.
    Occupied = 2,
}

/// A trinary occupancy grid: the ground-truth world, a thresholded SLAM map, a merged map.
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyGrid {
    /// Placement and size.
    pub geometry: GridGeometry,
    /// Row-major cells, `geometry.len()` of them.
    pub cells: Vec<Occupancy>,
}

impl OccupancyGrid {
    /// A grid with every cell set to `fill`.
    pub fn filled(geometry: GridGeometry, fill: Occupancy) -> Self {
        Self {
            geometry,
            cells: vec![fill; geometry.len()],
        }
    }

    /// The cell at `(x, y)`; `Unknown` outside the grid.
    #[inline]
    pub fn get(&self, x: i64, y: i64) -> Occupancy {
        if self.geometry.contains(x, y) {
            self.cells[self.geometry.index(x as u32, y as u32)]
        } else {
            Occupancy::Unknown
        }
    }

    /// Sets the cell at `(x, y)`; ignored outside the grid.
    #[inline]
    pub fn set(&mut self, x: i64, y: i64, value: Occupancy) {
        if self.geometry.contains(x, y) {
            let i = self.geometry.index(x as u32, y as u32);
            self.cells[i] = value;
        }
    }

    /// The cell containing a world point; `Unknown` outside.
    #[inline]
    pub fn at_world(&self, point_in_world: Vec2) -> Occupancy {
        match self.geometry.cell_of(point_in_world) {
            Some((x, y)) => self.cells[self.geometry.index(x, y)],
            None => Occupancy::Unknown,
        }
    }

    /// Number of cells in each state: `(free, occupied, unknown)`.
    pub fn counts(&self) -> (usize, usize, usize) {
        let mut c = (0, 0, 0);
        for cell in &self.cells {
            match cell {
                Occupancy::Free => c.0 += 1,
                Occupancy::Occupied => c.1 += 1,
                Occupancy::Unknown => c.2 += 1,
            }
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_and_cell_round_trip() {
        let g = GridGeometry::new(Vec2::new(-1.0, -2.0), 0.05, 40, 80);
        let c = g.cell_center(3, 7);
        assert_eq!(
            g.cell_of(c),
            Some((3, 7)),
            "centre of a cell maps back to it"
        );
        assert_eq!(
            g.cell_of(Vec2::new(-1.01, 0.0)),
            None,
            "left of the origin is outside"
        );
        assert_eq!(g.coords(g.index(5, 9)), (5, 9));
    }

    #[test]
    fn get_outside_is_unknown() {
        let mut grid =
            OccupancyGrid::filled(GridGeometry::new(Vec2::ZERO, 1.0, 2, 2), Occupancy::Free);
        grid.set(1, 1, Occupancy::Occupied);
        assert_eq!(grid.get(1, 1), Occupancy::Occupied);
        assert_eq!(grid.get(-1, 0), Occupancy::Unknown);
        assert_eq!(grid.counts(), (3, 1, 0));
    }
}
