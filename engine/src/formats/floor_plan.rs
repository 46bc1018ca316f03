//! Floor plans: an ordinary image (PNG, or any format the `image` crate was built with) where
//! dark pixels are walls and light pixels are free floor.
//!
//! A pixel is solid when its grey level (Rec. 709 luma, 0-255) is below the threshold (default
//! [`DEFAULT_DARK_BELOW`] = 128, the middle of the range) and it is not transparent; pixels with
//! alpha below 128 are background and read as free. Image row 0 is the top, grid row 0 the
//! bottom, so rows are flipped, as for Nav2 maps; the origin is the world position of the
//! image's lower-left corner.

use crate::grid::{GridGeometry, Occupancy, OccupancyGrid};
use crate::math::{Real, Vec2};
use std::path::{Path, PathBuf};

/// Grey level (0-255) below which a floor-plan pixel is a wall, unless the scene says otherwise.
pub const DEFAULT_DARK_BELOW: u8 = 128;

/// Why a floor plan could not be read.
#[derive(Debug, thiserror::Error)]
pub enum FloorPlanError {
    /// The image file could not be read.
    #[error("{path}: cannot read the floor plan: {source}")]
    Io {
        /// The image file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not an image the decoder understands.
    #[error("{path}: cannot decode the floor plan image: {message}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
    /// The origin is not a finite point.
    #[error("{path}: origin must be finite, found ({}, {})", origin_m.x, origin_m.y)]
    Origin {
        /// The image file.
        path: PathBuf,
        /// The value given.
        origin_m: Vec2,
    },
    /// The cell size is not a positive number.
    #[error("{path}: resolution_m must be positive, found {resolution_m}")]
    Resolution {
        /// The image file.
        path: PathBuf,
        /// The value given.
        resolution_m: Real,
    },
}

/// How to turn a floor-plan image into a grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloorPlanOptions {
    /// Side of one pixel in the world, metres (no default: a scene must say it).
    pub resolution_m: Real,
    /// World position of the image's lower-left corner, metres. Default (0, 0).
    pub origin_m: Vec2,
    /// Grey level below which a pixel is solid. Default [`DEFAULT_DARK_BELOW`].
    pub dark_below: u8,
}

/// Turns decoded image pixels into a grid: solid (`Occupied`) where dark and opaque, `Free`
/// elsewhere. `rgba` is row-major from the top row, 4 bytes per pixel.
pub fn grid_from_rgba(rgba: &image::RgbaImage, options: &FloorPlanOptions) -> OccupancyGrid {
    let (width, height) = rgba.dimensions();
    let geometry = GridGeometry::new(options.origin_m, options.resolution_m, width, height);
    let mut grid = OccupancyGrid::filled(geometry, Occupancy::Free);
    for (px, py, pixel) in rgba.enumerate_pixels() {
        let [r, g, b, a] = pixel.0;
        let luma = (2126 * r as u32 + 7152 * g as u32 + 722 * b as u32) / 10_000;
        if a >= 128 && luma < options.dark_below as u32 {
            grid.set(px as i64, (height - 1 - py) as i64, Occupancy::Occupied);
        }
    }
    grid
}

/// Reads a floor-plan image into a grid (see the module docs for the rule).
pub fn read_floor_plan(
    path: &Path,
    options: &FloorPlanOptions,
) -> Result<OccupancyGrid, FloorPlanError> {
    if !(options.resolution_m > 0.0 && options.resolution_m.is_finite()) {
        return Err(FloorPlanError::Resolution {
            path: path.to_path_buf(),
            resolution_m: options.resolution_m,
        });
    }
    if !options.origin_m.is_finite() {
        return Err(FloorPlanError::Origin {
            path: path.to_path_buf(),
            origin_m: options.origin_m,
        });
    }
    let bytes = std::fs::read(path).map_err(|source| FloorPlanError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let rgba = super::decode_image(&bytes)
        .map_err(|message| FloorPlanError::Image {
            path: path.to_path_buf(),
            message,
        })?
        .to_rgba8();
    Ok(grid_from_rgba(&rgba, options))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options() -> FloorPlanOptions {
        FloorPlanOptions {
            resolution_m: 0.5,
            origin_m: Vec2::new(-1.0, 2.0),
            dark_below: DEFAULT_DARK_BELOW,
        }
    }

    #[test]
    fn dark_opaque_pixels_are_solid_and_rows_flip() {
        // 3 x 2 image: top row black, white, transparent black; bottom row grey 127, 128, white.
        let mut img = image::RgbaImage::new(3, 2);
        img.put_pixel(0, 0, image::Rgba([0, 0, 0, 255]));
        img.put_pixel(1, 0, image::Rgba([255, 255, 255, 255]));
        img.put_pixel(2, 0, image::Rgba([0, 0, 0, 0]));
        img.put_pixel(0, 1, image::Rgba([127, 127, 127, 255]));
        img.put_pixel(1, 1, image::Rgba([128, 128, 128, 255]));
        img.put_pixel(2, 1, image::Rgba([255, 255, 255, 255]));
        let grid = grid_from_rgba(&img, &options());
        // Grid row 1 is the image's top row.
        assert_eq!(grid.get(0, 1), Occupancy::Occupied, "black is a wall");
        assert_eq!(grid.get(1, 1), Occupancy::Free, "white is floor");
        assert_eq!(grid.get(2, 1), Occupancy::Free, "transparent is floor");
        assert_eq!(grid.get(0, 0), Occupancy::Occupied, "127 is below 128");
        assert_eq!(grid.get(1, 0), Occupancy::Free, "128 is not below 128");
        assert_eq!(grid.get(2, 0), Occupancy::Free);
        assert_eq!(grid.geometry.origin_m, Vec2::new(-1.0, 2.0));
        assert_eq!(grid.geometry.cell_m, 0.5);
    }

    #[test]
    fn bad_input_names_the_file() {
        let dir = tempfile::tempdir().expect("a temp dir");
        let missing = dir.path().join("nope.png");
        let err = read_floor_plan(&missing, &options()).unwrap_err();
        assert!(err.to_string().contains("nope.png"), "{err}");
        let junk = dir.path().join("junk.png");
        std::fs::write(&junk, b"not a png").expect("write");
        let err = read_floor_plan(&junk, &options()).unwrap_err();
        assert!(
            matches!(err, FloorPlanError::Image { .. }) && err.to_string().contains("junk.png"),
            "{err}"
        );
        let zero = FloorPlanOptions {
            resolution_m: 0.0,
            ..options()
        };
        let err = read_floor_plan(&junk, &zero).unwrap_err();
        assert!(err.to_string().contains("resolution_m"), "{err}");
    }
}
