//! The coverage-over-time plot (`coverage.png` of a run), drawn with the `image` crate and a
//! built-in pixel font: drawing lives with the tools, not in the algorithm crates.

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
