//! The multi-resolution map (hector's `MapRepMultiMap`): one [`LogOddsGrid`] per level, cells of
//! `cell_m * 2^level`, every level updated from the scan (not downsampled). All levels cover the
//! same square-aligned world rectangle, which grows when a scan approaches its border.

use super::config::HectorConfig;
use super::log_odds::{LogOddsGrid, UpdateParams, UpdateStamps};
use rayon::prelude::*;
use rove_engine::grid::GridGeometry;
use rove_engine::math::{Pose2, Real, Vec2};

/// Extra room added around what a scan needs when the map grows, metres.
const GROW_MARGIN_M: Real = 10.0;

/// The map pyramid. Level 0 is the finest.
#[derive(Clone, Debug)]
pub struct MapPyramid {
    levels: Vec<LogOddsGrid>,
    num_levels: usize,
    cell_m: Real,
    /// Lower-left corner of the map, in coarsest cells.
    origin_coarse: (i64, i64),
    /// Size of the map, in coarsest cells.
    size_coarse: (u32, u32),
    max_side_coarse: u32,
    params: UpdateParams,
    update_counter: u32,
    /// Scratch: scan end points in world coordinates, reused between scans.
    ends_in_world: Vec<Vec2>,
}

impl MapPyramid {
    /// An unknown map of `config.initial_map_size_m` centred on `center_in_world`.
    pub fn new(config: &HectorConfig, center_in_world: Vec2) -> Self {
        let mut pyramid = Self::unallocated(config, center_in_world);
        for level in 0..pyramid.num_levels {
            let geometry = pyramid.level_geometry(level);
            pyramid.levels.push(LogOddsGrid::new(geometry));
        }
        pyramid
    }

    /// [`MapPyramid::new`]'s map without its levels allocated.
    fn unallocated(config: &HectorConfig, center_in_world: Vec2) -> Self {
        let levels = config.levels.max(1);
        let max_side_coarse = (config.max_map_side_cells >> (levels - 1)).max(4);
        let (origin_coarse, size_coarse) = Self::new_extent(config, center_in_world);
        Self {
            levels: Vec::with_capacity(levels),
            num_levels: levels,
            cell_m: config.cell_m,
            origin_coarse,
            size_coarse,
            max_side_coarse,
            params: {
                let mut params = UpdateParams::new(
                    config.log_odds_free(),
                    config.log_odds_occupied(),
                    config.log_odds_min,
                    config.log_odds_max,
                );
                params.hit_free_gap_m = config.hit_free_gap_m;
                params
            },
            update_counter: 0,
            ends_in_world: Vec::new(),
        }
    }

    /// The unknown map that [`MapPyramid::new`] followed by [`MapPyramid::grow_to_include`]
    /// of `[lo, hi]` gives (the same extent, cell for cell), allocated once at that extent, in
    /// the memory of `recycled` when given (a map no longer needed: re-rendering a large map
    /// then reuses pages already mapped instead of faulting in fresh ones).
    pub fn covering(
        config: &HectorConfig,
        center_in_world: Vec2,
        lo: Vec2,
        hi: Vec2,
        recycled: Option<MapPyramid>,
    ) -> Self {
        let mut pyramid = Self::unallocated(config, center_in_world);
        pyramid.plan_growth(lo, hi);
        let mut old_levels = recycled.map(|r| r.levels).unwrap_or_default().into_iter();
        for level in 0..pyramid.num_levels {
            let geometry = pyramid.level_geometry(level);
            pyramid.levels.push(match old_levels.next() {
                Some(old) => old.reset(geometry),
                None => LogOddsGrid::new(geometry),
            });
        }
        pyramid
    }

    /// The origin and size (coarsest cells) of [`MapPyramid::new`]'s map.
    fn new_extent(config: &HectorConfig, center_in_world: Vec2) -> ((i64, i64), (u32, u32)) {
        let levels = config.levels.max(1);
        let coarse_cell = config.cell_m * (1u32 << (levels - 1)) as Real;
        let max_side_coarse = (config.max_map_side_cells >> (levels - 1)).max(4);
        let side =
            ((config.initial_map_size_m / coarse_cell).ceil() as u32).clamp(4, max_side_coarse);
        let center = if center_in_world.is_finite() {
            center_in_world
        } else {
            Vec2::ZERO
        };
        let origin_coarse = (
            (center.x / coarse_cell).round() as i64 - side as i64 / 2,
            (center.y / coarse_cell).round() as i64 - side as i64 / 2,
        );
        (origin_coarse, (side, side))
    }

    /// Number of levels.
    pub fn num_levels(&self) -> usize {
        self.levels.len()
    }

    /// Level `level` (0 = finest). Panics when `level >= num_levels()`.
    pub fn level(&self, level: usize) -> &LogOddsGrid {
        &self.levels[level]
    }

    /// The finest level.
    pub fn finest(&self) -> &LogOddsGrid {
        &self.levels[0]
    }

    fn coarse_cell_m(&self) -> Real {
        self.cell_m * (1u32 << (self.levels_count() - 1)) as Real
    }

    fn levels_count(&self) -> usize {
        self.num_levels
    }

    fn level_geometry(&self, level: usize) -> GridGeometry {
        self.clone_extent().level_geometry(level)
    }

    /// The world rectangle the map covers: `(lower_left, upper_right)`.
    pub fn bounds_m(&self) -> (Vec2, Vec2) {
        let g = self.levels[0].geometry();
        (g.origin_m, g.origin_m + g.size_m())
    }

    /// Grows the map (keeping its content) so that the box `[lo, hi]` plus a margin fits, within
    /// the size limit. Returns `false` when the box does not fully fit even after growing.
    pub fn grow_to_include(&mut self, lo: Vec2, hi: Vec2) -> bool {
        let from = self.origin_coarse;
        let size = self.size_coarse;
        let fits = self.plan_growth(lo, hi);
        if (self.origin_coarse, self.size_coarse) != (from, size) {
            for level in 0..self.levels.len() {
                self.resize_level(level, from);
            }
        }
        fits
    }

    /// The world rectangle of the planned extent (what [`MapPyramid::bounds_m`] is once the
    /// levels are resized to it).
    fn planned_bounds_m(&self) -> (Vec2, Vec2) {
        let g = self.level_geometry(0);
        (g.origin_m, g.origin_m + g.size_m())
    }

    /// Plans the growth [`MapPyramid::grow_to_include`] makes (the extent only; the levels are
    /// resized by the caller). Returns whether the box fits the planned extent.
    fn plan_growth(&mut self, lo: Vec2, hi: Vec2) -> bool {
        if !(lo.is_finite() && hi.is_finite()) {
            return false;
        }
        let (map_lo, map_hi) = self.planned_bounds_m();
        if lo.x >= map_lo.x + 1.0
            && lo.y >= map_lo.y + 1.0
            && hi.x <= map_hi.x - 1.0
            && hi.y <= map_hi.y - 1.0
        {
            return true;
        }
        let coarse_cell = self.coarse_cell_m();
        // Grow geometrically (by at least half the current size on a side that needs it) so that
        // a map growing with exploration is copied O(log n) times, not once per scan.
        let size = map_hi - map_lo;
        let margin_x = GROW_MARGIN_M.max(0.5 * size.x);
        let margin_y = GROW_MARGIN_M.max(0.5 * size.y);
        let to_cells = |v: Real| (v as f64 / coarse_cell as f64).clamp(-1e12, 1e12);
        let want_lo_x = if lo.x < map_lo.x + 1.0 {
            to_cells(lo.x - margin_x).floor() as i64
        } else {
            i64::MAX
        };
        let want_lo_y = if lo.y < map_lo.y + 1.0 {
            to_cells(lo.y - margin_y).floor() as i64
        } else {
            i64::MAX
        };
        let want_hi_x = if hi.x > map_hi.x - 1.0 {
            to_cells(hi.x + margin_x).ceil() as i64
        } else {
            i64::MIN
        };
        let want_hi_y = if hi.y > map_hi.y - 1.0 {
            to_cells(hi.y + margin_y).ceil() as i64
        } else {
            i64::MIN
        };
        let (ox, oy) = self.origin_coarse;
        let (sx, sy) = (self.size_coarse.0 as i64, self.size_coarse.1 as i64);
        let max = self.max_side_coarse as i64;
        // Grow each axis towards the side that needs it, never beyond the limit.
        let grow_axis = |origin: i64, size: i64, want_lo: i64, want_hi: i64| -> (i64, i64) {
            let mut new_lo = origin.min(want_lo);
            let mut new_hi = (origin + size).max(want_hi);
            if new_hi - new_lo > max {
                // Keep the old extent and spend the remaining room on the needed side(s).
                let room = max - size;
                let need_lo = origin - new_lo;
                let need_hi = new_hi - (origin + size);
                let take_lo = need_lo.clamp(0, room.max(0));
                let take_hi = need_hi.clamp(0, (room - take_lo).max(0));
                new_lo = origin - take_lo;
                new_hi = origin + size + take_hi;
            }
            (new_lo, new_hi - new_lo)
        };
        let (nox, nsx) = grow_axis(ox, sx, want_lo_x, want_hi_x);
        let (noy, nsy) = grow_axis(oy, sy, want_lo_y, want_hi_y);
        if (nox, noy, nsx, nsy) != (ox, oy, sx, sy) {
            self.origin_coarse = (nox, noy);
            self.size_coarse = (nsx as u32, nsy as u32);
        }
        let (map_lo, map_hi) = self.planned_bounds_m();
        lo.x >= map_lo.x && lo.y >= map_lo.y && hi.x <= map_hi.x && hi.y <= map_hi.y
    }

    /// Resizes level `level` from the extent with origin `from` (coarsest cells) to the
    /// planned one, keeping its content.
    fn resize_level(&mut self, level: usize, from: (i64, i64)) {
        self.clone_extent()
            .resize_level(&mut self.levels[level], level, from);
    }

    fn next_stamps(&mut self) -> UpdateStamps {
        let (stamps, wrapped) = self.advance_stamps();
        if wrapped {
            for level in &mut self.levels {
                level.reset_stamps();
            }
        }
        stamps
    }

    /// The next scan's stamps, and whether the counter wrapped first (then every level's
    /// stamps must be reset before the scan).
    fn advance_stamps(&mut self) -> (UpdateStamps, bool) {
        let wrapped = self.update_counter > u32::MAX - 8;
        if wrapped {
            self.update_counter = 0;
        }
        let stamps = UpdateStamps {
            mark_free: self.update_counter + 1,
            mark_occupied: self.update_counter + 2,
        };
        self.update_counter += 3;
        (stamps, wrapped)
    }

    /// Integrates one scan taken at `world_from_sensor`: `hits_in_sensor` are beam end points
    /// (free along the beam, occupied at the end), `clears_in_sensor` end points of beams with no
    /// return (free along the beam and at the end). Grows the map as needed; whatever does not fit
    /// is clipped. A non-finite pose is ignored (returns `false`).
    pub fn integrate_scan(
        &mut self,
        world_from_sensor: &Pose2,
        hits_in_sensor: &[Vec2],
        clears_in_sensor: &[Vec2],
    ) -> bool {
        if !world_from_sensor.is_finite() {
            return false;
        }
        let mut ends = std::mem::take(&mut self.ends_in_world);
        let (lo, hi) = ends_in_world(
            world_from_sensor,
            hits_in_sensor,
            clears_in_sensor,
            &mut ends,
        );
        self.grow_to_include(lo, hi);
        let stamps = self.next_stamps();
        let origin = world_from_sensor.translation();
        for grid in &mut self.levels {
            trace_scan(
                grid,
                origin,
                &ends,
                hits_in_sensor.len(),
                &self.params,
                stamps,
            );
        }
        self.ends_in_world = ends;
        true
    }

    /// Integrates many scans in order, exactly as one [`MapPyramid::integrate_scan`] call after
    /// the other would (the same growth, stamps and cells), but with each level updated on its
    /// own rayon task: the re-rendering of a map from its keyframes.
    pub fn integrate_scans<'a>(&mut self, scans: impl IntoIterator<Item = ScanToIntegrate<'a>>) {
        // The sequence of growths, stamp resets and traces, planned once for every level.
        let mut steps = Vec::new();
        for scan in scans {
            if !scan.world_from_sensor.is_finite() {
                continue;
            }
            let mut ends = Vec::new();
            let (lo, hi) = ends_in_world(
                &scan.world_from_sensor,
                scan.hits_in_sensor,
                scan.clears_in_sensor,
                &mut ends,
            );
            let from = self.origin_coarse;
            let size = self.size_coarse;
            self.plan_growth(lo, hi);
            if (self.origin_coarse, self.size_coarse) != (from, size) {
                steps.push(Step::Grow {
                    from,
                    origin: self.origin_coarse,
                    size: self.size_coarse,
                });
            }
            let (stamps, wrapped) = self.advance_stamps();
            if wrapped {
                steps.push(Step::ResetStamps);
            }
            steps.push(Step::Trace {
                origin: scan.world_from_sensor.translation(),
                ends,
                num_hits: scan.hits_in_sensor.len(),
                stamps,
            });
        }
        let levels = std::mem::take(&mut self.levels);
        let start = self.clone_extent();
        let params = &self.params;
        let levels: Vec<LogOddsGrid> = levels
            .into_par_iter()
            .enumerate()
            .map(|(level, mut grid)| {
                // Each level replays the plan with its own geometry.
                let mut extent = start;
                for step in &steps {
                    match step {
                        Step::Grow { from, origin, size } => {
                            extent.origin_coarse = *origin;
                            extent.size_coarse = *size;
                            extent.resize_level(&mut grid, level, *from);
                        }
                        Step::ResetStamps => grid.reset_stamps(),
                        Step::Trace {
                            origin,
                            ends,
                            num_hits,
                            stamps,
                        } => trace_scan(&mut grid, *origin, ends, *num_hits, params, *stamps),
                    }
                }
                grid
            })
            .collect();
        self.levels = levels;
    }

    /// A copy of the extent bookkeeping without the levels (for [`MapPyramid::level_geometry`]).
    fn clone_extent(&self) -> Extent {
        Extent {
            num_levels: self.num_levels,
            cell_m: self.cell_m,
            origin_coarse: self.origin_coarse,
            size_coarse: self.size_coarse,
        }
    }
}

/// The end points of a scan at `world_from_sensor` (its hits, then its clears) into `ends`,
/// world frame; returns the box of the sensor and the finite ones.
fn ends_in_world(
    world_from_sensor: &Pose2,
    hits_in_sensor: &[Vec2],
    clears_in_sensor: &[Vec2],
    ends: &mut Vec<Vec2>,
) -> (Vec2, Vec2) {
    ends.clear();
    let origin = world_from_sensor.translation();
    let (mut lo, mut hi) = (origin, origin);
    for p in hits_in_sensor.iter().chain(clears_in_sensor) {
        let q = world_from_sensor.transform_point(*p);
        if q.is_finite() {
            lo = lo.min(q);
            hi = hi.max(q);
        }
        ends.push(q);
    }
    (lo, hi)
}

/// Traces the beams from `origin` to each of `ends` (world frame; the first `num_hits` end in
/// a hit) into one level.
fn trace_scan(
    grid: &mut LogOddsGrid,
    origin: Vec2,
    ends: &[Vec2],
    num_hits: usize,
    params: &UpdateParams,
    stamps: UpdateStamps,
) {
    let g = *grid.geometry();
    let start = g.world_to_grid(origin);
    for (i, end) in ends.iter().enumerate() {
        grid.trace_beam(start, g.world_to_grid(*end), i < num_hits, params, stamps);
    }
}

/// Where a pyramid lies: its origin and size in coarsest cells.
#[derive(Clone, Copy, Debug)]
struct Extent {
    num_levels: usize,
    cell_m: Real,
    origin_coarse: (i64, i64),
    size_coarse: (u32, u32),
}

impl Extent {
    /// Resizes `grid`, level `level` of a pyramid whose origin was `from` (coarsest cells), to
    /// this extent, keeping its content in place in the world.
    fn resize_level(&self, grid: &mut LogOddsGrid, level: usize, from: (i64, i64)) {
        let factor = 1i64 << (self.num_levels - 1 - level);
        let offset = (
            ((from.0 - self.origin_coarse.0) * factor) as u32,
            ((from.1 - self.origin_coarse.1) * factor) as u32,
        );
        grid.resize(self.level_geometry(level), offset);
    }

    fn level_geometry(&self, level: usize) -> GridGeometry {
        let coarse_cell = self.cell_m * (1u32 << (self.num_levels - 1)) as Real;
        let factor = 1u32 << (self.num_levels - 1 - level);
        GridGeometry::new(
            Vec2::new(
                self.origin_coarse.0 as Real * coarse_cell,
                self.origin_coarse.1 as Real * coarse_cell,
            ),
            self.cell_m * (1u32 << level) as Real,
            self.size_coarse.0 * factor,
            self.size_coarse.1 * factor,
        )
    }
}

/// One scan for [`MapPyramid::integrate_scans`], as the arguments of
/// [`MapPyramid::integrate_scan`].
#[derive(Clone, Copy, Debug)]
pub struct ScanToIntegrate<'a> {
    /// The sensor's pose in the map.
    pub world_from_sensor: Pose2,
    /// Beam end points with a return (sensor frame).
    pub hits_in_sensor: &'a [Vec2],
    /// End points of beams without a return (sensor frame).
    pub clears_in_sensor: &'a [Vec2],
}

/// What [`MapPyramid::integrate_scans`] does to every level, in order.
enum Step {
    /// The extent grows from origin `from` to `origin` and `size` (coarsest cells).
    Grow {
        from: (i64, i64),
        origin: (i64, i64),
        size: (u32, u32),
    },
    /// The update counter wrapped.
    ResetStamps,
    /// A scan from `origin` to `ends` (world), the first `num_hits` of them hits.
    Trace {
        origin: Vec2,
        ends: Vec<Vec2>,
        num_hits: usize,
        stamps: UpdateStamps,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_are_aligned_and_grow_together() {
        let config = HectorConfig {
            initial_map_size_m: 4.0,
            ..HectorConfig::default()
        };
        let mut pyramid = MapPyramid::new(&config, Vec2::new(1.0, 2.0));
        assert_eq!(pyramid.num_levels(), 3);
        let g0 = *pyramid.level(0).geometry();
        let g2 = *pyramid.level(2).geometry();
        assert_eq!(g0.origin_m, g2.origin_m);
        assert_eq!(g0.width, 4 * g2.width);
        let pose = Pose2::new(1.0, 2.0, 0.0);
        assert!(pyramid.integrate_scan(&pose, &[Vec2::new(1.0, 0.0)], &[]));
        let hit = pose.transform_point(Vec2::new(1.0, 0.0));
        let before: Vec<_> = (0..3).map(|l| cell_log_odds(&pyramid, l, hit)).collect();
        assert!(
            before.iter().all(|&l| l > 0.0),
            "every level marks the hit: {before:?}"
        );
        // A far hit grows the map; old content stays where it was in the world.
        assert!(pyramid.integrate_scan(&pose, &[Vec2::new(-30.0, 25.0)], &[]));
        let (lo, hi) = pyramid.bounds_m();
        assert!(lo.x < -29.0 && hi.y > 27.0, "grew: {lo:?} {hi:?}");
        let after: Vec<_> = (0..3).map(|l| cell_log_odds(&pyramid, l, hit)).collect();
        assert_eq!(before, after, "content kept in place");
        let g0 = *pyramid.level(0).geometry();
        let g2 = *pyramid.level(2).geometry();
        assert_eq!(g0.origin_m, g2.origin_m);
        assert_eq!(g0.width, 4 * g2.width);
    }

    fn cell_log_odds(pyramid: &MapPyramid, level: usize, point: Vec2) -> Real {
        let grid = pyramid.level(level);
        let (x, y) = grid.geometry().cell_of(point).expect("inside");
        grid.log_odds_at(x as i64, y as i64)
    }

    #[test]
    fn growth_is_capped() {
        let config = HectorConfig {
            initial_map_size_m: 4.0,
            max_map_side_cells: 256,
            ..HectorConfig::default()
        };
        let mut pyramid = MapPyramid::new(&config, Vec2::ZERO);
        let pose = Pose2::new(0.0, 0.0, 0.0);
        pyramid.integrate_scan(&pose, &[Vec2::new(1e6, 0.0), Vec2::new(-1e6, -1e6)], &[]);
        let g0 = *pyramid.level(0).geometry();
        assert!(g0.width <= 256 && g0.height <= 256, "{g0:?}");
        assert!(!pyramid.integrate_scan(&Pose2::new(f32::NAN, 0.0, 0.0), &[Vec2::X], &[]));
        pyramid.integrate_scan(&Pose2::new(1e30, -1e30, 0.0), &[Vec2::X], &[]);
        let g0 = *pyramid.level(0).geometry();
        assert!(g0.width <= 256 && g0.height <= 256, "{g0:?}");
    }

    #[test]
    fn a_batch_of_scans_gives_the_cells_one_scan_at_a_time_gives() {
        let config = HectorConfig {
            initial_map_size_m: 4.0,
            ..HectorConfig::default()
        };
        // A walk away from the start (the map grows several times on the way), each scan a fan
        // of hits and of clears (beams without a return) around the pose.
        let scans: Vec<(Pose2, Vec<Vec2>, Vec<Vec2>)> = (0..60)
            .map(|i| {
                let t = i as Real;
                let pose = Pose2::new(0.7 * t, -0.4 * t + (0.3 * t).sin(), 0.05 * t);
                let fan = |r: Real, n: usize| -> Vec<Vec2> {
                    (0..n)
                        .map(|b| {
                            let a = -2.3 + 4.6 * b as Real / n as Real;
                            Vec2::new(a.cos(), a.sin()) * (r + (b % 7) as Real * 0.3)
                        })
                        .collect()
                };
                (pose, fan(3.0, 90), fan(8.0, 12))
            })
            .collect();
        let mut one_by_one = MapPyramid::new(&config, Vec2::ZERO);
        for (pose, hits, clears) in &scans {
            one_by_one.integrate_scan(pose, hits, clears);
        }
        let mut batch = MapPyramid::new(&config, Vec2::ZERO);
        batch.integrate_scans(scans.iter().map(|(pose, hits, clears)| ScanToIntegrate {
            world_from_sensor: *pose,
            hits_in_sensor: hits,
            clears_in_sensor: clears,
        }));
        let (lo, hi) = one_by_one.bounds_m();
        assert!(hi.x - lo.x > 40.0, "the walk grew the map: {lo:?} {hi:?}");
        for level in 0..one_by_one.num_levels() {
            let (a, b) = (one_by_one.level(level), batch.level(level));
            assert_eq!(a.geometry(), b.geometry(), "level {level}");
            assert_eq!(a.log_odds(), b.log_odds(), "level {level}");
            assert_eq!(a.centred_probabilities(), b.centred_probabilities());
        }
        // Later scans continue from the same stamps.
        assert_eq!(one_by_one.update_counter, batch.update_counter);
    }

    #[test]
    fn a_covering_map_has_the_extent_new_and_growing_give_and_reuses_a_map() {
        let config = HectorConfig::default();
        let centre = Vec2::new(3.0, -2.0);
        let (lo, hi) = (Vec2::new(-40.0, -7.0), Vec2::new(12.0, 55.0));
        let mut grown = MapPyramid::new(&config, centre);
        grown.grow_to_include(lo, hi);
        let mut used = MapPyramid::new(&config, Vec2::ZERO);
        used.integrate_scan(&Pose2::new(0.0, 0.0, 0.3), &[Vec2::new(4.0, 1.0)], &[]);
        for recycled in [None, Some(used)] {
            let covering = MapPyramid::covering(&config, centre, lo, hi, recycled);
            for level in 0..grown.num_levels() {
                let (a, b) = (grown.level(level), covering.level(level));
                assert_eq!(a.geometry(), b.geometry(), "level {level}");
                assert!(b.log_odds().iter().all(|&l| l == 0.0), "unknown everywhere");
                assert_eq!(a.log_odds().len(), b.log_odds().len());
            }
        }
    }
}
