//! Moving AI grid benchmark maps (`.map`) and scenarios (`.scen`).
//!
//! Format (Sturtevant, "Benchmarks for Grid-Based Pathfinding", 2012):
//! - `.map`: the header lines `type octile`, `height H`, `width W`, `map`, then `H` rows of `W`
//!   characters. `.`, `G` and `S` are passable; `@`, `O`, `T` and `W` are blocked. Any other
//!   character is an error.
//! - `.scen`: a `version 1` line, then one query per line with nine tab-separated fields
//!   `bucket map width height start_x start_y goal_x goal_y optimal_length`.
//!
//! Conventions that bite: `x` is the column and `y` the row **from the top** (row 0 is the top),
//! both in the file and in [`MovingAiMap`]. [`MovingAiMap::to_occupancy_grid`] flips the rows,
//! because an [`OccupancyGrid`]'s row 0 is the bottom.

use super::MAX_MAP_CELLS;
use crate::grid::{GridGeometry, Occupancy, OccupancyGrid};
use crate::math::{Real, Vec2};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// An error reading a Moving AI file: the file, the line (1-based) and what is wrong.
#[derive(Debug, Error)]
pub enum MovingAiError {
    /// The file could not be read.
    #[error("{}: cannot read the file: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file was read but its content is malformed.
    #[error("{}:{line}: {problem}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number of the offending line (one past the last line for a missing line).
        line: usize,
        /// What is wrong and how to fix it.
        problem: ParseProblem,
    },
}

impl MovingAiError {
    /// The parse problem, or `None` for an I/O error.
    pub fn problem(&self) -> Option<&ParseProblem> {
        match self {
            MovingAiError::Io { .. } => None,
            MovingAiError::Parse { problem, .. } => Some(problem),
        }
    }

    /// The 1-based line of a parse problem, or `None` for an I/O error.
    pub fn line(&self) -> Option<usize> {
        match self {
            MovingAiError::Io { .. } => None,
            MovingAiError::Parse { line, .. } => Some(*line),
        }
    }
}

/// What is wrong with one line of a Moving AI file.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ParseProblem {
    /// A header line is missing or different.
    #[error("expected the header line `{expected}`, found `{found}`")]
    BadHeader {
        /// The expected line (a number stands for any number).
        expected: &'static str,
        /// The line found (empty at end of file).
        found: String,
    },
    /// A header or scenario number does not parse.
    #[error("`{value}` is not a valid {what}; write a {what}")]
    BadNumber {
        /// What the field is, for example "map height (a positive integer)".
        what: &'static str,
        /// The text found.
        value: String,
    },
    /// The header's width x height is more than [`MAX_MAP_CELLS`] cells.
    #[error(
        "the map is {width} x {height} cells, more than the limit of {MAX_MAP_CELLS} cells; fix `height` and `width`"
    )]
    TooLarge {
        /// The header's width.
        width: u32,
        /// The header's height.
        height: u32,
    },
    /// A byte of the line is not UTF-8 text.
    #[error("byte at column {column} is not UTF-8 text; Moving AI files are plain ASCII")]
    NotUtf8 {
        /// 1-based byte column.
        column: usize,
    },
    /// A map row is shorter or longer than the width of the header.
    #[error("row has {found} cells, expected {expected} (width)")]
    RowWidth {
        /// Cells found on the row.
        found: usize,
        /// The header's width.
        expected: usize,
    },
    /// A map cell character that is neither passable nor blocked.
    #[error(
        "unknown cell character {found:?} at column {column}; use `.` `G` `S` (passable) or `@` `O` `T` `W` (blocked)"
    )]
    BadCell {
        /// The character found.
        found: char,
        /// 0-based column.
        column: usize,
    },
    /// The file ends before `height` rows were read.
    #[error("map ends after {found} rows, expected {expected} (height)")]
    MissingRows {
        /// Rows found.
        found: usize,
        /// The header's height.
        expected: usize,
    },
    /// Non-empty lines follow the last map row.
    #[error(
        "unexpected extra row after the {expected} rows of the map (height); remove it or fix `height`"
    )]
    ExtraRow {
        /// The header's height.
        expected: usize,
    },
    /// A scenario line does not have nine fields.
    #[error(
        "scenario line has {found} fields, expected 9 tab-separated fields: bucket map width height start_x start_y goal_x goal_y optimal_length"
    )]
    FieldCount {
        /// Fields found.
        found: usize,
    },
    /// A scenario start or goal lies outside the map size the line states.
    #[error("{which} ({x}, {y}) lies outside the {width} x {height} map")]
    OutOfMap {
        /// "start" or "goal".
        which: &'static str,
        /// Column.
        x: u32,
        /// Row from the top.
        y: u32,
        /// Map width of the line.
        width: u32,
        /// Map height of the line.
        height: u32,
    },
}

/// A Moving AI map: `width x height` cells, row-major with **row 0 at the top**.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MovingAiMap {
    /// Number of columns.
    pub width: u32,
    /// Number of rows.
    pub height: u32,
    /// Row-major passability, `index = y * width + x`, `y = 0` is the top row.
    pub passable: Vec<bool>,
}

impl MovingAiMap {
    /// Reads and parses a `.map` file.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, MovingAiError> {
        let path = path.as_ref();
        let text = read_text(path)?;
        Self::parse(&text, path)
    }

    /// Parses the text of a `.map` file; `path` only names the file in errors.
    pub fn parse(text: &str, path: impl AsRef<Path>) -> Result<Self, MovingAiError> {
        let path = path.as_ref();
        let fail = |line: usize, problem: ParseProblem| MovingAiError::Parse {
            path: path.to_path_buf(),
            line,
            problem,
        };
        let mut lines = text
            .lines()
            .map(|l| l.trim_end_matches('\r'))
            .enumerate()
            .map(|(i, l)| (i + 1, l));
        let mut next_line = |expected: &'static str| -> Result<(usize, &str), MovingAiError> {
            lines.next().ok_or_else(|| {
                fail(
                    text.lines().count() + 1,
                    ParseProblem::BadHeader {
                        expected,
                        found: String::new(),
                    },
                )
            })
        };

        let (n, line) = next_line("type octile")?;
        if line.split_whitespace().collect::<Vec<_>>() != ["type", "octile"] {
            return Err(fail(
                n,
                ParseProblem::BadHeader {
                    expected: "type octile",
                    found: line.to_owned(),
                },
            ));
        }
        let height = header_number(next_line("height H")?, "height", "height H", &fail)?;
        let width = header_number(next_line("width W")?, "width", "width W", &fail)?;
        let (n, line) = next_line("map")?;
        if line.trim() != "map" {
            return Err(fail(
                n,
                ParseProblem::BadHeader {
                    expected: "map",
                    found: line.to_owned(),
                },
            ));
        }

        if width as u64 * height as u64 > MAX_MAP_CELLS {
            return Err(fail(n - 1, ParseProblem::TooLarge { width, height }));
        }
        let (w, h) = (width as usize, height as usize);
        // A valid file holds at least one byte per cell: a short file claiming a large map
        // reserves no more than its own size.
        let mut passable = Vec::with_capacity((w * h).min(text.len()));
        let mut rows = 0usize;
        let mut last_line = n;
        for (n, line) in lines {
            last_line = n;
            if rows == h {
                if line.trim().is_empty() {
                    continue;
                }
                return Err(fail(n, ParseProblem::ExtraRow { expected: h }));
            }
            let found = line.chars().count();
            if found != w {
                return Err(fail(n, ParseProblem::RowWidth { found, expected: w }));
            }
            for (column, ch) in line.chars().enumerate() {
                passable.push(match ch {
                    '.' | 'G' | 'S' => true,
                    '@' | 'O' | 'T' | 'W' => false,
                    other => {
                        return Err(fail(
                            n,
                            ParseProblem::BadCell {
                                found: other,
                                column,
                            },
                        ));
                    }
                });
            }
            rows += 1;
        }
        if rows < h {
            return Err(fail(
                last_line + 1,
                ParseProblem::MissingRows {
                    found: rows,
                    expected: h,
                },
            ));
        }
        Ok(Self {
            width,
            height,
            passable,
        })
    }

    /// True when `(x, y)` (y from the top) is inside and passable.
    #[inline]
    pub fn is_passable(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && x < self.width as i64
            && y < self.height as i64
            && self.passable[y as usize * self.width as usize + x as usize]
    }

    /// The map as an occupancy grid with square cells of `cell_m` metres whose lower-left corner
    /// is `origin_m`. Rows are flipped: Moving AI `(x, y)` becomes grid cell `(x, height - 1 - y)`.
    /// Passable cells are `Free`, blocked cells `Occupied`.
    pub fn to_occupancy_grid(&self, cell_m: Real, origin_m: Vec2) -> OccupancyGrid {
        let geometry = GridGeometry::new(origin_m, cell_m, self.width, self.height);
        let (w, h) = (self.width as usize, self.height as usize);
        let mut cells = Vec::with_capacity(w * h);
        for grid_row in 0..h {
            let map_row = h - 1 - grid_row;
            cells.extend(
                self.passable[map_row * w..(map_row + 1) * w]
                    .iter()
                    .map(|&p| {
                        if p {
                            Occupancy::Free
                        } else {
                            Occupancy::Occupied
                        }
                    }),
            );
        }
        OccupancyGrid { geometry, cells }
    }

    /// The occupancy-grid cell of Moving AI cell `(x, y)` (y from the top): `(x, height - 1 - y)`.
    #[inline]
    pub fn grid_cell(&self, x: u32, y: u32) -> (u32, u32) {
        (x, self.height - 1 - y)
    }
}

/// One query of a `.scen` file. Coordinates are `(column, row from the top)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// The bucket (difficulty group) of the query.
    pub bucket: u32,
    /// The map file name the query is for.
    pub map_name: String,
    /// Map width stated on the line.
    pub map_width: u32,
    /// Map height stated on the line.
    pub map_height: u32,
    /// Start `(x, y)`, y from the top.
    pub start: (u32, u32),
    /// Goal `(x, y)`, y from the top.
    pub goal: (u32, u32),
    /// Optimal path length (8-connected, diagonal sqrt(2), no corner cutting), in cells.
    pub optimal_length: f64,
}

/// Reads and parses a `.scen` file.
pub fn read_scenarios(path: impl AsRef<Path>) -> Result<Vec<Scenario>, MovingAiError> {
    let path = path.as_ref();
    let text = read_text(path)?;
    parse_scenarios(&text, path)
}

/// Parses the text of a `.scen` file; `path` only names the file in errors.
pub fn parse_scenarios(text: &str, path: impl AsRef<Path>) -> Result<Vec<Scenario>, MovingAiError> {
    let path = path.as_ref();
    let fail = |line: usize, problem: ParseProblem| MovingAiError::Parse {
        path: path.to_path_buf(),
        line,
        problem,
    };
    let mut lines = text
        .lines()
        .map(|l| l.trim_end_matches('\r'))
        .enumerate()
        .map(|(i, l)| (i + 1, l));
    match lines.next() {
        Some((_, line)) if is_version_line(line) => {}
        Some((n, line)) => {
            return Err(fail(
                n,
                ParseProblem::BadHeader {
                    expected: "version 1",
                    found: line.to_owned(),
                },
            ));
        }
        None => {
            return Err(fail(
                1,
                ParseProblem::BadHeader {
                    expected: "version 1",
                    found: String::new(),
                },
            ));
        }
    }
    let mut scenarios = Vec::new();
    for (n, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        // Tabs separate the fields; splitting on any whitespace also accepts space-separated
        // files (map names contain no spaces).
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != 9 {
            return Err(fail(
                n,
                ParseProblem::FieldCount {
                    found: fields.len(),
                },
            ));
        }
        let int = |i: usize, what: &'static str| -> Result<u32, MovingAiError> {
            fields[i].parse::<u32>().map_err(|_| {
                fail(
                    n,
                    ParseProblem::BadNumber {
                        what,
                        value: fields[i].to_owned(),
                    },
                )
            })
        };
        let bucket = int(0, "bucket (a non-negative integer)")?;
        let map_width = int(2, "map width (a non-negative integer)")?;
        let map_height = int(3, "map height (a non-negative integer)")?;
        let start = (
            int(4, "start_x (a non-negative integer)")?,
            int(5, "start_y (a non-negative integer)")?,
        );
        let goal = (
            int(6, "goal_x (a non-negative integer)")?,
            int(7, "goal_y (a non-negative integer)")?,
        );
        let optimal_length = fields[8]
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v >= 0.0)
            .ok_or_else(|| {
                fail(
                    n,
                    ParseProblem::BadNumber {
                        what: "optimal_length (a non-negative number)",
                        value: fields[8].to_owned(),
                    },
                )
            })?;
        for (which, (x, y)) in [("start", start), ("goal", goal)] {
            if x >= map_width || y >= map_height {
                return Err(fail(
                    n,
                    ParseProblem::OutOfMap {
                        which,
                        x,
                        y,
                        width: map_width,
                        height: map_height,
                    },
                ));
            }
        }
        scenarios.push(Scenario {
            bucket,
            map_name: fields[1].to_owned(),
            map_width,
            map_height,
            start,
            goal,
            optimal_length,
        });
    }
    Ok(scenarios)
}

fn is_version_line(line: &str) -> bool {
    let mut words = line.split_whitespace();
    words.next() == Some("version")
        && words.next().and_then(|v| v.parse::<f64>().ok()).is_some()
        && words.next().is_none()
}

fn read_text(path: &Path) -> Result<String, MovingAiError> {
    let bytes = std::fs::read(path).map_err(|source| MovingAiError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    match super::utf8_text(&bytes) {
        Ok(text) => Ok(text.to_owned()),
        Err((line, column)) => Err(MovingAiError::Parse {
            path: path.to_path_buf(),
            line,
            problem: ParseProblem::NotUtf8 { column },
        }),
    }
}

fn header_number(
    (n, line): (usize, &str),
    key: &'static str,
    expected: &'static str,
    fail: &impl Fn(usize, ParseProblem) -> MovingAiError,
) -> Result<u32, MovingAiError> {
    let mut words = line.split_whitespace();
    if words.next() != Some(key) {
        return Err(fail(
            n,
            ParseProblem::BadHeader {
                expected,
                found: line.to_owned(),
            },
        ));
    }
    let value = words.next().unwrap_or("");
    let what = if key == "height" {
        "map height (a positive integer)"
    } else {
        "map width (a positive integer)"
    };
    match (value.parse::<u32>(), words.next()) {
        (Ok(v), None) if v > 0 => Ok(v),
        _ => Err(fail(
            n,
            ParseProblem::BadNumber {
                what,
                value: line[key.len()..].trim().to_owned(),
            },
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = "type octile\nheight 3\nwidth 4\nmap\n.@..\nG.TS\nOW..\n";

    fn map_problem(text: &str) -> (usize, ParseProblem) {
        let err = MovingAiMap::parse(text, "test.map").expect_err("malformed map must fail");
        let line = err.line().expect("a parse error has a line");
        (
            line,
            err.problem().expect("a parse error has a problem").clone(),
        )
    }

    fn scen_problem(text: &str) -> (usize, ParseProblem) {
        let err = parse_scenarios(text, "test.scen").expect_err("malformed scen must fail");
        (
            err.line().expect("line"),
            err.problem().expect("problem").clone(),
        )
    }

    #[test]
    fn parses_small_map() {
        let map = MovingAiMap::parse(SMALL, "small.map").expect("valid map");
        assert_eq!((map.width, map.height), (4, 3));
        let row0: Vec<bool> = map.passable[0..4].to_vec();
        assert_eq!(row0, [true, false, true, true]);
        assert!(map.is_passable(0, 1), "G is passable");
        assert!(map.is_passable(3, 1), "S is passable");
        assert!(!map.is_passable(2, 1), "T is blocked");
        assert!(
            !map.is_passable(0, 2) && !map.is_passable(1, 2),
            "O and W are blocked"
        );
        assert!(
            !map.is_passable(-1, 0) && !map.is_passable(4, 0),
            "outside is not passable"
        );
    }

    #[test]
    fn accepts_crlf_and_trailing_blank_lines() {
        let text = SMALL.replace('\n', "\r\n") + "\r\n\r\n";
        let map = MovingAiMap::parse(&text, "crlf.map").expect("CRLF map");
        assert_eq!(map.passable.len(), 12);
    }

    #[test]
    fn occupancy_grid_flips_rows() {
        let map = MovingAiMap::parse(SMALL, "small.map").expect("valid map");
        let grid = map.to_occupancy_grid(0.5, Vec2::new(1.0, 2.0));
        assert_eq!(grid.geometry.width, 4);
        assert_eq!(grid.geometry.cell_m, 0.5);
        // Moving AI top row (y=0) ".@.." is the grid's top row (y=2).
        assert_eq!(grid.get(1, 2), Occupancy::Occupied);
        assert_eq!(grid.get(0, 2), Occupancy::Free);
        // Moving AI bottom row "OW.." is the grid's row 0.
        assert_eq!(grid.get(0, 0), Occupancy::Occupied);
        assert_eq!(grid.get(2, 0), Occupancy::Free);
        assert_eq!(map.grid_cell(1, 0), (1, 2));
        for y in 0..3 {
            for x in 0..4 {
                let (gx, gy) = map.grid_cell(x, y);
                let free = grid.get(gx as i64, gy as i64) == Occupancy::Free;
                assert_eq!(free, map.is_passable(x as i64, y as i64), "cell ({x}, {y})");
            }
        }
    }

    #[test]
    fn rejects_short_row_with_line_and_width() {
        let (line, problem) = map_problem("type octile\nheight 2\nwidth 3\nmap\n...\n..\n");
        assert_eq!(line, 6);
        assert_eq!(
            problem,
            ParseProblem::RowWidth {
                found: 2,
                expected: 3
            }
        );
        let err = MovingAiMap::parse("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", "maze.map")
            .unwrap_err();
        assert_eq!(
            err.to_string(),
            "maze.map:6: row has 2 cells, expected 3 (width)"
        );
    }

    #[test]
    fn rejects_long_row() {
        let (line, problem) = map_problem("type octile\nheight 1\nwidth 3\nmap\n....\n");
        assert_eq!(
            (line, problem),
            (
                5,
                ParseProblem::RowWidth {
                    found: 4,
                    expected: 3
                }
            )
        );
    }

    #[test]
    fn rejects_unknown_cell_character() {
        let (line, problem) = map_problem("type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n");
        assert_eq!(
            (line, problem),
            (
                6,
                ParseProblem::BadCell {
                    found: 'x',
                    column: 1
                }
            )
        );
    }

    #[test]
    fn rejects_missing_and_extra_rows() {
        let (line, problem) = map_problem("type octile\nheight 3\nwidth 2\nmap\n..\n..\n");
        assert_eq!(
            (line, problem),
            (
                7,
                ParseProblem::MissingRows {
                    found: 2,
                    expected: 3
                }
            )
        );
        let (line, problem) = map_problem("type octile\nheight 1\nwidth 2\nmap\n..\n..\n");
        assert_eq!((line, problem), (6, ParseProblem::ExtraRow { expected: 1 }));
    }

    #[test]
    fn rejects_bad_headers() {
        let (line, problem) = map_problem("type tile\nheight 1\nwidth 1\nmap\n.\n");
        assert_eq!(line, 1);
        assert!(
            matches!(
                problem,
                ParseProblem::BadHeader {
                    expected: "type octile",
                    ..
                }
            ),
            "{problem:?}"
        );
        let (line, problem) = map_problem("type octile\nheight abc\nwidth 1\nmap\n.\n");
        assert_eq!(line, 2);
        assert!(
            matches!(problem, ParseProblem::BadNumber { .. }),
            "{problem:?}"
        );
        let (line, problem) = map_problem("type octile\nheight 0\nwidth 1\nmap\n");
        assert_eq!(line, 2);
        assert!(
            matches!(problem, ParseProblem::BadNumber { .. }),
            "{problem:?}"
        );
        let (line, problem) = map_problem("type octile\nheight 1\nlength 1\nmap\n.\n");
        assert_eq!(line, 3);
        assert!(
            matches!(
                problem,
                ParseProblem::BadHeader {
                    expected: "width W",
                    ..
                }
            ),
            "{problem:?}"
        );
        let (line, problem) = map_problem("type octile\nheight 1\nwidth 1\nmapp\n.\n");
        assert_eq!(line, 4);
        assert!(
            matches!(
                problem,
                ParseProblem::BadHeader {
                    expected: "map",
                    ..
                }
            ),
            "{problem:?}"
        );
        let (line, problem) = map_problem("type octile\nheight 1\n");
        assert_eq!(line, 3);
        assert!(
            matches!(
                problem,
                ParseProblem::BadHeader {
                    expected: "width W",
                    ..
                }
            ),
            "{problem:?}"
        );
    }

    #[test]
    fn missing_file_is_io_error_naming_the_path() {
        let err = MovingAiMap::read("/nonexistent/dir/none.map").unwrap_err();
        assert!(matches!(err, MovingAiError::Io { .. }));
        assert!(
            err.to_string().contains("/nonexistent/dir/none.map"),
            "{err}"
        );
    }

    const SCEN: &str = "version 1\n0\tsmall.map\t4\t3\t0\t0\t3\t2\t3.82842712\n\n1\tsmall.map\t4\t3\t3\t0\t2\t0\t1\n";

    #[test]
    fn parses_scenarios() {
        let scenarios = parse_scenarios(SCEN, "small.map.scen").expect("valid scen");
        assert_eq!(scenarios.len(), 2);
        let s = &scenarios[0];
        assert_eq!(
            (s.bucket, s.map_name.as_str(), s.map_width, s.map_height),
            (0, "small.map", 4, 3)
        );
        assert_eq!((s.start, s.goal), ((0, 0), (3, 2)));
        assert!((s.optimal_length - 3.82842712).abs() < 1e-12);
        assert_eq!(scenarios[1].optimal_length, 1.0);
    }

    #[test]
    fn rejects_bad_version_line() {
        let (line, problem) = scen_problem("versio 1\n");
        assert_eq!(line, 1);
        assert!(
            matches!(
                problem,
                ParseProblem::BadHeader {
                    expected: "version 1",
                    ..
                }
            ),
            "{problem:?}"
        );
        let (line, _) = scen_problem("");
        assert_eq!(line, 1);
    }

    #[test]
    fn rejects_wrong_field_count() {
        let (line, problem) = scen_problem("version 1\n0\tsmall.map\t4\t3\t0\t0\t3\t2\n");
        assert_eq!((line, problem), (2, ParseProblem::FieldCount { found: 8 }));
    }

    #[test]
    fn rejects_bad_numbers() {
        let (line, problem) = scen_problem("version 1\n0\tm\t4\t3\t0\t-1\t3\t2\t1.0\n");
        assert_eq!(line, 2);
        assert!(
            matches!(problem, ParseProblem::BadNumber { ref value, .. } if value == "-1"),
            "{problem:?}"
        );
        let (_, problem) = scen_problem("version 1\n0\tm\t4\t3\t0\t0\t3\t2\tlong\n");
        assert!(
            matches!(problem, ParseProblem::BadNumber { ref value, .. } if value == "long"),
            "{problem:?}"
        );
        let (_, problem) = scen_problem("version 1\n0\tm\t4\t3\t0\t0\t3\t2\tNaN\n");
        assert!(
            matches!(problem, ParseProblem::BadNumber { .. }),
            "{problem:?}"
        );
    }

    #[test]
    fn rejects_start_outside_map() {
        let text = "version 1\n0\tm\t4\t3\t0\t0\t3\t2\t1\n0\tm\t4\t3\t4\t0\t3\t2\t1\n";
        let (line, problem) = scen_problem(text);
        assert_eq!(line, 3);
        assert_eq!(
            problem,
            ParseProblem::OutOfMap {
                which: "start",
                x: 4,
                y: 0,
                width: 4,
                height: 3
            }
        );
    }
}
