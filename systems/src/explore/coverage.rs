//! Exploration metrics against the ground truth: coverage, coverage of a union of maps, the
//! Explore-Bench overlap rate, time to 90% / 99% coverage, and a coverage-over-time PNG.
//!
//! Coverage is the observed-free area over the reachable free area: the ground truth is a grid
//! (0.05 m in the benchmarks) whose `Free` cells are the reachable free space (for example
//! from `rove_engine::world::reachable_free`); a robot's map, of any resolution and origin, is
//! sampled at the ground-truth cell centres, and a cell counts as covered where it says `Free`.

use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
use std::path::Path;

/// Why a coverage plot could not be written.
#[derive(Debug, thiserror::Error)]
pub enum CoverageError {
    /// The PNG encoder or the file failed.
    #[error("{path}: cannot write the coverage plot: {source}")]
    Image {
        /// The PNG file.
        path: std::path::PathBuf,
        /// The cause.
        source: image::ImageError,
    },
}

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

    /// Writes the coverage-over-time plot (see [`write_coverage_png`]).
    pub fn write_png(
        &self,
        path: &Path,
        options: &CoveragePlotOptions,
    ) -> Result<(), CoverageError> {
        write_coverage_png(path, &self.samples, options)
    }
}

/// How the coverage plot looks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoveragePlotOptions {
    /// Image width, pixels. Default 800.
    pub width_px: u32,
    /// Image height, pixels. Default 480.
    pub height_px: u32,
    /// Right end of the time axis, seconds; `None` uses the last sample. Default `None`.
    pub duration_secs: Option<f64>,
}

impl Default for CoveragePlotOptions {
    fn default() -> Self {
        Self {
            width_px: 800,
            height_px: 480,
            duration_secs: None,
        }
    }
}

const BACKGROUND: [u8; 3] = [255, 255, 255];
const GRID: [u8; 3] = [225, 225, 225];
const AXIS: [u8; 3] = [40, 40, 40];
const CURVE: [u8; 3] = [31, 119, 180];
const LINE_90: [u8; 3] = [255, 127, 14];
const LINE_99: [u8; 3] = [214, 39, 40];

/// 3x5 digit glyphs (and '.'), rows top to bottom, 3 bits each (most significant = left).
const GLYPHS: [(char, [u8; 5]); 11] = [
    ('0', [7, 5, 5, 5, 7]),
    ('1', [2, 6, 2, 2, 7]),
    ('2', [7, 1, 7, 4, 7]),
    ('3', [7, 1, 7, 1, 7]),
    ('4', [5, 5, 7, 1, 1]),
    ('5', [7, 4, 7, 1, 7]),
    ('6', [7, 4, 7, 5, 7]),
    ('7', [7, 1, 1, 1, 1]),
    ('8', [7, 5, 7, 5, 7]),
    ('9', [7, 5, 7, 1, 7]),
    ('.', [0, 0, 0, 0, 2]),
];

/// Writes a coverage-over-time plot as PNG: time (s) on x, coverage 0..100% on y, grid lines,
/// the 90% (orange) and 99% (red) levels, the curve in blue, and numeric tick labels drawn
/// with a built-in pixel font (so no system fonts are needed). `samples` are
/// `(time_secs, coverage 0..1)`.
///
/// Drawn with the `image` crate directly rather than plotters: a line plot is a hundred lines,
/// and plotters' text needs font libraries that the build machines lack.
pub fn write_coverage_png(
    path: &Path,
    samples: &[(f64, f64)],
    options: &CoveragePlotOptions,
) -> Result<(), CoverageError> {
    let img = render_coverage_plot(samples, options);
    img.save_with_format(path, image::ImageFormat::Png)
        .map_err(|source| CoverageError::Image {
            path: path.to_path_buf(),
            source,
        })
}

/// The plot of [`write_coverage_png`] as an image.
pub fn render_coverage_plot(
    samples: &[(f64, f64)],
    options: &CoveragePlotOptions,
) -> image::RgbImage {
    let (w, h) = (options.width_px.max(120), options.height_px.max(100));
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb(BACKGROUND));
    let (left, right, top, bottom) = (48i64, 16i64, 12i64, 30i64);
    let (x0, x1, y0, y1) = (left, w as i64 - right, h as i64 - bottom, top);
    let t_end = options
        .duration_secs
        .or_else(|| samples.last().map(|s| s.0))
        .filter(|t| *t > 0.0 && t.is_finite())
        .unwrap_or(1.0);
    let px = |t: f64| x0 as f64 + (t / t_end).clamp(0.0, 1.0) * (x1 - x0) as f64;
    let py = |c: f64| y0 as f64 - c.clamp(0.0, 1.0) * (y0 - y1) as f64;

    // Grid and tick labels: every 10% on y, a 1-2-5 step on x.
    for k in 0..=10 {
        let y = py(k as f64 / 10.0).round() as i64;
        hline(&mut img, x0, x1, y, GRID, 1);
        if k % 2 == 0 {
            let label = format!("{}", k * 10);
            draw_text(
                &mut img,
                x0 - 6 - text_width(&label, 2),
                y - 5,
                &label,
                AXIS,
                2,
            );
        }
    }
    let step = nice_step(t_end / 8.0);
    let mut t = 0.0;
    while t <= t_end + 1e-9 {
        let x = px(t).round() as i64;
        vline(&mut img, x, y1, y0, GRID);
        let label = if step < 1.0 {
            format!("{t:.1}")
        } else {
            format!("{}", t.round() as i64)
        };
        draw_text(
            &mut img,
            x - text_width(&label, 2) / 2,
            y0 + 8,
            &label,
            AXIS,
            2,
        );
        t += step;
    }
    // Levels, axes, curve.
    dashed_hline(&mut img, x0, x1, py(0.90).round() as i64, LINE_90);
    dashed_hline(&mut img, x0, x1, py(0.99).round() as i64, LINE_99);
    hline(&mut img, x0, x1, y0, AXIS, 1);
    vline(&mut img, x0, y1, y0, AXIS);
    for pair in samples.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        draw_line(&mut img, (px(a.0), py(a.1)), (px(b.0), py(b.1)), CURVE);
    }
    if let [only] = samples {
        draw_line(
            &mut img,
            (px(only.0), py(only.1)),
            (px(only.0), py(only.1)),
            CURVE,
        );
    }
    img
}

/// The smallest of 1, 2, 5 times a power of ten that is at least `raw`.
fn nice_step(raw: f64) -> f64 {
    if raw <= 0.0 || !raw.is_finite() {
        return 1.0;
    }
    let base = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * base)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * base)
}

fn put(img: &mut image::RgbImage, x: i64, y: i64, color: [u8; 3]) {
    if x >= 0 && y >= 0 && x < img.width() as i64 && y < img.height() as i64 {
        img.put_pixel(x as u32, y as u32, image::Rgb(color));
    }
}

fn hline(img: &mut image::RgbImage, x0: i64, x1: i64, y: i64, color: [u8; 3], thickness: i64) {
    for x in x0..=x1 {
        for dy in 0..thickness {
            put(img, x, y + dy, color);
        }
    }
}

fn dashed_hline(img: &mut image::RgbImage, x0: i64, x1: i64, y: i64, color: [u8; 3]) {
    for x in x0..=x1 {
        if (x - x0) % 10 < 6 {
            put(img, x, y, color);
            put(img, x, y + 1, color);
        }
    }
}

fn vline(img: &mut image::RgbImage, x: i64, y_top: i64, y_bottom: i64, color: [u8; 3]) {
    for y in y_top..=y_bottom {
        put(img, x, y, color);
    }
}

/// A 2-pixel-thick line between two points (pixel coordinates).
fn draw_line(img: &mut image::RgbImage, a: (f64, f64), b: (f64, f64), color: [u8; 3]) {
    let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as i64).max(1);
    for k in 0..=steps {
        let t = k as f64 / steps as f64;
        let (x, y) = (
            (a.0 + (b.0 - a.0) * t).round() as i64,
            (a.1 + (b.1 - a.1) * t).round() as i64,
        );
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            put(img, x + dx - 1, y + dy - 1, color);
        }
    }
}

fn text_width(text: &str, scale: i64) -> i64 {
    text.chars().count() as i64 * 4 * scale - scale
}

/// Draws digits and '.' with the 3x5 pixel font, top-left at `(x, y)`.
fn draw_text(img: &mut image::RgbImage, x: i64, y: i64, text: &str, color: [u8; 3], scale: i64) {
    for (k, ch) in text.chars().enumerate() {
        let Some((_, rows)) = GLYPHS.iter().find(|g| g.0 == ch) else {
            continue;
        };
        let gx = x + k as i64 * 4 * scale;
        for (r, bits) in rows.iter().enumerate() {
            for c in 0..3 {
                if bits & (4 >> c) != 0 {
                    for sy in 0..scale {
                        for sx in 0..scale {
                            put(img, gx + c * scale + sx, y + r as i64 * scale + sy, color);
                        }
                    }
                }
            }
        }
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

    #[test]
    fn plot_draws_the_curve_and_levels() {
        let samples: Vec<(f64, f64)> = (0..=60)
            .map(|k| (k as f64 * 5.0, 1.0 - (-(k as f64) / 15.0).exp()))
            .collect();
        let img = render_coverage_plot(&samples, &CoveragePlotOptions::default());
        assert_eq!(img.dimensions(), (800, 480));
        let count = |color: [u8; 3]| img.pixels().filter(|p| p.0 == color).count();
        assert!(
            count(CURVE) > 700,
            "the curve spans the plot: {}",
            count(CURVE)
        );
        assert!(
            count(LINE_90) > 300 && count(LINE_99) > 300,
            "both levels drawn"
        );
        assert!(count(AXIS) > 1000, "axes and labels drawn");
        let dir = std::env::temp_dir().join(format!("rove-coverage-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir is writable");
        let path = dir.join("coverage.png");
        write_coverage_png(&path, &samples, &CoveragePlotOptions::default()).expect("writes a PNG");
        let back = image::open(&path).expect("reads the PNG back").to_rgb8();
        assert_eq!(back, img, "the PNG holds the rendered plot");
        std::fs::remove_dir_all(&dir).ok();
    }
}
