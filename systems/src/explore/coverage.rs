//! Exploration metrics against the ground truth: coverage, coverage of a union of maps, the
//! Explore-Bench overlap rate, time to 90% / 99% coverage (the plot of it is drawn by `rove_tools::plot`).
//!
//! Coverage is the observed-free area over the reachable free area: the ground truth is a grid
//! (0.05 m in the benchmarks) whose `Free` cells are the reachable free space (for example
//! from `rove_engine::world::reachable_free`); a robot's map, of any resolution and origin, is
//! sampled at the ground-truth cell centres, and a cell counts as covered where it says `Free`.

use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};

/// One coverage measurement of several maps.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CoverageSample {
    /// Coverage of each map, 0..1, in the order given.
    pub per_robot: Vec<f64>,
    /// Coverage of the union of the maps, 0..1.
    pub union: f64,
    /// Explore-Bench overlap rate: `(sum of per_robot - union) / union` (0 when union is 0).
    pub overlap_rate: f64,
}

/// The Explore-Bench overlap rate: `(sum of per-robot coverage - union coverage) / union`.
pub fn overlap_rate(per_robot: &[f64], union: f64) -> f64 {
    if union <= 0.0 {
        0.0
    } else {
        (per_robot.iter().sum::<f64>() - union) / union
    }
}

/// The reachable free space of the ground truth, ready to measure maps against.
#[derive(Clone, Debug)]
pub struct GroundTruthCoverage {
    geometry: GridGeometry,
    /// Reachable free cells as row runs `(y, x_start, x_end)` (half-open), row-major order.
    free_runs: Vec<(u32, u32, u32)>,
    free_count: usize,
    columns: Vec<i64>,
    rows: Vec<i64>,
    union_hits: Vec<bool>,
}

impl GroundTruthCoverage {
    /// From a ground-truth grid whose `Free` cells are the reachable free space.
    pub fn new(reachable_free: &OccupancyGrid) -> Self {
        let g = reachable_free.geometry;
        let mut free_runs = Vec::new();
        for (y, row) in reachable_free
            .cells
            .chunks_exact((g.width as usize).max(1))
            .enumerate()
        {
            let mut x = 0;
            while x < row.len() {
                if row[x] != Occupancy::Free {
                    x += 1;
                    continue;
                }
                let start = x;
                while x < row.len() && row[x] == Occupancy::Free {
                    x += 1;
                }
                free_runs.push((y as u32, start as u32, x as u32));
            }
        }
        let free_count = free_runs.iter().map(|r| (r.2 - r.1) as usize).sum();
        Self {
            geometry: g,
            free_runs,
            free_count,
            columns: Vec::new(),
            rows: Vec::new(),
            union_hits: Vec::new(),
        }
    }

    /// Number of reachable free cells.
    pub fn reachable_cells(&self) -> usize {
        self.free_count
    }

    /// Reachable free area, m^2.
    pub fn reachable_area_m2(&self) -> f64 {
        self.free_count as f64 * (self.geometry.cell_m as f64).powi(2)
    }

    /// The map cell column (row) of every ground-truth column (row) centre, -1 outside.
    fn build_lookup(&mut self, map: &GridGeometry) {
        let t = self.geometry;
        self.columns.clear();
        self.columns.extend((0..t.width).map(|x| {
            let c = ((t.origin_m.x + (x as f32 + 0.5) * t.cell_m - map.origin_m.x) / map.cell_m)
                .floor();
            if c >= 0.0 && c < map.width as f32 {
                c as i64
            } else {
                -1
            }
        }));
        self.rows.clear();
        self.rows.extend((0..t.height).map(|y| {
            let r = ((t.origin_m.y + (y as f32 + 0.5) * t.cell_m - map.origin_m.y) / map.cell_m)
                .floor();
            if r >= 0.0 && r < map.height as f32 {
                r as i64
            } else {
                -1
            }
        }));
    }

    /// Coverage of one map, 0..1 (0 when nothing is reachable).
    pub fn coverage(&mut self, map: &OccupancyGrid) -> f64 {
        self.measure(&[map]).per_robot[0]
    }

    /// Coverage of each map and of their union, and the overlap rate.
    pub fn measure(&mut self, maps: &[&OccupancyGrid]) -> CoverageSample {
        let mut sample = CoverageSample::default();
        self.measure_into(maps, &mut sample);
        sample
    }

    /// [`GroundTruthCoverage::measure`] into an existing sample (its buffer is reused).
    pub fn measure_into(&mut self, maps: &[&OccupancyGrid], sample: &mut CoverageSample) {
        let total = self.free_count;
        sample.per_robot.clear();
        self.union_hits.clear();
        self.union_hits.resize(total, false);
        for map in maps {
            self.build_lookup(&map.geometry);
            let mw = map.geometry.width as usize;
            let mut hits = 0usize;
            let mut k = 0usize;
            for &(y, x_start, x_end) in &self.free_runs {
                let len = (x_end - x_start) as usize;
                let my = self.rows[y as usize];
                if my < 0 {
                    k += len;
                    continue;
                }
                let map_row = &map.cells[my as usize * mw..(my as usize + 1) * mw];
                let columns = &self.columns[x_start as usize..x_end as usize];
                for (mx, union) in columns.iter().zip(&mut self.union_hits[k..k + len]) {
                    if *mx >= 0 && map_row[*mx as usize] == Occupancy::Free {
                        hits += 1;
                        *union = true;
                    }
                }
                k += len;
            }
            sample.per_robot.push(if total == 0 {
                0.0
            } else {
                hits as f64 / total as f64
            });
        }
        let union_hits = self.union_hits.iter().filter(|h| **h).count();
        sample.union = if total == 0 {
            0.0
        } else {
            union_hits as f64 / total as f64
        };
        sample.overlap_rate = overlap_rate(&sample.per_robot, sample.union);
    }
}

/// Coverage over time, with the times it first reached 90% and 99%.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CoverageTracker {
    samples: Vec<(f64, f64)>,
}

impl CoverageTracker {
    /// An empty tracker.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records the coverage (0..1) at simulation time `time_secs` (non-decreasing times).
    pub fn record(&mut self, time_secs: f64, coverage: f64) {
        self.samples.push((time_secs, coverage));
    }

    /// The samples: `(time_secs, coverage)`.
    pub fn samples(&self) -> &[(f64, f64)] {
        &self.samples
    }

    /// The latest coverage (0 before any sample).
    pub fn latest(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.1)
    }

    /// The first time the coverage reached `threshold`, seconds; `None` if it never did.
    pub fn time_to_reach(&self, threshold: f64) -> Option<f64> {
        self.samples.iter().find(|s| s.1 >= threshold).map(|s| s.0)
    }

    /// T_90: the first time coverage reached 0.90.
    pub fn t90_secs(&self) -> Option<f64> {
        self.time_to_reach(0.90)
    }

    /// T_99: the first time coverage reached 0.99.
    pub fn t99_secs(&self) -> Option<f64> {
        self.time_to_reach(0.99)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rove_engine::math::Vec2;

    fn truth() -> OccupancyGrid {
        // 2 x 1 m of reachable free space at 0.05 m: 40 x 20 cells.
        OccupancyGrid::filled(GridGeometry::new(Vec2::ZERO, 0.05, 40, 20), Occupancy::Free)
    }

    #[test]
    fn coverage_samples_maps_of_other_resolutions() {
        let mut gt = GroundTruthCoverage::new(&truth());
        assert_eq!(gt.reachable_cells(), 800);
        assert!(
            (gt.reachable_area_m2() - 2.0).abs() < 1e-5,
            "{}",
            gt.reachable_area_m2()
        );
        // A 0.1 m map shifted left by 1 m that has seen x in [0, 1): half the area.
        let mut left = OccupancyGrid::filled(
            GridGeometry::new(Vec2::new(-1.0, 0.0), 0.1, 30, 10),
            Occupancy::Unknown,
        );
        for y in 0..10 {
            for x in 10..20 {
                left.set(x, y, Occupancy::Free);
            }
        }
        assert!(
            (gt.coverage(&left) - 0.5).abs() < 1e-9,
            "{}",
            gt.coverage(&left)
        );
        // A 0.05 m map that has seen x in [0.5, 2): three quarters.
        let mut right = OccupancyGrid::filled(truth().geometry, Occupancy::Unknown);
        for y in 0..20 {
            for x in 10..40 {
                right.set(x, y, Occupancy::Free);
            }
        }
        let sample = gt.measure(&[&left, &right]);
        assert!((sample.per_robot[1] - 0.75).abs() < 1e-9);
        assert!(
            (sample.union - 1.0).abs() < 1e-9,
            "together they cover everything"
        );
        assert!(
            (sample.overlap_rate - 0.25).abs() < 1e-9,
            "the overlap [0.5, 1) is a quarter: {sample:?}"
        );
    }

    #[test]
    fn tracker_reports_t90_and_t99() {
        let mut tracker = CoverageTracker::new();
        for k in 0..=100 {
            let t = k as f64;
            tracker.record(t, (t / 95.0).min(0.985));
        }
        assert_eq!(
            tracker.t90_secs(),
            Some(86.0),
            "0.9 * 95 = 85.5 -> first sample at 86"
        );
        assert_eq!(tracker.t99_secs(), None, "never reaches 0.99");
        assert_eq!(tracker.latest(), 0.985);
    }
}
