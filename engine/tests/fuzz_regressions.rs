//! Regression tests for what the fuzzing of `fuzz_inputs.rs` found: inputs that panicked,
//! allocated without bound or gave an error that named no file or line. Each test is named
//! after what broke, with the input that triggered it.

use rove_engine::formats::carmen::{CarmenError, CarmenOptions, CarmenReader};
use rove_engine::formats::floor_plan::{FloorPlanOptions, read_floor_plan};
use rove_engine::formats::movingai::{MovingAiMap, ParseProblem};
use rove_engine::formats::nav2;
use rove_engine::math::Vec2;
use rove_engine::scene::LoadedScene;
use std::path::{Path, PathBuf};

fn temp_file(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).expect("the temp dir is writable");
    path
}

#[test]
fn movingai_header_of_a_billion_squared_cells_allocated_before_reading_rows() {
    // `Vec::with_capacity(width * height)` asked for 10^18 bytes (found reading the parser; the
    // fuzz run on the old code stopped first at its error without a line, below).
    let text = "type octile\nheight 1000000000\nwidth 1000000000\nmap\n....\n";
    let err = MovingAiMap::parse(text, "huge.map").expect_err("refused");
    assert!(
        matches!(err.problem(), Some(ParseProblem::TooLarge { .. })),
        "{err}"
    );
    assert!(err.to_string().starts_with("huge.map:3: "), "{err}");
    // A header within the limit but far larger than the file reserves no more than the file.
    let text = "type octile\nheight 10000\nwidth 10000\nmap\n....\n";
    let err = MovingAiMap::parse(text, "short.map").expect_err("refused");
    assert!(err.to_string().starts_with("short.map:5: "), "{err}");
}

#[test]
fn movingai_file_that_is_not_utf8_named_no_line() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let path = temp_file(
        &dir,
        "binary.map",
        b"type octile\nheight 1\nwidth 2\nmap\n.\xff\n",
    );
    let err = MovingAiMap::read(&path).expect_err("refused");
    let message = err.to_string();
    assert!(
        message.contains(&format!("{}:5: ", path.display())),
        "{message}"
    );
    assert!(message.contains("column 2"), "{message}");
}

#[test]
fn nav2_yaml_with_an_infinite_origin_was_accepted() {
    let err = nav2::parse_yaml(
        Path::new("m.yaml"),
        "image: m.pgm\nresolution: 0.1\norigin: [inf, 0, NaN]\n",
    )
    .expect_err("refused");
    assert!(err.to_string().starts_with("m.yaml:3: origin"), "{err}");
    let err = nav2::parse_yaml(
        Path::new("m.yaml"),
        "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nfree_thresh: NaN\n",
    )
    .expect_err("refused");
    assert!(err.to_string().starts_with("m.yaml:4: "), "{err}");
}

#[test]
fn nav2_yaml_missing_a_key_named_line_zero() {
    let err = nav2::parse_yaml(Path::new("m.yaml"), "image: m.pgm\nresolution: 0.1\n")
        .expect_err("refused");
    assert!(err.to_string().starts_with("m.yaml:3: missing"), "{err}");
}

#[test]
fn pgm_header_claiming_a_billion_squared_pixels_is_refused_before_decoding() {
    let dir = tempfile::tempdir().expect("a temp dir");
    temp_file(
        &dir,
        "huge.pgm",
        b"P5\n1000000000 1000000000\n255\n\x00\x00",
    );
    let yaml = temp_file(
        &dir,
        "huge.yaml",
        b"image: huge.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n",
    );
    let message = nav2::read_map(&yaml).expect_err("refused").to_string();
    assert!(
        message.contains("huge.pgm") && message.contains("1000000000 x 1000000000"),
        "{message}"
    );
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

fn push_chunk(png: &mut Vec<u8>, kind: &[u8; 4], body: &[u8]) {
    let mut chunk = kind.to_vec();
    chunk.extend(body);
    png.extend((body.len() as u32).to_be_bytes());
    png.extend(&chunk);
    png.extend(crc32(&chunk).to_be_bytes());
}

/// A PNG of valid chunks claiming `width x height` grey pixels, with an empty image data chunk:
/// a few dozen bytes.
fn png_header(width: u32, height: u32) -> Vec<u8> {
    let mut header = width.to_be_bytes().to_vec();
    header.extend(height.to_be_bytes());
    header.extend([8, 0, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    push_chunk(&mut png, b"IHDR", &header);
    push_chunk(&mut png, b"IDAT", &[]);
    push_chunk(&mut png, b"IEND", &[]);
    png
}

#[test]
fn png_header_claiming_a_huge_floor_plan_is_refused_before_decoding() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let options = FloorPlanOptions {
        resolution_m: 0.05,
        origin_m: Vec2::ZERO,
        dark_below: 128,
    };
    for (w, h) in [(100_000, 100_000), (20_000, 10_000)] {
        let path = temp_file(&dir, "huge.png", &png_header(w, h));
        let message = read_floor_plan(&path, &options)
            .expect_err("refused")
            .to_string();
        assert!(
            message.contains("huge.png") && message.contains(&format!("{w} x {h}")),
            "{message}"
        );
    }
}

#[test]
fn floor_plan_origin_of_nan_was_accepted() {
    let options = FloorPlanOptions {
        resolution_m: 0.05,
        origin_m: Vec2::new(f32::NAN, 0.0),
        dark_below: 128,
    };
    let message = read_floor_plan(Path::new("plan.png"), &options)
        .expect_err("refused")
        .to_string();
    assert!(message.starts_with("plan.png: origin"), "{message}");
}

fn carmen_items(bytes: &[u8], skip_bad_lines: bool) -> (Vec<Result<(), CarmenError>>, usize) {
    let mut reader = CarmenReader::new(
        bytes,
        PathBuf::from("log.clf"),
        CarmenOptions { skip_bad_lines },
    );
    let items = reader.by_ref().map(|r| r.map(|_| ())).collect();
    (items, reader.skipped_lines())
}

#[test]
fn carmen_line_that_is_not_utf8_named_no_file_line() {
    let log =
        b"ODOM 1 2 0.1 0.3 0 0 20 host 20.1\nFLASER \xff\xfe\nODOM 1 2 0.1 0.3 0 0 21 host 21.1\n";
    let (items, _) = carmen_items(log, false);
    let message = items[1].as_ref().expect_err("line 2 refused").to_string();
    assert!(
        message.starts_with("log.clf:2: not valid UTF-8"),
        "{message}"
    );
    let (items, skipped) = carmen_items(log, true);
    assert_eq!(
        (items.len(), skipped),
        (2, 1),
        "skipped like any bad line: {items:?}"
    );
}

#[test]
fn carmen_line_without_end_was_read_whole_into_memory() {
    let mut log = b"ODOM 1 2 0.1 0.3 0 0 20 host 20.1\n".to_vec();
    log.extend(std::iter::repeat_n(
        b'7',
        rove_engine::formats::carmen::MAX_LINE_BYTES + 10,
    ));
    log.extend(b"\nODOM 1 2 0.1 0.3 0 0 21 host 21.1\n");
    let (items, _) = carmen_items(&log, false);
    let message = items[1].as_ref().expect_err("refused").to_string();
    assert!(
        message.starts_with("log.clf:2: line longer than"),
        "{message}"
    );
    let (items, skipped) = carmen_items(&log, true);
    assert_eq!((items.len(), skipped), (2, 1), "{items:?}");
}

fn scene(world: &str, robot: &str) -> String {
    format!("Scene(\n    name: \"s\",\n    world: {world},\n    robots: [{robot}],\n)\n")
}

#[test]
fn scene_walls_at_huge_coordinates_overflowed_the_wall_bins() {
    // Found by scene_generated and scene_mutated (mutated shipped scenes): a wall at 1e30 m made
    // `StaticWorld::new` size its bins from the bounds: "capacity overflow" panics, and an
    // allocation of 4.9e18 bytes that aborted the process.
    let room = "Geometry(walls: [Polyline(points: [(-5, -5), (5, -5), (5, 5), (-5, 5)], closed: true), Segment((1e30, 0), (0, 1))])";
    let text = scene(room, "Robot(name: \"a\", start: (x: 0, y: 0))");
    let err = LoadedScene::from_text(Path::new("s.ron"), text).expect_err("refused");
    assert!(
        err.to_string()
            .starts_with("s.ron:3: a wall has the coordinate"),
        "{err}"
    );
    // Finite and within the coordinate limit, but 5 km across: refused when the world is built.
    let wide = "Geometry(walls: [Segment((-5000, 0), (0, 1)), Segment((0, 0), (0, 1))])";
    let loaded = LoadedScene::from_text(
        Path::new("s.ron"),
        scene(wide, "Robot(name: \"a\", start: (x: 0, y: 0))"),
    )
    .expect("parses");
    let err = loaded.build_world().expect_err("refused");
    assert!(
        err.to_string()
            .starts_with("s.ron:3: the world's walls span"),
        "{err}"
    );
}

#[test]
fn scene_nav2_map_with_a_huge_cell_size_made_a_world_too_large() {
    let dir = tempfile::tempdir().expect("a temp dir");
    temp_file(
        &dir,
        "m.pgm",
        b"P5\n3 3\n255\n\xfe\xfe\xfe\xfe\xfe\xfe\xfe\xfe\xfe",
    );
    temp_file(
        &dir,
        "m.yaml",
        b"image: m.pgm\nresolution: 1e30\norigin: [0, 0, 0]\n",
    );
    let path = dir.path().join("s.ron");
    let loaded = LoadedScene::from_text(
        &path,
        scene(
            "Nav2Map(yaml: \"m.yaml\")",
            "Robot(name: \"a\", start: (x: 1, y: 1))",
        ),
    )
    .expect("parses");
    let message = loaded.build_world().expect_err("refused").to_string();
    assert!(
        message.contains(&path.display().to_string()) && message.contains("span"),
        "{message}"
    );
}

#[test]
fn scene_lidar_of_four_billion_beams_was_accepted() {
    let room =
        "Geometry(walls: [Polyline(points: [(-5, -5), (5, -5), (5, 5), (-5, 5)], closed: true)])";
    let text = scene(
        room,
        "Robot(name: \"a\", start: (x: 0, y: 0), lidar: (beams: 4294967295))",
    );
    let err = LoadedScene::from_text(Path::new("s.ron"), text).expect_err("refused");
    assert!(
        err.to_string().starts_with("s.ron:4: ") && err.to_string().contains("lidar.beams"),
        "{err}"
    );
}
