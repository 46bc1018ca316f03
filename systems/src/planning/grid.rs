//! The compact search grid: a padded byte grid with a blocked border, plus bit-packed rows and
//! columns for the 64-cells-at-a-time straight jumps of Jump Point Search.

use rove_engine::formats::movingai::MovingAiMap;
use rove_engine::grid::{Occupancy, OccupancyGrid};

/// A cell `(x, y)`: column and row of the grid the planner was given.
pub type Cell = (u32, u32);

/// Bits of a line (a row or a column) are stored from this offset, so that a 64-bit window may
/// start up to 64 cells before the first padded cell without underflow.
const BIT_OFFSET: usize = 64;

/// Lines of bits: bit `BIT_OFFSET + i` of line `l` is set when cell `i` of that line is free.
#[derive(Clone, Debug, Default)]
pub(crate) struct BitLines {
    words_per_line: usize,
    words: Vec<u64>,
}

impl BitLines {
    fn new(lines: usize, cells_per_line: usize) -> Self {
        // Offset before, the cells, and one spare word after so every window reads two words.
        let words_per_line = (BIT_OFFSET + cells_per_line).div_ceil(64) + 2;
        Self {
            words_per_line,
            words: vec![0; lines * words_per_line],
        }
    }

    fn set(&mut self, line: usize, cell: usize) {
        let bit = BIT_OFFSET + cell;
        self.words[line * self.words_per_line + bit / 64] |= 1u64 << (bit % 64);
    }

    /// The 64 free-bits of cells `first .. first + 64` of `line`; bit `j` is cell `first + j`.
    /// `first` may be as low as `-64` (expressed as `first + 64 >= 0`): pass `first_plus_64`.
    #[inline(always)]
    pub(crate) fn window(&self, line: usize, first_plus_64: usize) -> u64 {
        let bit = first_plus_64 + BIT_OFFSET - 64;
        let base = line * self.words_per_line + bit / 64;
        let shift = bit % 64;
        let lo = self.words[base];
        if shift == 0 {
            lo
        } else {
            (lo >> shift) | (self.words[base + 1] << (64 - shift))
        }
    }
}

/// A binary grid prepared for search: `width x height` cells padded by one blocked cell on every
/// side, so neighbour checks need no bounds checks. Cell `(x, y)` has the padded node index
/// `(y + 1) * stride + (x + 1)`.
///
/// The grid does not care which way `y` points: built from a [`MovingAiMap`] its row 0 is the top
/// (Moving AI coordinates), built from an [`OccupancyGrid`] row 0 is the bottom (grid coordinates).
#[derive(Clone, Debug)]
pub struct SearchGrid {
    width: u32,
    height: u32,
    stride: usize,
    /// Padded row-major free flags (1 free, 0 blocked).
    free: Vec<u8>,
    /// Bit-packed padded rows (line = padded y, cell = padded x).
    pub(crate) rows: BitLines,
    /// Bit-packed padded columns (line = padded x, cell = padded y).
    pub(crate) cols: BitLines,
}

impl SearchGrid {
    /// A grid where cell `(x, y)` is free when `is_free(x, y)`.
    pub fn from_fn(width: u32, height: u32, mut is_free: impl FnMut(u32, u32) -> bool) -> Self {
        let stride = width as usize + 2;
        let padded_height = height as usize + 2;
        let mut free = vec![0u8; stride * padded_height];
        let mut rows = BitLines::new(padded_height, stride);
        let mut cols = BitLines::new(stride, padded_height);
        for y in 0..height {
            for x in 0..width {
                if is_free(x, y) {
                    let (px, py) = (x as usize + 1, y as usize + 1);
                    free[py * stride + px] = 1;
                    rows.set(py, px);
                    cols.set(px, py);
                }
            }
        }
        Self {
            width,
            height,
            stride,
            free,
            rows,
            cols,
        }
    }

    /// A grid of a Moving AI map, in Moving AI coordinates (row 0 is the top).
    pub fn from_movingai(map: &MovingAiMap) -> Self {
        Self::from_fn(map.width, map.height, |x, y| {
            map.passable[(y * map.width + x) as usize]
        })
    }

    /// A grid of an occupancy grid, in grid coordinates (row 0 is the bottom): `Free` cells are
    /// free, `Occupied` blocked, `Unknown` free when `unknown_is_free`.
    pub fn from_occupancy(grid: &OccupancyGrid, unknown_is_free: bool) -> Self {
        let g = grid.geometry;
        Self::from_fn(g.width, g.height, |x, y| match grid.cells[g.index(x, y)] {
            Occupancy::Free => true,
            Occupancy::Occupied => false,
            Occupancy::Unknown => unknown_is_free,
        })
    }

    /// Number of columns.
    #[inline]
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Number of rows.
    #[inline]
    pub fn height(&self) -> u32 {
        self.height
    }

    /// True when `(x, y)` is inside the grid and free.
    #[inline]
    pub fn is_free(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && x < self.width as i64
            && y < self.height as i64
            && self.free[(y as usize + 1) * self.stride + x as usize + 1] != 0
    }

    /// Padded row length: the node index step of one row.
    #[inline]
    pub(crate) fn stride(&self) -> usize {
        self.stride
    }

    /// Number of padded nodes.
    #[inline]
    pub(crate) fn node_count(&self) -> usize {
        self.free.len()
    }

    /// The padded free flags.
    #[inline]
    pub(crate) fn free_flags(&self) -> &[u8] {
        &self.free
    }

    /// Padded node index of an inside cell.
    #[inline]
    pub(crate) fn node(&self, cell: Cell) -> u32 {
        ((cell.1 as usize + 1) * self.stride + cell.0 as usize + 1) as u32
    }

    /// Cell of a padded node index (inside nodes only).
    #[inline]
    pub(crate) fn cell(&self, node: u32) -> Cell {
        let node = node as usize;
        (
            (node % self.stride) as u32 - 1,
            (node / self.stride) as u32 - 1,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn border_is_blocked_and_windows_match_cells() {
        let grid = SearchGrid::from_fn(130, 3, |x, y| (x * 7 + y * 3) % 5 != 0);
        assert!(!grid.is_free(-1, 0) && !grid.is_free(130, 0) && !grid.is_free(0, 3));
        for py in 0..5usize {
            for first in -64i64..140 {
                let bits = grid.rows.window(py, (first + 64) as usize);
                for j in 0..64i64 {
                    let px = first + j;
                    let expected = (1..=130).contains(&px) && grid.is_free(px - 1, py as i64 - 1);
                    assert_eq!(bits >> j & 1 == 1, expected, "row {py} cell {px}");
                }
            }
        }
        for px in 0..132usize {
            let bits = grid.cols.window(px, 64);
            for py in 0..5i64 {
                let expected = (1..=130).contains(&px) && grid.is_free(px as i64 - 1, py - 1);
                assert_eq!(bits >> py & 1 == 1, expected, "col {px} cell {py}");
            }
        }
    }

    #[test]
    fn node_and_cell_round_trip() {
        let grid = SearchGrid::from_fn(5, 4, |_, _| true);
        for y in 0..4 {
            for x in 0..5 {
                assert_eq!(grid.cell(grid.node((x, y))), (x, y));
            }
        }
    }
}
