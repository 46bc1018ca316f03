//! Merging several robots' maps into one that covers their union.
//!
//! The maps must share the world frame (known start poses) and the cell side. Their origins
//! need not lie on one lattice: each map is placed at the cell offset nearest to its origin
//! relative to the first map's, so an origin off the lattice moves by at most half a cell.

use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
use rove_engine::math::{Real, Vec2};

/// Why maps could not be merged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MergeError {
    /// No map was given.
    #[error("no maps to merge")]
    Empty,
    /// A map has another cell side than the first.
    #[error(
        "map {map_index} has {cell_m} m cells but map 0 has {expected_m} m cells: merging needs one resolution"
    )]
    Resolution {
        /// The offending map.
        map_index: usize,
        /// Its cell side, metres.
        cell_m: Real,
        /// The first map's cell side, metres.
        expected_m: Real,
    },
    /// A map's cell array does not match its geometry.
    #[error("map {map_index} holds {cells} cells but its geometry has {expected}")]
    Size {
        /// The offending map.
        map_index: usize,
        /// Cells given.
        cells: usize,
        /// Cells of the geometry.
        expected: usize,
    },
}

/// The geometry covering every map, and each map's cell offset `(dx, dy)` inside it.
pub fn union_geometry(
    geometries: &[GridGeometry],
) -> Result<(GridGeometry, Vec<(u32, u32)>), MergeError> {
    let first = geometries.first().ok_or(MergeError::Empty)?;
    let cell = first.cell_m;
    let mut lattice = Vec::with_capacity(geometries.len());
    for (map_index, g) in geometries.iter().enumerate() {
        if (g.cell_m - cell).abs() > cell * 1e-4 {
            return Err(MergeError::Resolution {
                map_index,
                cell_m: g.cell_m,
                expected_m: cell,
            });
        }
        let k = ((g.origin_m - first.origin_m) / cell).round();
        lattice.push((k.x as i64, k.y as i64, g.width as i64, g.height as i64));
    }
    let x_min = lattice.iter().map(|l| l.0).min().unwrap_or(0);
    let y_min = lattice.iter().map(|l| l.1).min().unwrap_or(0);
    let x_max = lattice.iter().map(|l| l.0 + l.2).max().unwrap_or(0);
    let y_max = lattice.iter().map(|l| l.1 + l.3).max().unwrap_or(0);
    let origin = first.origin_m + Vec2::new(x_min as Real, y_min as Real) * cell;
    let geometry = GridGeometry::new(origin, cell, (x_max - x_min) as u32, (y_max - y_min) as u32);
    let offsets = lattice
        .iter()
        .map(|l| ((l.0 - x_min) as u32, (l.1 - y_min) as u32))
        .collect();
    Ok((geometry, offsets))
}

fn rank(o: Occupancy) -> u8 {
    match o {
        Occupancy::Unknown => 0,
        Occupancy::Free => 1,
        Occupancy::Occupied => 2,
    }
}

/// Merges trinary maps: occupied wins over free, free over unknown.
pub fn merge_trinary(maps: &[&OccupancyGrid]) -> Result<OccupancyGrid, MergeError> {
    let mut out =
        OccupancyGrid::filled(GridGeometry::new(Vec2::ZERO, 1.0, 0, 0), Occupancy::Unknown);
    merge_trinary_into(maps, &mut out)?;
    Ok(out)
}

/// [`merge_trinary`] into an existing grid (its cell buffer is reused).
pub fn merge_trinary_into(
    maps: &[&OccupancyGrid],
    out: &mut OccupancyGrid,
) -> Result<(), MergeError> {
    let geometries: Vec<GridGeometry> = maps.iter().map(|m| m.geometry).collect();
    for (map_index, m) in maps.iter().enumerate() {
        if m.cells.len() != m.geometry.len() {
            return Err(MergeError::Size {
                map_index,
                cells: m.cells.len(),
                expected: m.geometry.len(),
            });
        }
    }
    let (geometry, offsets) = union_geometry(&geometries)?;
    out.geometry = geometry;
    out.cells.clear();
    out.cells.resize(geometry.len(), Occupancy::Unknown);
    let w = geometry.width as usize;
    for (map, (dx, dy)) in maps.iter().zip(offsets) {
        let mw = map.geometry.width as usize;
        for (y, row) in map.cells.chunks_exact(mw.max(1)).enumerate() {
            let start = (y + dy as usize) * w + dx as usize;
            for (o, c) in out.cells[start..start + mw].iter_mut().zip(row) {
                if rank(*c) > rank(*o) {
                    *o = *c;
                }
            }
        }
    }
    Ok(())
}

/// Merges log-odds maps by summing the log-odds of overlapping cells (independent evidence);
/// cells no map covers are 0 (unknown).
pub fn merge_log_odds(
    maps: &[(&GridGeometry, &[f32])],
) -> Result<(GridGeometry, Vec<f32>), MergeError> {
    let geometries: Vec<GridGeometry> = maps.iter().map(|m| *m.0).collect();
    for (map_index, (g, cells)) in maps.iter().enumerate() {
        if cells.len() != g.len() {
            return Err(MergeError::Size {
                map_index,
                cells: cells.len(),
                expected: g.len(),
            });
        }
    }
    let (geometry, offsets) = union_geometry(&geometries)?;
    let mut out = vec![0.0f32; geometry.len()];
    let w = geometry.width as usize;
    for ((g, cells), (dx, dy)) in maps.iter().zip(offsets) {
        let mw = g.width as usize;
        for (y, row) in cells.chunks_exact(mw.max(1)).enumerate() {
            let start = (y + dy as usize) * w + dx as usize;
            for (o, l) in out[start..start + mw].iter_mut().zip(row.iter()) {
                *o += *l;
            }
        }
    }
    Ok((geometry, out))
}

/// Thresholds turning log-odds into trinary cells.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogOddsThresholds {
    /// Free below this log-odds. Default -0.1.
    pub free_below: f32,
    /// Occupied above this log-odds. Default 0.1.
    pub occupied_above: f32,
}

impl Default for LogOddsThresholds {
    fn default() -> Self {
        Self {
            free_below: -0.1,
            occupied_above: 0.1,
        }
    }
}

/// A trinary grid from log-odds cells.
pub fn log_odds_to_trinary(
    geometry: &GridGeometry,
    log_odds: &[f32],
    thresholds: &LogOddsThresholds,
) -> OccupancyGrid {
    let cells = log_odds
        .iter()
        .map(|l| {
            if *l > thresholds.occupied_above {
                Occupancy::Occupied
            } else if *l < thresholds.free_below {
                Occupancy::Free
            } else {
                Occupancy::Unknown
            }
        })
        .collect();
    OccupancyGrid {
        geometry: *geometry,
        cells,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trinary_merge_covers_the_union_with_priorities() {
        let mut a = OccupancyGrid::filled(
            GridGeometry::new(Vec2::new(0.0, 0.0), 0.1, 10, 10),
            Occupancy::Free,
        );
        a.set(9, 9, Occupancy::Occupied);
        let mut b = OccupancyGrid::filled(
            GridGeometry::new(Vec2::new(0.5, 0.5), 0.1, 10, 10),
            Occupancy::Unknown,
        );
        b.set(0, 0, Occupancy::Occupied); // world (0.55, 0.55): a's free cell (5, 5)
        b.set(4, 4, Occupancy::Free); // a's occupied cell (9, 9)
        let merged = merge_trinary(&[&a, &b]).expect("same resolution");
        assert_eq!(merged.geometry.width, 15);
        assert_eq!(merged.geometry.height, 15);
        assert_eq!(merged.geometry.origin_m, Vec2::ZERO);
        assert_eq!(
            merged.get(5, 5),
            Occupancy::Occupied,
            "occupied wins over free"
        );
        assert_eq!(
            merged.get(9, 9),
            Occupancy::Occupied,
            "free does not clear occupied"
        );
        assert_eq!(merged.get(2, 2), Occupancy::Free);
        assert_eq!(merged.get(14, 14), Occupancy::Unknown);
        assert_eq!(merged.get(14, 0), Occupancy::Unknown, "outside both maps");
        let c = OccupancyGrid::filled(GridGeometry::new(Vec2::ZERO, 0.05, 4, 4), Occupancy::Free);
        assert!(matches!(
            merge_trinary(&[&a, &c]),
            Err(MergeError::Resolution { map_index: 1, .. })
        ));
        assert_eq!(merge_trinary(&[]), Err(MergeError::Empty));
    }

    #[test]
    fn log_odds_merge_sums_evidence() {
        let ga = GridGeometry::new(Vec2::new(-1.0, 0.0), 0.5, 4, 2);
        let gb = GridGeometry::new(Vec2::new(0.0, 0.0), 0.5, 4, 2);
        let a = vec![-0.4f32; 8];
        let b = vec![0.85f32; 8];
        let (g, merged) = merge_log_odds(&[(&ga, &a), (&gb, &b)]).expect("same resolution");
        assert_eq!((g.width, g.height), (6, 2));
        assert_eq!(merged[0], -0.4);
        assert!((merged[2] - 0.45).abs() < 1e-6, "overlap sums");
        assert_eq!(merged[5], 0.85);
        let grid = log_odds_to_trinary(&g, &merged, &LogOddsThresholds::default());
        assert_eq!(grid.get(0, 0), Occupancy::Free);
        assert_eq!(grid.get(3, 1), Occupancy::Occupied);
    }
}
