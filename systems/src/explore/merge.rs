//! Merging several robots' maps into one that covers their union.
//!
//! The maps must share one frame and the cell side. Their origins need not lie on one lattice:
//! each map is placed at the cell offset nearest to its origin relative to the first map's, so
//! an origin off the lattice moves by at most half a cell. A map in another frame (a robot that
//! did not know its teammates' starts, aligned since) is first resampled into the shared one
//! ([`transform_trinary`]).

use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
use rove_engine::math::{Pose2, Real, Vec2, floor_i64};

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

/// `grid` (in its own frame) resampled into the frame `target_from_grid` maps it to, at the same
/// cell side, on the cell lattice through `lattice_origin_m` (target frame): each target cell
/// takes the value of the source cell its centre falls in (nearest neighbour), unknown outside
/// the source. The result covers the source's rotated bounding box.
pub fn transform_trinary(
    grid: &OccupancyGrid,
    target_from_grid: &Pose2,
    lattice_origin_m: Vec2,
) -> OccupancyGrid {
    let g = grid.geometry;
    let cell = g.cell_m;
    let size = Vec2::new(g.width as Real, g.height as Real) * cell;
    let corners = [
        g.origin_m,
        g.origin_m + Vec2::new(size.x, 0.0),
        g.origin_m + Vec2::new(0.0, size.y),
        g.origin_m + size,
    ];
    let (mut lo, mut hi) = (Vec2::splat(Real::INFINITY), Vec2::splat(Real::NEG_INFINITY));
    for c in corners {
        let q = target_from_grid.transform_point(c);
        lo = lo.min(q);
        hi = hi.max(q);
    }
    if !(lo.is_finite() && hi.is_finite()) || g.width == 0 || g.height == 0 {
        return OccupancyGrid::filled(
            GridGeometry::new(lattice_origin_m, cell, 0, 0),
            Occupancy::Unknown,
        );
    }
    let k0 = ((lo - lattice_origin_m) / cell).floor();
    let k1 = ((hi - lattice_origin_m) / cell).ceil();
    let origin = lattice_origin_m + k0 * cell;
    let (w, h) = ((k1.x - k0.x) as u32, (k1.y - k0.y) as u32);
    let geometry = GridGeometry::new(origin, cell, w, h);
    let mut out = OccupancyGrid::filled(geometry, Occupancy::Unknown);
    let grid_from_target = target_from_grid.inverse();
    // Walk the target's cell centres in the source's frame by constant steps.
    let first = grid_from_target.transform_point(origin + Vec2::splat(0.5 * cell));
    let step_x = grid_from_target.rotate_vector(Vec2::new(cell, 0.0));
    let step_y = grid_from_target.rotate_vector(Vec2::new(0.0, cell));
    let (sw, sh) = (g.width as i64, g.height as i64);
    for y in 0..h as usize {
        let row_start = first + step_y * y as Real;
        for x in 0..w as usize {
            let p = (row_start + step_x * x as Real - g.origin_m) / cell;
            let (sx, sy) = (floor_i64(p.x), floor_i64(p.y));
            if sx >= 0 && sy >= 0 && sx < sw && sy < sh {
                out.cells[y * w as usize + x] = grid.cells[(sy * sw + sx) as usize];
            }
        }
    }
    out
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
    fn a_map_in_another_frame_is_resampled_into_the_shared_one() {
        // A 2 x 1 m map at 0.1 m with a wall cell at its local (1.55, 0.25).
        let mut local =
            OccupancyGrid::filled(GridGeometry::new(Vec2::ZERO, 0.1, 20, 10), Occupancy::Free);
        local.set(15, 2, Occupancy::Occupied);
        // Its frame lies at (3, -1) in the shared one, turned by 90 degrees.
        let shared_from_local = Pose2::new(3.0, -1.0, std::f32::consts::FRAC_PI_2);
        let out = transform_trinary(&local, &shared_from_local, Vec2::new(-0.3, 0.2));
        // The wall reads back at its true place: (3 - 0.25, -1 + 1.55).
        let wall = shared_from_local.transform_point(Vec2::new(1.55, 0.25));
        let (x, y) = out.geometry.cell_of(wall).expect("inside");
        assert_eq!(out.get(x as i64, y as i64), Occupancy::Occupied);
        assert!((wall - Vec2::new(2.75, 0.55)).length() < 1e-5);
        // On the requested lattice, 1 x 2 m (plus the lattice's rounding), free inside.
        let o = out.geometry.origin_m;
        let on_lattice = |v: Real| ((v / 0.1).round() - v / 0.1).abs() < 1e-3;
        assert!(on_lattice(o.x) && on_lattice(o.y), "{o}");
        assert!(
            (10..=11).contains(&out.geometry.width) && (20..=21).contains(&out.geometry.height)
        );
        let inside = shared_from_local.transform_point(Vec2::new(0.5, 0.5));
        let (x, y) = out.geometry.cell_of(inside).expect("inside");
        assert_eq!(out.get(x as i64, y as i64), Occupancy::Free);
        assert_eq!(
            out.cells
                .iter()
                .filter(|c| **c == Occupancy::Occupied)
                .count(),
            1
        );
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
