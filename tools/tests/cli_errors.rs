//! Bad input gets one clear line naming the file, the line:column where there is one, and the
//! fix, and a non-zero exit; never a panic.

use std::path::{Path, PathBuf};
use std::process::Command;

fn rove() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rove"))
}

fn write_scene(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write the scene");
    path
}

const GOOD: &str = r#"Scene(
    name: "box",
    duration_secs: 1.0,
    world: Geometry(walls: [Polyline(points: [(-3, -3), (3, -3), (3, 3), (-3, 3)], closed: true)]),
    robots: [Robot(name: "a", start: (x: 0, y: 0))],
)
"#;

/// `rove scene check` of the scene file at `path`.
fn scene_check(path: &Path) -> std::process::Output {
    rove()
        .args(["scene", "check"])
        .arg(path)
        .output()
        .expect("rove runs")
}

/// Runs `rove scene check` on `text` and returns stderr, asserting a clean failure.
fn check_fails(text: &str) -> String {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = write_scene(dir.path(), "bad.ron", text);
    let out = scene_check(&path);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "a bad scene must fail: {stderr}");
    assert!(!stderr.contains("panicked"), "no panic: {stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    assert!(stderr.contains("bad.ron"), "names the file: {stderr}");
    stderr
}

#[test]
fn good_scene_passes() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = write_scene(dir.path(), "good.ron", GOOD);
    let out = scene_check(&path);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn syntax_error_names_line_and_column() {
    let err = check_fails(&GOOD.replace("duration_secs: 1.0,", "duration_secs: 1.0,,"));
    assert!(err.contains("bad.ron:3:"), "line 3: {err}");
}

#[test]
fn unknown_field_is_an_error() {
    let err = check_fails(&GOOD.replace("duration_secs: 1.0,", "duration_sec: 1.0,"));
    assert!(
        err.contains("bad.ron:3:") && err.contains("duration_sec"),
        "{err}"
    );
}

#[test]
fn robot_inside_a_wall_is_an_error() {
    let err = check_fails(&GOOD.replace("start: (x: 0, y: 0)", "start: (x: 2.9, y: 0)"));
    assert!(
        err.contains("bad.ron:5:") && err.contains("move its start"),
        "{err}"
    );
}

#[test]
fn zero_beams_is_an_error() {
    let err = check_fails(&GOOD.replace(
        "start: (x: 0, y: 0)",
        "start: (x: 0, y: 0), lidar: (beams: 0)",
    ));
    assert!(
        err.contains("beams") && err.contains("at least one"),
        "{err}"
    );
}

#[test]
fn negative_range_is_an_error() {
    let err = check_fails(&GOOD.replace(
        "start: (x: 0, y: 0)",
        "start: (x: 0, y: 0), lidar: (range_max_m: -5)",
    ));
    assert!(err.contains("range_max_m"), "{err}");
}

#[test]
fn missing_map_image_is_an_error() {
    let dir = tempfile::tempdir().expect("temp dir");
    std::fs::write(
        dir.path().join("m.yaml"),
        "image: missing.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n",
    )
    .expect("yaml");
    let path = write_scene(
        dir.path(),
        "bad.ron",
        r#"Scene(name: "m", world: Nav2Map(yaml: "m.yaml"), robots: [Robot(name: "a", start: (x: 1, y: 1))])"#,
    );
    let out = rove()
        .args(["scene", "check"])
        .arg(&path)
        .output()
        .expect("rove runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("bad.ron") && stderr.contains("missing.pgm"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"));
}

#[test]
fn missing_scene_file_is_an_error() {
    let out = rove()
        .args(["run", "/nonexistent/scene.ron"])
        .output()
        .expect("rove runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("/nonexistent/scene.ron"), "{stderr}");
}

#[test]
fn every_shipped_scene_passes_check() {
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/explore-bench");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&scenes)
        .expect("scenes/ exists")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    files.sort();
    assert!(files.len() >= 9, "the shipped scenes: {files:?}");
    for file in files {
        let text = std::fs::read_to_string(&file).expect("read");
        if text.contains("shared/data") && !shared.exists() {
            eprintln!("skipping {}: ../shared/data is absent", file.display());
            continue;
        }
        let out = rove()
            .args(["scene", "check"])
            .arg(&file)
            .output()
            .expect("rove runs");
        assert!(
            out.status.success(),
            "{}: {}",
            file.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

/// GOOD with `extra` (doors, events) after the robots, on line 6 onwards.
fn with_timeline(extra: &str) -> String {
    GOOD.replace(
        "robots: [Robot(name: \"a\", start: (x: 0, y: 0))],\n",
        &format!("robots: [Robot(name: \"a\", start: (x: 0, y: 0))],\n{extra}"),
    )
}

#[test]
fn a_script_syntax_error_names_the_scene_line() {
    let err = check_fails(&with_timeline(
        "    events: [\n        Event(when: At(0.5), then: [Script(r#\"\n            let x = 1;\n            open_door(\"d\" +;\n        \"#)]),\n    ],\n",
    ));
    assert!(
        err.contains("bad.ron:9:"),
        "the script's line 3 is the scene's line 9: {err}"
    );
    assert!(err.contains("syntax"), "{err}");
}

#[test]
fn a_script_file_syntax_error_names_the_script_file_and_line() {
    let dir = tempfile::tempdir().expect("temp dir");
    std::fs::write(dir.path().join("act.rhai"), "let a = 1;\nlet b = ;\n").expect("script");
    let path = write_scene(
        dir.path(),
        "bad.ron",
        &with_timeline("    events: [Event(when: At(1), then: [ScriptFile(\"act.rhai\")])],\n"),
    );
    let out = rove()
        .args(["scene", "check"])
        .arg(&path)
        .output()
        .expect("rove runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("act.rhai:2:"), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
}

#[test]
fn an_unknown_door_in_an_event_is_an_error_at_its_line() {
    let err = check_fails(&with_timeline(
        "    doors: [Door(name: \"d1\", walls: [Segment((1, -3), (1, 3))], open: true)],\n    events: [\n        Event(when: At(1), then: [OpenDoor(\"d2\")]),\n    ],\n",
    ));
    assert!(
        err.contains("bad.ron:8:") && err.contains("no door named \"d2\""),
        "{err}"
    );
}

#[test]
fn a_bad_trigger_value_is_an_error_at_its_line() {
    let err = check_fails(&with_timeline(
        "    events: [\n        Event(when: Coverage(1.5), then: [End(\"done\")]),\n    ],\n",
    ));
    assert!(
        err.contains("bad.ron:7:") && err.contains("Coverage"),
        "{err}"
    );
}

#[test]
fn an_endless_script_loop_fails_the_run_naming_the_line() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = write_scene(
        dir.path(),
        "bad.ron",
        &with_timeline("    events: [Event(when: At(0.1), then: [Script(\"loop { }\")])],\n"),
    );
    let out = rove()
        .args(["run", "--quiet", "--no-record", "--out"])
        .arg(dir.path().join("out"))
        .arg(&path)
        .output()
        .expect("rove runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("bad.ron:6:") && stderr.contains("Too many operations"),
        "{stderr}"
    );
    let metrics = std::fs::read_to_string(dir.path().join("out/metrics.json")).expect("metrics");
    assert!(metrics.contains("script error"), "{metrics}");
}

#[test]
fn an_event_may_name_a_robot_that_only_robots_n_adds() {
    let dir = tempfile::tempdir().expect("temp dir");
    let text = with_timeline(
        "    events: [\n        Event(when: At(0.1), then: [Goal(robot: \"robot2\", x: 1, y: 1)]),\n    ],\n",
    );
    let path = write_scene(dir.path(), "team.ron", &text);
    let check = scene_check(&path);
    assert!(
        check.status.success(),
        "robot2 exists with --robots 3: {}",
        String::from_utf8_lossy(&check.stderr)
    );
    let run = |robots: &str| {
        rove()
            .args([
                "run",
                "--quiet",
                "--no-record",
                "--duration",
                "0.2",
                "--robots",
                robots,
            ])
            .arg("--out")
            .arg(dir.path().join(format!("out{robots}")))
            .arg(&path)
            .output()
            .expect("rove runs")
    };
    let ok = run("3");
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let short = run("2");
    let stderr = String::from_utf8_lossy(&short.stderr);
    assert!(
        !short.status.success(),
        "two robots have no robot2: {stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    assert!(
        stderr.contains("team.ron:7:") && stderr.contains("--robots 3 or more"),
        "names the event's line and the fix: {stderr}"
    );
    assert!(
        !dir.path().join("out2/metrics.json").exists(),
        "a refused run writes nothing"
    );
    // Any other unknown name is still refused by the check.
    let err = check_fails(&text.replace("robot2", "robo2"));
    assert!(err.contains("no robot named \"robo2\""), "{err}");
}
