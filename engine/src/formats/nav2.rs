//! Nav2 map_server maps: a PGM image plus a YAML description.
//!
//! Reading follows map_server's trinary mode: `occ = negate ? shade : 1 - shade` with
//! `shade = pixel / 255`; occupied if `occ > occupied_thresh`, free if `occ < free_thresh`,
//! unknown otherwise. Image row 0 is the top, grid row 0 the bottom, so rows are flipped.
//! Writing produces a binary PGM (254 free, 0 occupied, 205 unknown) and a YAML that
//! map_server reads, each written to a temporary file and renamed into place. The YAML says
//! `free_thresh: 0.196` (ROS map_saver's value, also the Explore-Bench maps'): with 0.25 the
//! shade 205 (occ 0.196) would read back as free, not unknown.

use crate::grid::{GridGeometry, Occupancy, OccupancyGrid};
use crate::math::Vec2;
use std::path::{Path, PathBuf};

/// Why a Nav2 map could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum Nav2Error {
    /// The YAML or image file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A line of the YAML is not understood.
    #[error("{path}:{line}: {message}")]
    Yaml {
        /// The YAML file.
        path: PathBuf,
        /// 1-based line number (one past the last line when the problem is a missing key).
        line: usize,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// The image could not be decoded.
    #[error("{path}: cannot decode the map image: {message}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
}

/// The fields of a map_server YAML.
#[derive(Clone, Debug, PartialEq)]
pub struct Nav2MapInfo {
    /// The image path, as written in the YAML (relative to the YAML's folder unless absolute).
    pub image: String,
    /// Cell size, metres.
    pub resolution_m: f32,
    /// World pose of the lower-left pixel: `[x, y, yaw]`.
    pub origin: [f32; 3],
    /// Whether white means occupied.
    pub negate: bool,
    /// Occupancy probability above which a cell is occupied.
    pub occupied_thresh: f32,
    /// Occupancy probability below which a cell is free.
    pub free_thresh: f32,
    /// `trinary` (default), `scale` or `raw`; only the trinary interpretation is used for reading.
    pub mode: String,
}

fn yaml_err(path: &Path, line: usize, message: impl Into<String>) -> Nav2Error {
    Nav2Error::Yaml {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

/// Parses a map_server YAML text (the small subset of YAML that map files use).
pub fn parse_yaml(path: &Path, text: &str) -> Result<Nav2MapInfo, Nav2Error> {
    let mut image = None;
    let mut resolution = None;
    let mut origin = None;
    let mut negate = false;
    let mut occupied_thresh = 0.65;
    let mut free_thresh = 0.25;
    let mut mode = "trinary".to_string();
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let Some((key, value)) = line.split_once(':') else {
            return Err(yaml_err(
                path,
                line_no,
                format!("expected `key: value`, found `{line}`"),
            ));
        };
        let value = value.trim().trim_matches('"').trim_matches('\'');
        let number = |v: &str| -> Result<f32, Nav2Error> {
            v.trim().parse::<f32>().map_err(|_| {
                yaml_err(
                    path,
                    line_no,
                    format!("`{}` needs a number, found `{v}`", key.trim()),
                )
            })
        };
        match key.trim() {
            "image" => image = Some(value.to_string()),
            "resolution" => {
                let r = number(value)?;
                if !(r > 0.0 && r.is_finite()) {
                    return Err(yaml_err(
                        path,
                        line_no,
                        format!("resolution must be positive, found {r}"),
                    ));
                }
                resolution = Some(r);
            }
            "origin" => {
                let inner = value.trim_start_matches('[').trim_end_matches(']');
                let parts: Vec<&str> = inner
                    .split(',')
                    .map(str::trim)
                    .filter(|s| !s.is_empty())
                    .collect();
                if parts.len() != 3 {
                    return Err(yaml_err(path, line_no, "origin must be `[x, y, yaw]`"));
                }
                let xyz = [number(parts[0])?, number(parts[1])?, number(parts[2])?];
                if xyz.iter().any(|v| !v.is_finite()) {
                    return Err(yaml_err(
                        path,
                        line_no,
                        format!("origin must be finite numbers, found {xyz:?}"),
                    ));
                }
                origin = Some(xyz);
            }
            "negate" => {
                negate = match value {
                    "0" | "false" | "False" => false,
                    "1" | "true" | "True" => true,
                    other => {
                        return Err(yaml_err(
                            path,
                            line_no,
                            format!("negate must be 0 or 1, found `{other}`"),
                        ));
                    }
                }
            }
            "occupied_thresh" | "free_thresh" => {
                let t = number(value)?;
                if !(0.0..=1.0).contains(&t) {
                    return Err(yaml_err(
                        path,
                        line_no,
                        format!("`{}` is a probability in [0, 1], found {t}", key.trim()),
                    ));
                }
                if key.trim() == "free_thresh" {
                    free_thresh = t;
                } else {
                    occupied_thresh = t;
                }
            }
            "mode" => mode = value.to_string(),
            _ => {} // map_server ignores keys it does not know; so do we.
        }
    }
    let end = text.lines().count() + 1;
    let image = image.ok_or_else(|| yaml_err(path, end, "missing `image:` (the PGM file name)"))?;
    let resolution_m =
        resolution.ok_or_else(|| yaml_err(path, end, "missing `resolution:` (metres per cell)"))?;
    let origin = origin.ok_or_else(|| yaml_err(path, end, "missing `origin: [x, y, yaw]`"))?;
    Ok(Nav2MapInfo {
        image,
        resolution_m,
        origin,
        negate,
        occupied_thresh,
        free_thresh,
        mode,
    })
}

/// Reads a Nav2 map (YAML path) into a trinary grid.
pub fn read_map(yaml_path: &Path) -> Result<OccupancyGrid, Nav2Error> {
    let text = std::fs::read_to_string(yaml_path).map_err(|source| Nav2Error::Io {
        path: yaml_path.to_path_buf(),
        source,
    })?;
    let info = parse_yaml(yaml_path, &text)?;
    let image_path = {
        let p = PathBuf::from(&info.image);
        if p.is_absolute() {
            p
        } else {
            yaml_path.parent().unwrap_or(Path::new(".")).join(p)
        }
    };
    let bytes = std::fs::read(&image_path).map_err(|source| Nav2Error::Io {
        path: image_path.clone(),
        source,
    })?;
    let img = super::decode_image(&bytes)
        .map_err(|message| Nav2Error::Image {
            path: image_path.clone(),
            message,
        })?
        .to_luma8();
    let (width, height) = img.dimensions();
    let geometry = GridGeometry::new(
        Vec2::new(info.origin[0], info.origin[1]),
        info.resolution_m,
        width,
        height,
    );
    let mut grid = OccupancyGrid::filled(geometry, Occupancy::Unknown);
    for (px, py, pixel) in img.enumerate_pixels() {
        let shade = pixel.0[0] as f32 / 255.0;
        let occ = if info.negate { shade } else { 1.0 - shade };
        let cell = if occ > info.occupied_thresh {
            Occupancy::Occupied
        } else if occ < info.free_thresh {
            Occupancy::Free
        } else {
            Occupancy::Unknown
        };
        grid.set(px as i64, (height - 1 - py) as i64, cell);
    }
    Ok(grid)
}

/// Writes `contents` to `path` through a temporary file in the same folder, synced, then a
/// rename, so a reader never sees a half-written file and an existing file is replaced only when
/// the new one is complete. The temporary file is removed when anything fails; the folder must
/// exist.
pub fn write_atomically(path: &Path, contents: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let file_name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    let tmp = dir.join(format!(".{file_name}.tmp{}", std::process::id()));
    let result = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(contents)?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// The PGM shade map_server reads back as each state (trinary, negate 0).
pub fn shade_of(cell: Occupancy) -> u8 {
    match cell {
        Occupancy::Free => 254,
        Occupancy::Occupied => 0,
        Occupancy::Unknown => 205,
    }
}

/// The map_server files of a trinary grid: a binary PGM (254 free, 0 occupied, 205 unknown;
/// image row 0 is the top, so grid rows are flipped) and its YAML, which names `image_name`.
pub fn map_bytes(grid: &OccupancyGrid, image_name: &str) -> (Vec<u8>, String) {
    let g = grid.geometry;
    let mut pgm = format!(
        "P5\n# rove map, {} m/cell\n{} {}\n255\n",
        g.cell_m, g.width, g.height
    )
    .into_bytes();
    pgm.reserve(g.len());
    for row in (0..g.height).rev() {
        for col in 0..g.width {
            pgm.push(shade_of(grid.cells[g.index(col, row)]));
        }
    }
    let yaml = format!(
        "image: {image_name}\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        g.cell_m, g.origin_m.x, g.origin_m.y
    );
    (pgm, yaml)
}

/// Writes `grid` as `<stem>.pgm` + `<stem>.yaml` in `dir` (each atomically); returns the YAML path.
pub fn write_map(grid: &OccupancyGrid, dir: &Path, stem: &str) -> Result<PathBuf, Nav2Error> {
    let image_name = format!("{stem}.pgm");
    let (pgm, yaml) = map_bytes(grid, &image_name);
    let pgm_path = dir.join(&image_name);
    write_atomically(&pgm_path, &pgm).map_err(|source| Nav2Error::Io {
        path: pgm_path.clone(),
        source,
    })?;
    let yaml_path = dir.join(format!("{stem}.yaml"));
    write_atomically(&yaml_path, yaml.as_bytes()).map_err(|source| Nav2Error::Io {
        path: yaml_path.clone(),
        source,
    })?;
    Ok(yaml_path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_then_read_gives_the_same_grid() {
        let geometry = GridGeometry::new(Vec2::new(-1.5, 2.0), 0.1, 7, 5);
        let mut grid = OccupancyGrid::filled(geometry, Occupancy::Free);
        grid.set(0, 0, Occupancy::Occupied);
        grid.set(6, 4, Occupancy::Unknown);
        grid.set(3, 1, Occupancy::Occupied);
        let dir = tempfile::tempdir().expect("a temp dir");
        let yaml = write_map(&grid, dir.path(), "m").expect("write");
        let back = read_map(&yaml).expect("read");
        assert_eq!(back.geometry.width, 7);
        assert_eq!(
            back.cells, grid.cells,
            "cells survive the round trip (rows flipped twice)"
        );
        assert!((back.geometry.origin_m - grid.geometry.origin_m).length() < 1e-6);
    }

    #[test]
    fn bad_yaml_names_the_line() {
        let err = parse_yaml(Path::new("m.yaml"), "image: m.pgm\nresolution: abc\n").unwrap_err();
        assert!(err.to_string().starts_with("m.yaml:2:"), "{err}");
        let err = parse_yaml(Path::new("m.yaml"), "image: m.pgm\nresolution: 0.1\n").unwrap_err();
        assert!(err.to_string().contains("origin"), "{err}");
    }

    #[test]
    fn missing_image_is_an_io_error_naming_it() {
        let dir = tempfile::tempdir().expect("a temp dir");
        let yaml = dir.path().join("m.yaml");
        std::fs::write(
            &yaml,
            "image: nope.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n",
        )
        .expect("write");
        let err = read_map(&yaml).unwrap_err();
        assert!(err.to_string().contains("nope.pgm"), "{err}");
    }
}
