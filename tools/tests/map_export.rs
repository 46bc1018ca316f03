//! `rove map export` and map imports: a scene's ground truth exported as a Nav2 map and imported
//! back (as a Nav2Map scene and as a PNG floor plan) is the same grid cell for cell; a run's
//! exported SLAM map reads back as the in-memory grid, unknown cells included; bad input gets
//! one line.

use indicatif::ProgressBar;
use rove_engine::formats::nav2;
use rove_engine::grid::{GridGeometry, Occupancy, OccupancyGrid};
use rove_engine::math::Vec2;
use rove_engine::scene::LoadedScene;
use rove_systems::setup::RunOptions;
use rove_tools::commands::map::ground_truth_grid;
use rove_tools::commands::run::{RunConfig, execute_run};
use rove_tools::scene_arg::load_scene;
use std::path::Path;
use std::process::Command;

fn rove() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rove"))
}

/// Runs `rove map export ARGS...` and asserts success.
fn export(args: &[&std::ffi::OsStr]) {
    let out = rove()
        .args(["map", "export"])
        .args(args)
        .output()
        .expect("rove runs");
    assert!(
        out.status.success(),
        "rove map export failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Runs `rove ARGS...`, asserts a clean one-line failure and returns stderr.
fn fails(args: &[&std::ffi::OsStr]) -> String {
    let out = rove().args(args).output().expect("rove runs");
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "must fail: {args:?}");
    assert!(!stderr.contains("panicked"), "no panic: {stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    stderr
}

fn os(s: &str) -> &std::ffi::OsStr {
    std::ffi::OsStr::new(s)
}

fn write_scene(dir: &Path, name: &str, world: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(
        &path,
        format!(
            "Scene(\n    name: \"imported\",\n    world: {world},\n    robots: [Robot(name: \"husky\", start: (x: 0, y: 0, theta_deg: 90))],\n)\n"
        ),
    )
    .expect("write the scene");
    path
}

fn source_grid(scene: &Path) -> OccupancyGrid {
    let loaded = LoadedScene::from_file(scene).expect("the imported scene loads");
    loaded
        .build_world()
        .expect("the imported world builds")
        .source_grid
        .expect("a map-based world keeps its grid")
}

#[test]
fn ground_truth_round_trips_through_nav2_and_a_png_floor_plan() {
    let dir = tempfile::tempdir().expect("temp dir");
    let first = dir.path().join("first");
    export(&[os("office"), os("--out"), first.as_os_str()]);
    let truth = ground_truth_grid(
        &load_scene(None)
            .expect("office")
            .build_world()
            .expect("office world"),
        None,
    );
    let (free, occupied, unknown) = truth.counts();
    assert!(
        free > 10_000 && occupied > 1_000 && unknown == 0,
        "{free} {occupied} {unknown}"
    );

    let yaml = std::fs::read_to_string(first.join("map.yaml")).expect("map.yaml");
    for key in [
        "image: map.pgm",
        "mode: trinary",
        "resolution: 0.05",
        "origin: [",
        "negate: 0",
        "occupied_thresh: 0.65",
        "free_thresh: 0.196",
    ] {
        assert!(yaml.contains(key), "the YAML has `{key}`:\n{yaml}");
    }
    let pgm = std::fs::read(first.join("map.pgm")).expect("map.pgm");
    assert!(pgm.starts_with(b"P5\n"), "a binary PGM");

    // As a Nav2Map scene: the same grid, and exporting it again gives the same bytes.
    let nav2_scene = write_scene(dir.path(), "nav2.ron", "Nav2Map(yaml: \"first/map.yaml\")");
    let imported = source_grid(&nav2_scene);
    assert_eq!(imported.geometry, truth.geometry, "same placement and size");
    assert!(
        imported.cells == truth.cells,
        "Nav2 import equals the ground truth cell for cell"
    );
    let second = dir.path().join("second");
    export(&[nav2_scene.as_os_str(), os("--out"), second.as_os_str()]);
    assert_eq!(
        std::fs::read(second.join("map.pgm")).expect("second pgm"),
        pgm,
        "export of the imported map is byte-identical"
    );
    assert_eq!(
        std::fs::read_to_string(second.join("map.yaml")).expect("second yaml"),
        yaml
    );

    // As a PNG floor plan (the PGM converted): the same grid.
    let png = dir.path().join("plan.png");
    image::load_from_memory(&pgm)
        .expect("the PGM decodes")
        .save(&png)
        .expect("write the PNG");
    let g = truth.geometry;
    let plan_scene = write_scene(
        dir.path(),
        "plan.ron",
        &format!(
            "FloorPlan(image: \"plan.png\", resolution_m: {}, origin: ({}, {}))",
            g.cell_m, g.origin_m.x, g.origin_m.y
        ),
    );
    let from_png = source_grid(&plan_scene);
    assert_eq!(from_png.geometry, truth.geometry);
    assert!(
        from_png.cells == truth.cells,
        "PNG import equals the ground truth cell for cell"
    );
}

#[test]
fn unknown_cells_survive_export_and_import() {
    // A Nav2 map with free, occupied and unknown cells: imported, then exported, it is unchanged
    // (205 reads back as unknown because the writer says free_thresh 0.196, not 0.25).
    let dir = tempfile::tempdir().expect("temp dir");
    let geometry = GridGeometry::new(Vec2::new(-2.0, -2.0), 0.1, 40, 30);
    let mut grid = OccupancyGrid::filled(geometry, Occupancy::Free);
    for x in 0..40 {
        grid.set(x, 0, Occupancy::Occupied);
        grid.set(x, 29, Occupancy::Unknown);
    }
    for y in 0..10 {
        grid.set(35, y, Occupancy::Unknown);
    }
    nav2::write_map(&grid, dir.path(), "src").expect("write");
    let scene = write_scene(dir.path(), "s.ron", "Nav2Map(yaml: \"src.yaml\")");
    assert_eq!(
        source_grid(&scene),
        grid,
        "import reads 254/0/205 as free/occupied/unknown"
    );
    let out = dir.path().join("out");
    export(&[scene.as_os_str(), os("--out"), out.as_os_str()]);
    assert_eq!(nav2::read_map(&out.join("map.yaml")).expect("read"), grid);
}

#[test]
fn a_runs_slam_map_exports_as_the_in_memory_grid() {
    let dir = tempfile::tempdir().expect("temp dir");
    let run_dir = dir.path().join("run");
    let loaded = load_scene(None).expect("office");
    let options = RunOptions {
        duration_secs: Some(3.0),
        ..RunOptions::default()
    };
    let report = execute_run(
        &loaded,
        &options,
        &run_dir,
        &RunConfig::default(),
        &ProgressBar::hidden(),
    )
    .expect("the run completes");
    let slam = report.slam_map.expect("an exploring run has a SLAM map");
    let (free, occupied, unknown) = slam.counts();
    assert!(
        free > 0 && occupied > 0 && unknown > 0,
        "{free} {occupied} {unknown}"
    );

    let out = dir.path().join("export");
    export(&[
        run_dir.as_os_str(),
        os("--out"),
        out.as_os_str(),
        os("--name"),
        os("slam"),
    ]);
    let back = nav2::read_map(&out.join("slam.yaml")).expect("read back");
    assert_eq!(back.geometry.width, slam.geometry.width);
    assert_eq!(back.geometry.height, slam.geometry.height);
    assert_eq!(back.geometry.cell_m, slam.geometry.cell_m);
    assert!(
        (back.geometry.origin_m - slam.geometry.origin_m).length() < 1e-6,
        "{:?} vs {:?}",
        back.geometry.origin_m,
        slam.geometry.origin_m
    );
    assert!(
        back.cells == slam.cells,
        "trinary cells, unknown included, read back unchanged"
    );
}

#[test]
fn a_failed_export_leaves_the_old_files_whole() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("out");
    std::fs::create_dir_all(out.join("map.pgm").join("blocker"))
        .expect("a folder where the PGM goes");
    std::fs::write(out.join("map.yaml"), "old").expect("an old YAML");
    let err = fails(&[
        os("map"),
        os("export"),
        os("office"),
        os("--out"),
        out.as_os_str(),
    ]);
    assert!(err.contains("map.pgm"), "{err}");
    assert_eq!(
        std::fs::read_to_string(out.join("map.yaml")).expect("yaml"),
        "old"
    );
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .expect("list")
        .map(|e| e.expect("entry").file_name().to_string_lossy().to_string())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(
        leftovers.is_empty(),
        "no temporary files left: {leftovers:?}"
    );
}

#[test]
fn bad_export_and_floor_plan_input_get_one_line() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("out");
    let err = fails(&[
        os("map"),
        os("export"),
        dir.path().as_os_str(),
        os("--out"),
        out.as_os_str(),
    ]);
    assert!(err.contains("not a run folder"), "{err}");
    let err = fails(&[
        os("map"),
        os("export"),
        os("office"),
        os("--resolution"),
        os("0"),
        os("--out"),
        out.as_os_str(),
    ]);
    assert!(err.contains("--resolution"), "{err}");

    let check = |scene: &Path| fails(&[os("scene"), os("check"), scene.as_os_str()]);
    let missing = write_scene(
        dir.path(),
        "missing.ron",
        "FloorPlan(image: \"nope.png\", resolution_m: 0.05)",
    );
    let err = check(&missing);
    assert!(
        err.contains("missing.ron:3:") && err.contains("nope.png"),
        "{err}"
    );
    std::fs::write(dir.path().join("junk.png"), b"not an image").expect("junk");
    let junk = write_scene(
        dir.path(),
        "junk.ron",
        "FloorPlan(image: \"junk.png\", resolution_m: 0.05)",
    );
    let err = check(&junk);
    assert!(
        err.contains("junk.ron:3:") && err.contains("decode"),
        "{err}"
    );
    let zero = write_scene(
        dir.path(),
        "zero.ron",
        "FloorPlan(image: \"junk.png\", resolution_m: 0)",
    );
    let err = check(&zero);
    assert!(
        err.contains("zero.ron:3:") && err.contains("resolution_m"),
        "{err}"
    );
}
