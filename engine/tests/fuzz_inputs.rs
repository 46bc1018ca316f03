//! Fuzzing every reader of outside input in the engine: Moving AI `.map` and `.scen`, Nav2 YAML +
//! PGM, floor-plan PNG, CARMEN logs and scene RON (parse, validate and build the world), each with
//! generated documents and with mutations of real ones. Properties: no panic, no hang (each input
//! under `MAX_SECS_PER_INPUT`), no allocation above `MAX_ALLOCATION_BYTES`, and every error names
//! the file, and the line for the line-based formats.
//!
//! `cargo test --release -p rove_engine --test fuzz_inputs -- --nocapture` prints how many inputs
//! each property saw; `PROPTEST_CASES=100000` runs longer (see the README's "Fuzzing").

mod fuzz_common;

use fuzz_common::*;
use proptest::prelude::*;
use proptest::sample::Index;
use rove_engine::formats::carmen::{CarmenOptions, CarmenReader};
use rove_engine::formats::floor_plan::{FloorPlanOptions, read_floor_plan};
use rove_engine::formats::movingai::{MovingAiMap, read_scenarios};
use rove_engine::formats::nav2::{self, Nav2Error};
use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
use rove_engine::math::Vec2;
use rove_engine::scene::{LoadedScene, SceneError};
use std::path::{Path, PathBuf};

/// Default inputs per property (the suite of 12 properties stays well under a minute in release).
const CASES: u32 = 400;

fn write(path: &Path, bytes: &[u8]) {
    std::fs::write(path, bytes).expect("the temp dir is writable");
}

fn small_number() -> impl Strategy<Value = String> {
    prop_oneof![4 => (0u32..14).prop_map(|v| v.to_string()), 1 => awkward_number()]
}

fn coordinate() -> impl Strategy<Value = String> {
    number(-20.0, 20.0)
}

/// A number in `lo..hi`, awkward one time in forty (a scene has dozens of numbers).
fn number(lo: f64, hi: f64) -> impl Strategy<Value = String> {
    prop_oneof![39 => (lo..hi).prop_map(|v| format!("{v:.3}")), 1 => awkward_number()]
}

// ---------------------------------------------------------------------------------------------
// Moving AI

/// A Moving AI map: valid (rows of exactly `width` known cells) or, one time in two, with an
/// awkward header line, a stray cell character or a row of the wrong width.
fn movingai_map_text() -> impl Strategy<Value = Vec<u8>> {
    let cell = prop::sample::select(vec!['.', '.', '.', '@', 'G', 'S', 'O', 'T', 'W']);
    let first = prop_oneof![
        17 => Just("type octile"),
        1 => Just("type  octile "),
        1 => Just("type tile"),
        1 => Just(""),
    ];
    let header = prop_oneof![3 => Just(None), 1 => (0usize..3, awkward_number()).prop_map(Some)];
    let damage = prop_oneof![3 => Just(None), 1 => (any::<Index>(), prop::sample::select(vec!['x', ' ', '\t', 'é', '.'])).prop_map(Some)];
    (
        1usize..14,
        1usize..14,
        prop::collection::vec(cell, 14 * 14),
        first,
        header,
        damage,
        any::<bool>(),
    )
        .prop_map(|(w, h, cells, first, header, damage, crlf)| {
            let eol = if crlf { "\r\n" } else { "\n" };
            let mut lines = vec![
                first.to_string(),
                format!("height {h}"),
                format!("width {w}"),
                "map".to_string(),
            ];
            if let Some((k, value)) = header {
                lines[k] = format!("{} {value}", ["type", "height", "width"][k]);
            }
            let mut rows: Vec<String> = cells.chunks(w).take(h).map(String::from_iter).collect();
            if let Some((at, ch)) = damage {
                let r = at.index(rows.len());
                rows[r].push(ch);
            }
            lines.extend(rows);
            (lines.join(eol) + eol).into_bytes()
        })
}

fn check_movingai_map(dir: &Path, bytes: &[u8]) -> Result<Outcome, TestCaseError> {
    let path = dir.join("fuzz.map");
    write(&path, bytes);
    match MovingAiMap::read(&path) {
        Ok(map) => {
            prop_assert_eq!(map.passable.len(), map.width as usize * map.height as usize);
            let grid = map.to_occupancy_grid(0.5, Vec2::ZERO);
            prop_assert_eq!(grid.cells.len(), map.passable.len());
            Ok(Outcome::Ok)
        }
        Err(e) => {
            let lines = bytes.split(|&b| b == b'\n').count();
            if let Some(line) = e.line() {
                prop_assert!(line <= lines + 1, "line {} of {} lines: {}", line, lines, e);
            }
            check_error(&e.to_string(), &path, true)
        }
    }
}

#[test]
fn movingai_map_generated() {
    let dir = tempfile::tempdir().expect("a temp dir");
    fuzz(
        "movingai_map_generated",
        CASES,
        (movingai_map_text(), mutations(2), any::<bool>()),
        |(text, m, mutate)| {
            let bytes = if mutate { apply(&text, &m) } else { text };
            check_movingai_map(dir.path(), &bytes)
        },
    );
}

fn movingai_seeds() -> Vec<Vec<u8>> {
    let mut seeds = vec![b"type octile\nheight 3\nwidth 4\nmap\n.@..\nG.TS\nOW..\n".to_vec()];
    for name in ["arena.map", "8room_000.map", "maze512-1-0.map"] {
        seeds.extend(shared_data(&format!("movingai/{name}")).map(|(_, b)| b));
    }
    seeds
}

#[test]
fn movingai_map_mutated() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let seeds = movingai_seeds();
    fuzz(
        "movingai_map_mutated",
        CASES,
        (any::<Index>(), mutations(6)),
        |(seed, m)| check_movingai_map(dir.path(), &apply(pick(&seeds, &seed), &m)),
    );
}

fn scen_text() -> impl Strategy<Value = Vec<u8>> {
    let field = prop_oneof![4 => (0u32..40).prop_map(|v| v.to_string()), 1 => Just("arena.map".to_string()), 2 => awkward_number()];
    let line = (prop::collection::vec(field, 0..12), any::<bool>())
        .prop_map(|(fields, tabs)| fields.join(if tabs { "\t" } else { " " }));
    let first = prop::sample::select(vec!["version 1", "version 1.0", "version", "version x", ""]);
    (first, prop::collection::vec(line, 0..8)).prop_map(|(first, lines)| {
        let mut text = format!("{first}\n");
        for l in lines {
            text.push_str(&l);
            text.push('\n');
        }
        text.into_bytes()
    })
}

fn check_scen(dir: &Path, bytes: &[u8]) -> Result<Outcome, TestCaseError> {
    let path = dir.join("fuzz.map.scen");
    write(&path, bytes);
    match read_scenarios(&path) {
        Ok(scenarios) => {
            for s in &scenarios {
                prop_assert!(s.start.0 < s.map_width && s.goal.1 < s.map_height);
                prop_assert!(s.optimal_length.is_finite() && s.optimal_length >= 0.0);
            }
            Ok(Outcome::Ok)
        }
        Err(e) => check_error(&e.to_string(), &path, true),
    }
}

#[test]
fn movingai_scen_generated() {
    let dir = tempfile::tempdir().expect("a temp dir");
    fuzz(
        "movingai_scen_generated",
        CASES,
        (scen_text(), mutations(2), any::<bool>()),
        |(text, m, mutate)| check_scen(dir.path(), &if mutate { apply(&text, &m) } else { text }),
    );
}

#[test]
fn movingai_scen_mutated() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let mut seeds = vec![b"version 1\n0\tarena.map\t49\t49\t1\t11\t1\t12\t1\n".to_vec()];
    for name in ["arena.map.scen", "Berlin_0_512.map.scen"] {
        seeds.extend(shared_data(&format!("movingai/{name}")).map(|(_, b)| first_lines(&b, 200)));
    }
    fuzz(
        "movingai_scen_mutated",
        CASES,
        (any::<Index>(), mutations(6)),
        |(seed, m)| check_scen(dir.path(), &apply(pick(&seeds, &seed), &m)),
    );
}

// ---------------------------------------------------------------------------------------------
// Nav2 map_server YAML + PGM

fn nav2_yaml() -> impl Strategy<Value = Vec<u8>> {
    let image = prop_oneof![12 => Just("m.pgm"), 1 => prop::sample::select(vec!["\"m.pgm\"", "missing.pgm", "/nonexistent/m.pgm", ""])];
    let origin = prop_oneof![
        4 => (coordinate(), coordinate(), coordinate()).prop_map(|(x, y, t)| format!("[{x}, {y}, {t}]")),
        1 => prop::collection::vec(coordinate(), 0..5).prop_map(|v| format!("[{}]", v.join(", "))),
    ];
    let resolution =
        prop_oneof![8 => (0.01f32..1.0).prop_map(|v| v.to_string()), 1 => awkward_number()];
    let thresh = prop_oneof![8 => (0.0f32..1.0).prop_map(|v| v.to_string()), 1 => awkward_number()];
    let negate = prop_oneof![8 => Just("0"), 4 => Just("1"), 1 => prop::sample::select(vec!["true", "False", "2", ""])];
    let keep = prop::collection::vec(prop::bool::weighted(0.97), 7);
    (
        image,
        resolution,
        origin,
        negate,
        thresh.clone(),
        thresh,
        keep,
    )
        .prop_map(|(image, resolution, origin, negate, occ, free, keep)| {
            let lines = [
                format!("image: {image}"),
                format!("resolution: {resolution}"),
                format!("origin: {origin}"),
                format!("negate: {negate}"),
                format!("occupied_thresh: {occ}"),
                format!("free_thresh: {free}  # a comment"),
                "mode: trinary".to_string(),
            ];
            let text: Vec<String> = lines
                .into_iter()
                .zip(keep)
                .filter(|(_, k)| *k)
                .map(|(l, _)| l)
                .collect();
            (text.join("\n") + "\n").into_bytes()
        })
}

/// A PGM: mostly a binary or ASCII grey map with exactly its header's pixels, sometimes another
/// magic, an awkward size or maximum, or the wrong amount of data.
fn pgm() -> impl Strategy<Value = Vec<u8>> {
    let magic = prop_oneof![8 => Just("P5"), 2 => Just("P2"), 1 => prop::sample::select(vec!["P6", "P4", "P1", "P7", "PX", ""])];
    let maxval = prop_oneof![8 => Just("255"), 1 => prop::sample::select(vec!["65535", "1", "0", "70000", "-1", "abc"])];
    let size = || prop_oneof![8 => (1u32..16).prop_map(|v| v.to_string()), 1 => awkward_number()];
    let extra = prop_oneof![6 => Just(0i32), 1 => -20i32..20];
    (
        magic,
        size(),
        size(),
        maxval,
        prop::collection::vec(any::<u8>(), 16 * 16 * 2),
        extra,
    )
        .prop_map(|(magic, w, h, maxval, pixels, extra)| {
            let mut bytes = format!("{magic}\n# fuzz\n{w} {h}\n{maxval}\n").into_bytes();
            let cells =
                w.parse::<usize>().unwrap_or(3).min(16) * h.parse::<usize>().unwrap_or(3).min(16);
            let wide = if maxval == "65535" { 2 } else { 1 };
            let n = ((cells * wide) as i32 + extra).clamp(0, pixels.len() as i32) as usize;
            if magic == "P2" || magic == "P1" {
                let text: Vec<String> = pixels[..n].iter().map(|b| b.to_string()).collect();
                bytes.extend(text.join(" ").into_bytes());
            } else {
                bytes.extend(&pixels[..n]);
            }
            bytes
        })
}

fn check_nav2(
    dir: &Path,
    yaml: &[u8],
    image_name: &str,
    image: &[u8],
) -> Result<Outcome, TestCaseError> {
    let yaml_path = dir.join("m.yaml");
    write(&yaml_path, yaml);
    write(&dir.join(image_name), image);
    match nav2::read_map(&yaml_path) {
        Ok(grid) => {
            prop_assert_eq!(grid.cells.len(), grid.geometry.len());
            prop_assert!(grid.geometry.origin_m.is_finite() && grid.geometry.cell_m > 0.0);
            Ok(Outcome::Ok)
        }
        Err(e) => {
            let message = e.to_string();
            match &e {
                Nav2Error::Yaml { path, .. } => {
                    prop_assert_eq!(path, &yaml_path);
                    check_error(&message, &yaml_path, true)
                }
                Nav2Error::Io { path, .. } | Nav2Error::Image { path, .. } => {
                    check_error(&message, path, false)
                }
            }
        }
    }
}

#[test]
fn nav2_generated() {
    let dir = tempfile::tempdir().expect("a temp dir");
    fuzz(
        "nav2_generated",
        CASES,
        (nav2_yaml(), pgm(), mutations(2), any::<(bool, bool)>()),
        |(yaml, pgm, m, (my, mp))| {
            let yaml = if my { apply(&yaml, &m) } else { yaml };
            let pgm = if mp { apply(&pgm, &m) } else { pgm };
            check_nav2(dir.path(), &yaml, "m.pgm", &pgm)
        },
    );
}

/// (yaml, image name, image) seeds: a small map written by rove and the Explore-Bench maps.
fn nav2_seeds() -> Vec<(Vec<u8>, String, Vec<u8>)> {
    let geometry = GridGeometry::new(Vec2::new(-1.0, 2.0), 0.1, 9, 6);
    let mut grid = OccupancyGrid::filled(geometry, Occupancy::Free);
    grid.set(0, 0, Occupancy::Occupied);
    grid.set(3, 4, Occupancy::Unknown);
    let (pgm, yaml) = nav2::map_bytes(&grid, "small.pgm");
    let mut seeds = vec![(yaml.into_bytes(), "small.pgm".to_string(), pgm)];
    for name in ["room", "corridor", "loop"] {
        if let (Some((_, yaml)), Some((_, pgm))) = (
            shared_data(&format!("explore-bench/{name}.yaml")),
            shared_data(&format!("explore-bench/{name}.pgm")),
        ) {
            seeds.push((yaml, format!("{name}.pgm"), pgm));
        }
    }
    seeds
}

#[test]
fn nav2_mutated() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let seeds = nav2_seeds();
    // Mutations of the PGM land in its header (the first 64 bytes) half of the time.
    fuzz(
        "nav2_mutated",
        CASES,
        (any::<Index>(), mutations(5), 0u8..3, any::<bool>()),
        |(seed, m, which, header)| {
            let (yaml, name, pgm) = pick(&seeds, &seed);
            let yaml = if which != 1 {
                apply(yaml, &m)
            } else {
                yaml.clone()
            };
            let pgm = if which == 0 {
                pgm.clone()
            } else if header {
                let cut = pgm.len().min(64);
                let mut out = apply(&pgm[..cut], &m);
                out.extend_from_slice(&pgm[cut..]);
                out
            } else {
                apply(pgm, &m)
            };
            check_nav2(dir.path(), &yaml, name, &pgm)
        },
    );
}

// ---------------------------------------------------------------------------------------------
// Floor-plan images

fn png_bytes(image: &image::DynamicImage) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    image
        .write_to(&mut out, image::ImageFormat::Png)
        .expect("a small image encodes");
    out.into_inner()
}

fn generated_png() -> impl Strategy<Value = Vec<u8>> {
    (
        1u32..24,
        1u32..24,
        0u8..5,
        prop::collection::vec(any::<u8>(), 24 * 24 * 8),
    )
        .prop_map(|(w, h, kind, pixels)| {
            let n = (w * h) as usize;
            let image = match kind {
                0 => image::DynamicImage::ImageLuma8(
                    image::GrayImage::from_raw(w, h, pixels[..n].to_vec()).expect("sized"),
                ),
                1 => image::DynamicImage::ImageLumaA8(
                    image::GrayAlphaImage::from_raw(w, h, pixels[..2 * n].to_vec()).expect("sized"),
                ),
                2 => image::DynamicImage::ImageRgb8(
                    image::RgbImage::from_raw(w, h, pixels[..3 * n].to_vec()).expect("sized"),
                ),
                3 => image::DynamicImage::ImageRgba8(
                    image::RgbaImage::from_raw(w, h, pixels[..4 * n].to_vec()).expect("sized"),
                ),
                _ => {
                    let wide: Vec<u16> = pixels[..2 * n]
                        .chunks(2)
                        .map(|c| u16::from_le_bytes([c[0], c[1]]))
                        .collect();
                    image::DynamicImage::ImageLuma16(
                        image::ImageBuffer::from_raw(w, h, wide).expect("sized"),
                    )
                }
            };
            png_bytes(&image)
        })
}

fn floor_plan_options() -> impl Strategy<Value = FloorPlanOptions> {
    let real = |normal: f32| {
        prop_oneof![
            4 => Just(normal),
            1 => prop::sample::select(vec![f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 0.0, -1.0, 1e-30, 1e30, f32::MAX]),
            1 => any::<f32>(),
        ]
    };
    (real(0.05), real(-1.0), real(2.0), any::<u8>()).prop_map(|(resolution_m, x, y, dark_below)| {
        FloorPlanOptions {
            resolution_m,
            origin_m: Vec2::new(x, y),
            dark_below,
        }
    })
}

fn check_floor_plan(
    dir: &Path,
    bytes: &[u8],
    options: &FloorPlanOptions,
) -> Result<Outcome, TestCaseError> {
    let path = dir.join("plan.png");
    write(&path, bytes);
    match read_floor_plan(&path, options) {
        Ok(grid) => {
            prop_assert_eq!(grid.cells.len(), grid.geometry.len());
            Ok(Outcome::Ok)
        }
        Err(e) => check_error(&e.to_string(), &path, false),
    }
}

#[test]
fn floor_plan_generated() {
    let dir = tempfile::tempdir().expect("a temp dir");
    fuzz(
        "floor_plan_generated",
        CASES,
        (
            generated_png(),
            floor_plan_options(),
            mutations(3),
            any::<bool>(),
        ),
        |(png, options, m, mutate)| {
            check_floor_plan(
                dir.path(),
                &if mutate { apply(&png, &m) } else { png },
                &options,
            )
        },
    );
}

#[test]
fn floor_plan_mutated() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let mut seeds = vec![
        std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/floor_plan.png"))
            .expect("the shipped floor plan"),
    ];
    seeds.extend(shared_data("stage/cave_filled.png").map(|(_, b)| b));
    let options = FloorPlanOptions {
        resolution_m: 0.05,
        origin_m: Vec2::ZERO,
        dark_below: 128,
    };
    // Half of the mutations hit the first 64 bytes: the signature and the IHDR chunk (sizes).
    fuzz(
        "floor_plan_mutated",
        CASES,
        (any::<Index>(), mutations(4), any::<bool>()),
        |(seed, m, header)| {
            let png = pick(&seeds, &seed);
            let bytes = if header {
                let cut = png.len().min(64);
                let mut out = apply(&png[..cut], &m);
                out.extend_from_slice(&png[cut..]);
                out
            } else {
                apply(png, &m)
            };
            check_floor_plan(dir.path(), &bytes, &options)
        },
    );
}

// ---------------------------------------------------------------------------------------------
// CARMEN logs

fn carmen_count() -> impl Strategy<Value = usize> {
    prop_oneof![6 => 0usize..8, 1 => Just(100_001), 1 => Just(usize::MAX)]
}

fn carmen_ranges() -> impl Strategy<Value = Vec<String>> {
    let range =
        prop_oneof![6 => (0.0f32..90.0).prop_map(|v| format!("{v:.2}")), 1 => awkward_number()];
    prop::collection::vec(range, 8)
}

fn carmen_pose() -> impl Strategy<Value = String> {
    (coordinate(), coordinate(), coordinate()).prop_map(|(x, y, t)| format!("{x} {y} {t}"))
}

fn carmen_stamp() -> impl Strategy<Value = String> {
    prop_oneof![4 => (0.0f64..2e9).prop_map(|v| format!("{v:.6}")), 1 => awkward_number()]
}

fn carmen_line() -> impl Strategy<Value = String> {
    let (count, ranges, pose, stamp) = (carmen_count, carmen_ranges, carmen_pose, carmen_stamp);
    prop_oneof![
        3 => (count(), ranges(), pose(), pose(), stamp(), stamp()).prop_map(|(n, r, l, o, a, b)| {
            let shown: Vec<String> = r.into_iter().cycle().take(n.min(8)).collect();
            format!("FLASER {n} {} {l} {o} {a} host {b}", shown.join(" "))
        }),
        2 => (count(), ranges(), count(), pose(), pose(), coordinate(), stamp(), stamp()).prop_map(|(n, r, k, l, o, v, a, b)| {
            let shown: Vec<String> = r.into_iter().cycle().take(n.min(8)).collect();
            let remissions: Vec<String> = std::iter::repeat_n("0.5".to_string(), k.min(8)).collect();
            format!(
                "ROBOTLASER1 0 -1.5708 {v} 0.0175 30.0 0.01 0 {n} {} {k} {} {l} {o} 0.1 0.0 0.5 0.5 0.0 {a} host {b}",
                shown.join(" "),
                remissions.join(" ")
            )
        }),
        2 => (pose(), coordinate(), coordinate(), coordinate(), stamp(), stamp()).prop_map(|(p, tv, rv, acc, a, b)| format!("ODOM {p} {tv} {rv} {acc} {a} host {b}")),
        1 => prop::sample::select(vec!["# comment", "PARAM robot_width 0.5", "", "   ", "TRUEPOS 1 2 3", "FLASER", "ODOM"]).prop_map(str::to_string),
    ]
}

fn carmen_log() -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(carmen_line(), 0..10)
        .prop_map(|lines| (lines.join("\n") + "\n").into_bytes())
}

fn check_carmen(bytes: &[u8], skip_bad_lines: bool) -> Result<Outcome, TestCaseError> {
    let path = PathBuf::from("fuzz.clf");
    let mut reader = CarmenReader::new(bytes, path.clone(), CarmenOptions { skip_bad_lines });
    let mut outcome = Outcome::Ok;
    for item in reader.by_ref() {
        if let Err(e) = item {
            prop_assert!(
                !skip_bad_lines
                    || matches!(
                        e,
                        rove_engine::formats::carmen::CarmenError::LineTooLong { .. }
                    ),
                "skip_bad_lines returned {e}"
            );
            outcome = check_error(&e.to_string(), &path, true)?;
            break;
        }
    }
    prop_assert!(reader.lines_read() <= bytes.iter().filter(|&&b| b == b'\n').count() + 1);
    Ok(outcome)
}

#[test]
fn carmen_generated() {
    fuzz(
        "carmen_generated",
        CASES,
        (carmen_log(), mutations(3), any::<(bool, bool)>()),
        |(log, m, (mutate, skip))| check_carmen(&if mutate { apply(&log, &m) } else { log }, skip),
    );
}

#[test]
fn carmen_mutated() {
    let mut seeds = vec![b"FLASER 5 1.0 2.0 81.91 3.0 4.0 1.5 -2.0 0.5 1.4 -2.1 0.6 1134864629.895182 b21 0.086295\n".to_vec()];
    seeds.extend(shared_data("carmen/mit-csail.clf").map(|(_, b)| first_lines(&b, 300)));
    fuzz(
        "carmen_mutated",
        CASES,
        (any::<Index>(), mutations(8), any::<bool>()),
        |(seed, m, skip)| check_carmen(&apply(pick(&seeds, &seed), &m), skip),
    );
}

// ---------------------------------------------------------------------------------------------
// Scenes (RON): parse, validate, build the world

/// Writes the small maps the generated scenes refer to into `dir`.
fn write_scene_maps(dir: &Path) {
    let geometry = GridGeometry::new(Vec2::new(-2.0, -2.0), 0.1, 40, 40);
    let mut grid = OccupancyGrid::filled(geometry, Occupancy::Free);
    for i in 0..40 {
        for (x, y) in [(i, 0), (i, 39), (0, i), (39, i)] {
            grid.set(x, y, Occupancy::Occupied);
        }
    }
    nav2::write_map(&grid, dir, "m").expect("the map writes");
    let mut map = String::from("type octile\nheight 8\nwidth 8\nmap\n@@@@@@@@\n");
    for _ in 0..6 {
        map.push_str("@......@\n");
    }
    map.push_str("@@@@@@@@\n");
    write(&dir.join("m.map"), map.as_bytes());
    let plan = image::GrayImage::from_fn(40, 40, |x, y| {
        image::Luma([if x == 0 || y == 0 || x == 39 || y == 39 {
            0
        } else {
            255
        }])
    });
    write(
        &dir.join("fp.png"),
        &png_bytes(&image::DynamicImage::ImageLuma8(plan)),
    );
}

fn pair() -> impl Strategy<Value = String> {
    (coordinate(), coordinate()).prop_map(|(a, b)| format!("({a}, {b})"))
}

fn wall() -> impl Strategy<Value = String> {
    prop_oneof![
        (pair(), pair()).prop_map(|(a, b)| format!("Segment({a}, {b})")),
        (pair(), pair(), coordinate())
            .prop_map(|(c, s, a)| format!("Box(center: {c}, size: {s}, angle_deg: {a})")),
        (prop::collection::vec(pair(), 0..5), any::<bool>())
            .prop_map(|(p, c)| format!("Polyline(points: [{}], closed: {c})", p.join(", "))),
        prop::collection::vec(pair(), 0..5).prop_map(|p| format!("Polygon([{}])", p.join(", "))),
    ]
}

fn world() -> impl Strategy<Value = String> {
    let room = "Polyline(points: [(-5, -5), (5, -5), (5, 5), (-5, 5)], closed: true)";
    prop_oneof![
        4 => prop::collection::vec(wall(), 0..4).prop_map(move |w| format!("Geometry(walls: [{room}, {}])", w.join(", "))),
        1 => prop::collection::vec(wall(), 0..3).prop_map(|w| format!("Geometry(walls: [{}])", w.join(", "))),
        1 => prop::sample::select(vec!["m.yaml", "missing.yaml"]).prop_map(|y| format!("Nav2Map(yaml: \"{y}\")")),
        1 => small_number().prop_map(|c| format!("MovingAiMap(map: \"m.map\", cell_m: {c})")),
        1 => (number(0.01, 0.3), pair(), any::<u8>()).prop_map(|(r, o, d)| format!("FloorPlan(image: \"fp.png\", resolution_m: {r}, origin: {o}, dark_below: {d})")),
    ]
}

/// A robot for spawning: a new name, mostly.
fn robot() -> impl Strategy<Value = String> {
    robot_named(
        prop_oneof![6 => Just("c"), 1 => prop::sample::select(vec!["a", "robot3", "", "bad name"])],
    )
}

fn robot_named(name: impl Strategy<Value = &'static str>) -> impl Strategy<Value = String> {
    let lidar = prop_oneof![
        12 => Just(String::new()),
        4 => (small_number(), number(0.0, 0.5), number(0.5, 30.0)).prop_map(|(b, min, max)| format!(", lidar: (beams: {b}, range_min_m: {min}, range_max_m: {max})")),
        1 => prop::sample::select(vec!["4294967295", "100001", "1000000"]).prop_map(|b| format!(", lidar: (beams: {b})")),
    ];
    let model = prop_oneof![
        2 => Just(String::new()),
        1 => (number(0.1, 1.5), number(0.1, 1.0)).prop_map(|(l, w)| format!(", model: (length_m: {l}, width_m: {w})")),
    ];
    (name, coordinate(), coordinate(), coordinate(), lidar, model, prop::collection::vec(pair(), 0..3)).prop_map(
        |(name, x, y, t, lidar, model, waypoints)| {
            format!("Robot(name: \"{name}\", start: (x: {x}, y: {y}, theta_deg: {t}){lidar}{model}, waypoints: [{}])", waypoints.join(", "))
        },
    )
}

fn event() -> impl Strategy<Value = String> {
    let when = prop_oneof![
        number(0.0, 10.0).prop_map(|t| format!("At({t})")),
        number(0.01, 10.0).prop_map(|t| format!("Every({t})")),
        number(0.01, 1.0).prop_map(|c| format!("Coverage({c})")),
        (coordinate(), coordinate())
            .prop_map(|(x, y)| format!("Reached(robot: \"a\", x: {x}, y: {y})")),
        Just("Blocked(robot: \"b\")".to_string()),
    ];
    let action = prop_oneof![
        (coordinate(), coordinate())
            .prop_map(|(x, y)| format!("Goal(robot: \"a\", x: {x}, y: {y})")),
        prop::collection::vec(pair(), 0..3)
            .prop_map(|p| format!("Waypoints(robot: \"a\", points: [{}])", p.join(", "))),
        Just("OpenDoor(\"d\")".to_string()),
        Just("CloseDoor(\"nope\")".to_string()),
        (coordinate(), coordinate())
            .prop_map(|(x, y)| format!("MoveObstacle(name: \"o\", to: (x: {x}, y: {y}))")),
        number(0.1, 2.0).prop_map(|v| format!("SetMaxSpeed(robot: \"a\", mps: {v})")),
        number(0.0, 1.0).prop_map(|v| format!("SetInflation({v})")),
        Just("End(\"done\")".to_string()),
        robot().prop_map(|r| format!("Spawn({r})")),
    ];
    (when, prop::collection::vec(action, 0..3), any::<bool>()).prop_map(|(w, a, r)| {
        format!(
            "Event(name: \"e\", when: {w}, then: [{}], repeat: {r})",
            a.join(", ")
        )
    })
}

fn scene_text() -> impl Strategy<Value = Vec<u8>> {
    let head = (
        number(1.0, 100.0),
        number(0.01, 0.5),
        prop_oneof![12 => prop::sample::select(vec!["Explore", "Idle", "Wander"]), 1 => Just("Dance")],
        prop::bool::weighted(0.9),
    );
    let crowd = prop_oneof![3 => Just(String::new()), 1 => small_number().prop_map(|n| format!("    crowd: Some(Crowd(robots: {n}, placement: Random)),\n"))];
    let doors = prop::collection::vec(wall(), 1..3).prop_map(|w| {
        format!(
            "    doors: [Door(name: \"d\", walls: [{}])],\n",
            w.join(", ")
        )
    });
    let size = (number(0.1, 1.0), number(0.1, 1.0)).prop_map(|(w, h)| format!("({w}, {h})"));
    let obstacles = (size, coordinate(), coordinate()).prop_map(|(size, x, y)| {
        format!(
            "    obstacles: [Obstacle(name: \"o\", shape: Box({size}), pose: (x: {x}, y: {y}))],\n"
        )
    });
    (
        head,
        world(),
        (
            robot_named(
                prop_oneof![12 => Just("a"), 1 => prop::sample::select(vec!["b", "", "bad name"])],
            ),
            prop::option::weighted(
                0.3,
                robot_named(prop_oneof![12 => Just("b"), 1 => Just("a")]),
            ),
            prop::bool::weighted(0.97),
        )
            .prop_map(|(a, b, any)| match (any, b) {
                (false, _) => Vec::new(),
                (true, None) => vec![a],
                (true, Some(b)) => vec![a, b],
            }),
        crowd,
        doors,
        obstacles,
        prop::collection::vec(event(), 0..3),
        prop::collection::vec(prop::bool::weighted(0.85), 6),
    )
        .prop_map(
            |(
                (duration, dt, behaviour, slam),
                world,
                robots,
                crowd,
                doors,
                obstacles,
                events,
                keep,
            )| {
                let mut text = String::from("Scene(\n    name: \"fuzz\",\n");
                let optional = [
                    format!("    duration_secs: {duration},\n"),
                    format!("    dt_secs: {dt},\n"),
                    format!("    behaviour: {behaviour},\n    slam: (enabled: {slam}),\n"),
                    doors,
                    obstacles,
                    format!("    events: [{}],\n", events.join(",\n        ")),
                ];
                for (line, k) in optional.iter().zip(keep) {
                    if k {
                        text.push_str(line);
                    }
                }
                text.push_str(&format!(
                    "    world: {world},\n{crowd}    robots: [{}],\n)\n",
                    robots.join(",\n        ")
                ));
                text.into_bytes()
            },
        )
}

/// Parses, validates and builds a scene; checks its errors. Returns whether the scene's error
/// (if any) was an `Invalid` without a line, for the tally.
fn check_scene(
    path: &Path,
    bytes: &[u8],
    missing_lines: &mut usize,
) -> Result<Outcome, TestCaseError> {
    let text = String::from_utf8_lossy(bytes).into_owned();
    let result =
        LoadedScene::from_text(path, text).and_then(|loaded| loaded.build_world().map(|_| ()));
    match result {
        Ok(()) => Ok(Outcome::Ok),
        Err(e) => {
            if let SceneError::Invalid { line: None, .. } = &e {
                *missing_lines += 1;
            }
            let needs_line = matches!(e, SceneError::Parse { .. });
            check_error(&e.to_string(), path, needs_line)
        }
    }
}

#[test]
fn scene_generated() {
    let dir = tempfile::tempdir().expect("a temp dir");
    write_scene_maps(dir.path());
    let path = dir.path().join("fuzz.ron");
    let mut missing_lines = 0;
    fuzz(
        "scene_generated",
        CASES,
        (scene_text(), mutations(3), prop::bool::weighted(0.3)),
        |(text, m, mutate)| {
            check_scene(
                &path,
                &if mutate { apply(&text, &m) } else { text },
                &mut missing_lines,
            )
        },
    );
    println!("fuzz scene_generated: {missing_lines} refusals of a valid RON scene named no line");
}

#[test]
fn scene_mutated() {
    let seeds = shipped_scenes();
    let mut missing_lines = 0;
    fuzz(
        "scene_mutated",
        CASES,
        (any::<Index>(), mutations(6)),
        |(seed, m)| {
            let (path, text) = pick(&seeds, &seed);
            check_scene(path, &apply(text, &m), &mut missing_lines)
        },
    );
    println!("fuzz scene_mutated: {missing_lines} refusals of a valid RON scene named no line");
}
