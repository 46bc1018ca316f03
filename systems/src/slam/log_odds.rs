//! One level of the map: a log-odds occupancy grid (hector's `GridMapLogOdds`) with a cached
//! probability per cell, ray-traced scan updates and bilinear interpolation of the probability and
//! its gradient (eq. 1-3 of the paper).

use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
use rove_engine::math::{Real, Vec2};

/// The log-odds increments and clamp of a map update, with a table of the probability over the
/// clamped log-odds range (linear interpolation between 1/1024 steps, error below 1e-7), which
/// saves an `exp` per updated cell.
#[derive(Clone, Debug, PartialEq)]
pub struct UpdateParams {
    /// Added to a cell a beam passes through (negative).
    pub log_odds_free: Real,
    /// Added to a cell a beam ends in (positive).
    pub log_odds_occupied: Real,
    /// Lower clamp.
    pub log_odds_min: Real,
    /// Upper clamp.
    pub log_odds_max: Real,
    /// A beam that hits leaves the cells within this distance before its end cell unmarked (not
    /// free), metres; see [`crate::slam::HectorConfig::hit_free_gap_m`]. Default 0.
    pub hit_free_gap_m: Real,
    probability_table: Vec<Real>,
}

/// Table entries per unit of log-odds.
const TABLE_STEPS_PER_UNIT: Real = 1024.0;

impl UpdateParams {
    /// Parameters from the increments and the clamp (`log_odds_min < 0 < log_odds_max`).
    pub fn new(
        log_odds_free: Real,
        log_odds_occupied: Real,
        log_odds_min: Real,
        log_odds_max: Real,
    ) -> Self {
        let span = (log_odds_max - log_odds_min).max(0.0);
        let steps = (span * TABLE_STEPS_PER_UNIT).ceil() as usize + 2;
        let probability_table = (0..steps)
            .map(|i| {
                probability_from_log_odds(log_odds_min + i as Real / TABLE_STEPS_PER_UNIT) - 0.5
            })
            .collect();
        Self {
            log_odds_free,
            log_odds_occupied,
            log_odds_min,
            log_odds_max,
            hit_free_gap_m: 0.0,
            probability_table,
        }
    }

    /// The probability of a clamped log-odds value, from the table.
    #[inline]
    pub fn probability(&self, log_odds: Real) -> Real {
        self.centred_probability(log_odds) + 0.5
    }

    /// `probability(log_odds) - 0.5`, from the table (the table stores centred values).
    #[inline]
    pub fn centred_probability(&self, log_odds: Real) -> Real {
        // NaN (never produced by the updates, which add finite increments and clamp) reads as unknown.
        let log_odds = if log_odds.is_nan() { 0.0 } else { log_odds };
        let x = (log_odds - self.log_odds_min) * TABLE_STEPS_PER_UNIT;
        let last = (self.probability_table.len() - 2) as i32;
        // `as i32` saturates (NaN -> 0); the clamp keeps i + 1 inside.
        let i = (x as i32).clamp(0, last) as usize;
        let frac = (x - i as Real).clamp(0.0, 1.0);
        let (a, b) = (self.probability_table[i], self.probability_table[i + 1]);
        a + (b - a) * frac
    }
}

/// The per-scan stamps of hector's update-index trick: a cell whose stamp equals `mark_free` was
/// already marked free by this scan, `mark_occupied` already marked occupied.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UpdateStamps {
    /// Stamp of "marked free by the current scan".
    pub mark_free: u32,
    /// Stamp of "marked occupied by the current scan" (greater than `mark_free`).
    pub mark_occupied: u32,
}

/// Converts log-odds to an occupancy probability (`odds / (1 + odds)`).
#[inline]
pub fn probability_from_log_odds(log_odds: Real) -> Real {
    1.0 / (1.0 + (-log_odds).exp())
}

/// The map value and its gradient at a point, in cell units: `(M, dM/dx, dM/dy)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interpolated {
    /// Interpolated occupancy probability in `[0, 1]`.
    pub value: Real,
    /// Derivative along x, per cell.
    pub d_dx: Real,
    /// Derivative along y, per cell.
    pub d_dy: Real,
}

/// A log-odds occupancy grid. Unknown cells hold log-odds 0 (probability 0.5).
///
/// Conventions: the grid's [`GridGeometry`] (origin = lower-left corner of cell (0, 0), row 0 at
/// the bottom, row-major). For interpolation a cell's value sits at its **centre**: "centre
/// coordinates" are `world_to_grid(p) - 0.5`, so cell `(i, j)` is at `(i, j)`.
#[derive(Clone, Debug)]
pub struct LogOddsGrid {
    geometry: GridGeometry,
    log_odds: Vec<Real>,
    /// Occupancy probability minus 0.5 (so 0 = unknown and a new grid is zeroed memory, which the
    /// allocator hands out without writing it).
    centred: Vec<Real>,
    stamps: Vec<u32>,
}

impl LogOddsGrid {
    /// An unknown grid.
    pub fn new(geometry: GridGeometry) -> Self {
        let n = geometry.len();
        Self {
            geometry,
            log_odds: vec![0.0; n],
            centred: vec![0.0; n],
            stamps: vec![0; n],
        }
    }

    /// An unknown grid of `geometry` in this grid's memory (the buffers are kept, cleared
    /// and resized).
    pub fn reset(mut self, geometry: GridGeometry) -> Self {
        let n = geometry.len();
        self.geometry = geometry;
        for v in [&mut self.log_odds, &mut self.centred] {
            v.clear();
            v.resize(n, 0.0);
        }
        self.stamps.clear();
        self.stamps.resize(n, 0);
        self
    }

    /// Placement and size.
    #[inline]
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// Row-major log-odds values.
    pub fn log_odds(&self) -> &[Real] {
        &self.log_odds
    }

    /// Row-major occupancy probabilities minus 0.5 (0 = unknown), as the matcher reads them.
    pub fn centred_probabilities(&self) -> &[Real] {
        &self.centred
    }

    /// Occupancy probability of cell `(x, y)`; 0.5 (unknown) outside.
    pub fn probability_at(&self, x: i64, y: i64) -> Real {
        if self.geometry.contains(x, y) {
            self.centred[self.geometry.index(x as u32, y as u32)] + 0.5
        } else {
            0.5
        }
    }

    /// Log-odds of cell `(x, y)`; 0 (unknown) outside.
    pub fn log_odds_at(&self, x: i64, y: i64) -> Real {
        if self.geometry.contains(x, y) {
            self.log_odds[self.geometry.index(x as u32, y as u32)]
        } else {
            0.0
        }
    }

    /// Re-places the grid at a new geometry with the same cell size, keeping the values of cells
    /// that exist in both; `offset_cells` is the position of the old cell (0, 0) in the new grid.
    ///
    /// The update stamps start again at 0: call it between scans, never during one. Every stamp
    /// of an earlier scan is below the next scan's, which is all a stamp is compared against,
    /// so dropping them changes no update (and saves copying, and touching, a third of the
    /// grid's memory).
    pub fn resize(&mut self, geometry: GridGeometry, offset_cells: (u32, u32)) {
        let mut grown = LogOddsGrid::new(geometry);
        let old = &self.geometry;
        for y in 0..old.height {
            let ny = y + offset_cells.1;
            if ny >= geometry.height {
                break;
            }
            let copy_w = old.width.min(geometry.width.saturating_sub(offset_cells.0)) as usize;
            let src = old.index(0, y);
            let dst = geometry.index(offset_cells.0, ny);
            grown.log_odds[dst..dst + copy_w].copy_from_slice(&self.log_odds[src..src + copy_w]);
            grown.centred[dst..dst + copy_w].copy_from_slice(&self.centred[src..src + copy_w]);
        }
        *self = grown;
    }

    /// Sets every stamp to 0 (when the shared update counter wraps).
    pub fn reset_stamps(&mut self) {
        self.stamps.fill(0);
    }

    #[inline(always)]
    fn set_log_odds(&mut self, cell_index: usize, log_odds: Real, params: &UpdateParams) {
        self.log_odds[cell_index] = log_odds;
        self.centred[cell_index] = params.centred_probability(log_odds);
    }

    #[inline(always)]
    fn mark_free(&mut self, cell_index: usize, params: &UpdateParams, stamps: UpdateStamps) {
        let stamp = &mut self.stamps[cell_index];
        if *stamp < stamps.mark_free {
            *stamp = stamps.mark_free;
            let old = self.log_odds[cell_index];
            // Most free cells of a revisited area sit at the clamp: nothing to recompute.
            if old > params.log_odds_min {
                let l = (old + params.log_odds_free).max(params.log_odds_min);
                self.set_log_odds(cell_index, l, params);
            }
        }
    }

    #[inline(always)]
    fn mark_occupied(&mut self, cell_index: usize, params: &UpdateParams, stamps: UpdateStamps) {
        let stamp = self.stamps[cell_index];
        if stamp < stamps.mark_occupied {
            let mut l = self.log_odds[cell_index];
            if stamp == stamps.mark_free {
                // Undo this scan's free mark: a cell is either free or occupied for one scan.
                l -= params.log_odds_free;
            }
            l = (l + params.log_odds_occupied).clamp(params.log_odds_min, params.log_odds_max);
            self.set_log_odds(cell_index, l, params);
            self.stamps[cell_index] = stamps.mark_occupied;
        }
    }

    /// Traces one beam from `start` to `end`, both in grid coordinates (`world_to_grid`, corner
    /// based): every cell on the way is marked free once; the end cell is marked occupied when
    /// `end_is_hit`, else free. The segment is clipped to the grid, so any input (huge, NaN) is
    /// safe; a clipped end is never marked occupied.
    pub fn trace_beam(
        &mut self,
        start: Vec2,
        end: Vec2,
        end_is_hit: bool,
        params: &UpdateParams,
        stamps: UpdateStamps,
    ) {
        let w = self.geometry.width as Real;
        let h = self.geometry.height as Real;
        let Some((a, b, end_clipped)) = clip_segment(start, end, w, h) else {
            return;
        };
        let width = self.geometry.width as i32;
        let max_x = width - 1;
        let max_y = self.geometry.height as i32 - 1;
        // Clipping keeps both ends inside; the clamp is a guard against float rounding.
        let (x0, y0) = ((a.x as i32).clamp(0, max_x), (a.y as i32).clamp(0, max_y));
        let (x1, y1) = ((b.x as i32).clamp(0, max_x), (b.y as i32).clamp(0, max_y));
        // Integer DDA: one cell per step along the major axis, the minor axis advanced by a 32.32
        // fixed-point slope, starting at half a cell so it rounds like Bresenham. Branch-free steps.
        let (dx, dy) = (x1 - x0, y1 - y0);
        let step_x = dx.signum() as isize;
        let step_y = dy.signum() as isize * width as isize;
        let (major, minor, n, minor_len) = if dx.abs() >= dy.abs() {
            (step_x, step_y, dx.abs(), dy.abs())
        } else {
            (step_y, step_x, dy.abs(), dx.abs())
        };
        const ONE: u64 = 1 << 32;
        let slope = if n > 0 {
            ((minor_len as u64) << 32) / n as u64
        } else {
            0
        };
        let mut frac = ONE / 2;
        let mut cell_index = y0 as isize * width as isize + x0 as isize;
        let hit = end_is_hit && !end_clipped;
        let gap_cells = if hit {
            (params.hit_free_gap_m / self.geometry.cell_m).round() as i32
        } else {
            0
        };
        let free_steps = (n - gap_cells.clamp(0, n)).max(0);
        let mut advance = |cell_index: &mut isize| {
            frac += slope;
            let carry = (frac >> 32) as isize;
            frac &= ONE - 1;
            *cell_index += major + carry * minor;
        };
        for _ in 0..free_steps {
            self.mark_free(cell_index as usize, params, stamps);
            advance(&mut cell_index);
        }
        for _ in free_steps..n {
            advance(&mut cell_index);
        }
        if hit {
            self.mark_occupied(cell_index as usize, params, stamps);
        } else {
            self.mark_free(cell_index as usize, params, stamps);
        }
    }

    /// Bilinear interpolation of the probability and its gradient at `centre` (centre
    /// coordinates: cell `(i, j)` at `(i, j)`), eq. 1-3. `None` outside the grid (or NaN).
    #[inline(always)]
    pub fn interpolate(&self, centre: Vec2) -> Option<Interpolated> {
        let w = self.geometry.width as usize;
        // `>= 0` and `< w - 1` are false for NaN, so NaN is rejected here too.
        if !(centre.x >= 0.0
            && centre.y >= 0.0
            && centre.x < (self.geometry.width - 1) as Real
            && centre.y < (self.geometry.height - 1) as Real)
        {
            return None;
        }
        // f32 -> i32 is one instruction plus a saturation fix-up; f32 -> usize costs several.
        let ix = centre.x as i32;
        let iy = centre.y as i32;
        let fx = centre.x - ix as Real;
        let fy = centre.y - iy as Real;
        let i = iy as usize * w + ix as usize;
        let lower = &self.centred[i..i + 2];
        let upper = &self.centred[i + w..i + w + 2];
        let (p00, p10, p01, p11) = (lower[0], lower[1], upper[0], upper[1]);
        let (gx, gy) = (1.0 - fx, 1.0 - fy);
        Some(Interpolated {
            value: 0.5 + (p00 * gx + p10 * fx) * gy + (p01 * gx + p11 * fx) * fy,
            d_dx: (p10 - p00) * gy + (p11 - p01) * fy,
            d_dy: (p01 - p00) * gx + (p11 - p10) * fx,
        })
    }

    /// The trinary grid: occupied where the probability is above `occupied_above`, free where it is
    /// below `free_below`, else unknown.
    pub fn to_occupancy_grid(&self, occupied_above: Real, free_below: Real) -> OccupancyGrid {
        OccupancyGrid {
            geometry: self.geometry,
            cells: self
                .centred
                .iter()
                .zip(&self.log_odds)
                .map(|(&centred, &l)| {
                    let p = centred + 0.5;
                    if l != 0.0 && p > occupied_above {
                        Occupancy::Occupied
                    } else if l != 0.0 && p < free_below {
                        Occupancy::Free
                    } else {
                        Occupancy::Unknown
                    }
                })
                .collect(),
        }
    }
}

/// Clips the segment `a -> b` to the box `[0, w) x [0, h)` (Liang-Barsky). Returns the clipped
/// ends and whether `b` was cut off; `None` when the segment misses the box or is not finite.
fn clip_segment(a: Vec2, b: Vec2, w: Real, h: Real) -> Option<(Vec2, Vec2, bool)> {
    if !(a.is_finite() && b.is_finite()) {
        return None;
    }
    // Stay a hair inside the upper bounds so that the floor of a clipped point is a valid cell.
    let (max_x, max_y) = (w - w.max(1.0) * 1e-6 - 1e-4, h - h.max(1.0) * 1e-6 - 1e-4);
    let d = b - a;
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    for (p, q) in [
        (-d.x, a.x),
        (d.x, max_x - a.x),
        (-d.y, a.y),
        (d.y, max_y - a.y),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
            if t0 > t1 {
                return None;
            }
        }
    }
    let start = a + d * t0;
    let end = if t1 < 1.0 { a + d * t1 } else { b };
    Some((start, end, t1 < 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> UpdateParams {
        UpdateParams::new(-0.4, 2.2, -2.0, 3.5)
    }

    fn grid(w: u32, h: u32) -> LogOddsGrid {
        LogOddsGrid::new(GridGeometry::new(Vec2::ZERO, 1.0, w, h))
    }

    #[test]
    fn beam_marks_free_then_occupied() {
        let mut g = grid(10, 10);
        let stamps = UpdateStamps {
            mark_free: 1,
            mark_occupied: 2,
        };
        g.trace_beam(
            Vec2::new(0.5, 0.5),
            Vec2::new(5.5, 0.5),
            true,
            &params(),
            stamps,
        );
        for x in 0..5 {
            assert!(
                (g.log_odds_at(x, 0) + 0.4).abs() < 1e-6,
                "cell {x} free once"
            );
        }
        assert!(
            (g.log_odds_at(5, 0) - 2.2).abs() < 1e-6,
            "end cell occupied"
        );
        assert_eq!(g.log_odds_at(6, 0), 0.0, "past the end untouched");
        // The same scan again: no cell is updated twice.
        g.trace_beam(
            Vec2::new(0.5, 0.5),
            Vec2::new(5.5, 0.5),
            true,
            &params(),
            stamps,
        );
        assert!((g.log_odds_at(2, 0) + 0.4).abs() < 1e-6, "still free once");
        assert!(
            (g.log_odds_at(5, 0) - 2.2).abs() < 1e-6,
            "still occupied once"
        );
        // Another beam of the same scan ending in a cell marked free: free is undone.
        g.trace_beam(
            Vec2::new(3.5, 5.5),
            Vec2::new(3.5, 0.5),
            true,
            &params(),
            stamps,
        );
        assert!(
            (g.log_odds_at(3, 0) - 2.2).abs() < 1e-6,
            "free undone, then occupied: {}",
            g.log_odds_at(3, 0)
        );
    }

    #[test]
    fn probability_table_is_accurate() {
        let p = params();
        for k in 0..=5500 {
            let l = -2.0 + k as f32 * 0.001;
            assert!(
                (p.probability(l) - probability_from_log_odds(l)).abs() < 1e-6,
                "at {l}"
            );
        }
        assert!((p.probability(-5.0) - probability_from_log_odds(-2.0)).abs() < 1e-6);
        assert!(p.probability(f32::NAN).is_finite());
    }

    #[test]
    fn clamped_log_odds() {
        let mut g = grid(4, 1);
        for k in 0..20u32 {
            let stamps = UpdateStamps {
                mark_free: 3 * k + 1,
                mark_occupied: 3 * k + 2,
            };
            g.trace_beam(
                Vec2::new(0.5, 0.5),
                Vec2::new(3.5, 0.5),
                true,
                &params(),
                stamps,
            );
        }
        assert_eq!(g.log_odds_at(0, 0), -2.0);
        assert_eq!(g.log_odds_at(3, 0), 3.5);
    }

    #[test]
    fn clipping_never_leaves_the_grid() {
        let mut g = grid(8, 8);
        let stamps = UpdateStamps {
            mark_free: 1,
            mark_occupied: 2,
        };
        let p = params();
        let cases = [
            (Vec2::new(4.0, 4.0), Vec2::new(1e9, -1e9)),
            (Vec2::new(-100.0, 4.0), Vec2::new(100.0, 4.0)),
            (Vec2::new(f32::NAN, 0.0), Vec2::new(1.0, 1.0)),
            (Vec2::new(4.0, 4.0), Vec2::new(f32::INFINITY, 1.0)),
            (Vec2::new(8.0, 8.0), Vec2::new(8.0, 8.0)),
            (Vec2::new(-1.0, -1.0), Vec2::new(-5.0, 3.0)),
            (Vec2::new(7.99999, 7.99999), Vec2::new(0.0, 7.999999)),
        ];
        for (a, b) in cases {
            g.trace_beam(a, b, true, &p, stamps);
        }
        let (_, occupied, _) = g.to_occupancy_grid(0.5, 0.5).counts();
        assert!(
            occupied <= 1,
            "only unclipped ends are occupied: {occupied}"
        );
    }

    #[test]
    fn interpolation_matches_bilinear_and_gradient() {
        let mut g = grid(3, 3);
        // Occupy cell (1, 1) once.
        g.trace_beam(
            Vec2::new(1.5, 1.5),
            Vec2::new(1.5, 1.5),
            true,
            &params(),
            UpdateStamps {
                mark_free: 1,
                mark_occupied: 2,
            },
        );
        let p = probability_from_log_odds(2.2);
        let at_centre = g.interpolate(Vec2::new(1.0, 1.0)).expect("inside");
        assert!(
            (at_centre.value - p).abs() < 1e-6,
            "a cell's value sits at its centre"
        );
        assert!(
            g.interpolate(Vec2::new(2.0, 1.0)).is_none(),
            "the last column has no right neighbour"
        );
        let v = g.interpolate(Vec2::new(0.5, 0.5)).expect("inside");
        let expected = (0.5 * 3.0 + p) / 4.0;
        assert!((v.value - expected).abs() < 1e-6, "{v:?}");
        assert!((v.d_dx - (p - 0.5) * 0.5).abs() < 1e-6, "{v:?}");
        assert!((v.d_dy - (p - 0.5) * 0.5).abs() < 1e-6, "{v:?}");
        // Numerical gradient.
        let e = 1e-3;
        let vx = g
            .interpolate(Vec2::new(0.3 + e, 0.6))
            .expect("inside")
            .value;
        let vx0 = g
            .interpolate(Vec2::new(0.3 - e, 0.6))
            .expect("inside")
            .value;
        let d = g.interpolate(Vec2::new(0.3, 0.6)).expect("inside");
        assert!(((vx - vx0) / (2.0 * e) - d.d_dx).abs() < 1e-3);
        assert!(g.interpolate(Vec2::new(f32::NAN, 0.5)).is_none());
        assert!(g.interpolate(Vec2::new(-0.1, 0.5)).is_none());
    }

    #[test]
    fn resize_keeps_values() {
        let mut g = grid(4, 4);
        g.trace_beam(
            Vec2::new(0.5, 0.5),
            Vec2::new(3.5, 3.5),
            true,
            &params(),
            UpdateStamps {
                mark_free: 1,
                mark_occupied: 2,
            },
        );
        let before = g.log_odds_at(3, 3);
        g.resize(GridGeometry::new(Vec2::new(-2.0, -1.0), 1.0, 8, 8), (2, 1));
        assert_eq!(g.log_odds_at(5, 4), before);
        assert_eq!(g.log_odds_at(0, 0), 0.0);
    }
}
