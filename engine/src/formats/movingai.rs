//! Moving AI grid benchmark maps (`.map`) and scenarios (`.scen`).
//! (Temporary minimal reader; replaced by the full parser from the planner branch.)

use crate::grid::{GridGeometry, Occupancy, OccupancyGrid};
use crate::math::{Real, Vec2};
use std::path::Path;

/// A malformed Moving AI file.
#[derive(Debug, thiserror::Error)]
#[error("{path}:{line}: {message}")]
pub struct MovingAiError {
    /// The file.
    pub path: String,
    /// 1-based line.
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

/// Reads a `.map` into a grid of `cell_m` cells with its lower-left corner at the origin.
pub fn read_map_grid(path: &Path, cell_m: Real) -> Result<OccupancyGrid, MovingAiError> {
    let err = |line: usize, message: String| MovingAiError {
        path: path.display().to_string(),
        line,
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(0, e.to_string()))?;
    let mut lines = text.lines();
    let (mut w, mut h) = (0u32, 0u32);
    let mut n = 0;
    for line in lines.by_ref() {
        n += 1;
        let mut parts = line.split_whitespace();
        match (parts.next(), parts.next()) {
            (Some("height"), Some(v)) => h = v.parse().map_err(|_| err(n, "bad height".into()))?,
            (Some("width"), Some(v)) => w = v.parse().map_err(|_| err(n, "bad width".into()))?,
            (Some("map"), None) => break,
            _ => {}
        }
    }
    let mut grid = OccupancyGrid::filled(
        GridGeometry::new(Vec2::ZERO, cell_m, w, h),
        Occupancy::Occupied,
    );
    for (row, line) in lines.enumerate() {
        n += 1;
        if row as u32 >= h {
            break;
        }
        for (col, c) in line.chars().enumerate() {
            if matches!(c, '.' | 'G' | 'S') {
                grid.set(col as i64, (h - 1 - row as u32) as i64, Occupancy::Free);
            }
        }
    }
    Ok(grid)
}
