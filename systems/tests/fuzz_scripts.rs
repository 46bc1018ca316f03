//! Fuzzing the scene loader end to end (`build_simulation`: the world, the robots, the rhai
//! scripts compiled by `ScriptPlugin::compile`) and the scripts as they run: generated scripts,
//! mutations of real ones, and mutations of the shipped scenes. Properties: no panic, no hang,
//! no allocation above `MAX_ALLOCATION_BYTES`, and every error names the file, and the line for a
//! script error (at compile time or while running).
//!
//! `cargo test --release -p rove_systems --test fuzz_scripts -- --nocapture` prints the counts;
//! `PROPTEST_CASES=N` changes them (see the README's "Fuzzing").

#[path = "../../engine/tests/fuzz_common/mod.rs"]
mod fuzz_common;

use fuzz_common::*;
use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::TestCaseError;
use rove_engine::scene::{LoadedScene, SceneError};
use rove_systems::script::system::ScriptState;
use rove_systems::setup::{RunOptions, build_simulation};
use std::path::Path;

/// Default inputs per property: building a simulation costs about a millisecond, running the
/// scripts a few more (an endless loop runs to the operation limit).
const CASES: u32 = 300;

/// Ticks run after a successful build, so the scripts run (the events fire at 0 s).
const TICKS: u32 = 3;

/// A small run: one room, a door, an obstacle, one robot with a few beams, no SLAM.
fn scene_with_events(events: &str) -> String {
    format!(
        r#"Scene(
    name: "fuzz",
    duration_secs: 10.0,
    dt_secs: 0.25,
    behaviour: Idle,
    slam: (enabled: false),
    world: Geometry(walls: [Polyline(points: [(-5, -5), (5, -5), (5, 5), (-5, 5)], closed: true)]),
    robots: [Robot(name: "husky", start: (x: 0, y: 0), lidar: (beams: 8, range_max_m: 5.0))],
    doors: [Door(name: "d", walls: [Segment((2, -5), (2, -4))])],
    obstacles: [Obstacle(name: "o", shape: Box((0.5, 0.5)), pose: (x: 3, y: 3))],
    events: [
{events}
    ],
)
"#
    )
}

fn number() -> impl Strategy<Value = String> {
    prop_oneof![4 => (-6.0f64..6.0).prop_map(|v| format!("{v:.2}")), 1 => (0i64..20).prop_map(|v| v.to_string()), 2 => awkward_number()]
}

/// A coordinate far outside the 10 m room but within the scene's coordinate limit.
fn far() -> impl Strategy<Value = String> {
    prop::sample::select(vec!["99999.0", "-99999.0", "40000", "3.0", "-3.0"])
        .prop_map(str::to_string)
}

fn statement() -> impl Strategy<Value = String> {
    let n = number;
    prop_oneof![
        (n(), n()).prop_map(|(x, y)| format!("goal(\"husky\", {x}, {y});")),
        (n(), n(), n()).prop_map(|(x, y, t)| format!("move_obstacle(\"o\", {x}, {y}, {t});")),
        (far(), far()).prop_map(|(x, y)| format!("move_obstacle(\"o\", {x}, {y}, 0);")),
        (n(), n()).prop_map(|(x, y)| format!("waypoints(\"husky\", [[{x}, {y}], [1.0, 1.0]]);")),
        (
            prop::sample::select(vec!["b", "c2", "husky", "", "bad name"]),
            n(),
            n()
        )
            .prop_map(|(name, x, y)| format!("spawn_robot(\"husky\", \"{name}\", {x}, {y}, 0);")),
        n().prop_map(|v| format!("set_max_speed(\"husky\", {v});")),
        n().prop_map(|v| format!("set_inflation({v});")),
        n().prop_map(|v| format!("set_stop_at_coverage({v});")),
        n().prop_map(|v| format!("let x = {v} / {v}; x")),
        n().prop_map(|v| format!("state.k = (state.k ?? 0) + {v};")),
        n().prop_map(|v| format!("robots.husky.x > {v}")),
        n().prop_map(|v| format!("let a = []; for i in 0..{v} {{ a.push(i); }}")),
        (1usize..300).prop_map(|d| format!("{}1{}", "(".repeat(d), ")".repeat(d))),
        (1usize..100).prop_map(|d| format!("{}{}", "{".repeat(d), "}".repeat(d))),
        prop::sample::select(vec![
            "open_door(\"d\");",
            "close_door(\"d\");",
            "open_door(\"nope\");",
            "remove_robot(\"husky\");",
            "end(\"done\");",
            "end(\"\");",
            "loop { }",
            "while true { let y = 1; }",
            "let s = \"ab\"; loop { s += s; }",
            "let a = [1]; loop { a += a; }",
            "fn f(x) { f(x + 1) } f(1);",
            "let m = #{}; for i in 0..100000 { m[`k${i}`] = i; }",
            "time > 0.1",
            "tick == 1",
            "coverage >= 0.0",
            "robots.values().some(|r| r.blocked_secs >= 1.0)",
            "robots.nobody.x",
            "state",
            "true",
            "false",
            "42",
            "\"text\"",
            "[1, 2][5]",
            "1 / 0",
            "2 ** 62 * 4",
            "let x = ;",
            "}{",
            "if true {",
            "import \"x\";",
            "eval(\"1\")",
            "\u{0}",
        ])
        .prop_map(str::to_string),
    ]
}

fn script() -> impl Strategy<Value = String> {
    (prop::collection::vec(statement(), 1..6), any::<bool>())
        .prop_map(|(s, lines)| s.join(if lines { "\n" } else { " " }))
}

/// Where a generated script goes: inline in the scene (a raw string) or in a file beside it.
#[derive(Clone, Debug)]
enum Placed {
    Inline(String),
    File(Vec<u8>),
}

fn placed(script: impl Strategy<Value = Vec<u8>>) -> impl Strategy<Value = Placed> {
    (script, any::<bool>()).prop_map(|(bytes, file)| {
        if file {
            Placed::File(bytes)
        } else {
            Placed::Inline(String::from_utf8_lossy(&bytes).into_owned())
        }
    })
}

/// One event: a trigger (time or a condition script) and an action script.
fn events<S: Strategy<Value = Vec<u8>>>(
    script: impl Fn() -> S,
) -> impl Strategy<Value = Vec<(u8, Placed, Placed, bool)>> {
    prop::collection::vec(
        (0u8..3, placed(script()), placed(script()), any::<bool>()),
        1..3,
    )
}

/// Writes the scene and its script files into `dir`; returns the scene's path.
fn write_scene(dir: &Path, events: &[(u8, Placed, Placed, bool)]) -> std::path::PathBuf {
    let mut text = Vec::new();
    let mut files = 0;
    let place = |p: &Placed, files: &mut usize| match p {
        Placed::Inline(s) => format!("Script(r#\"{s}\"#)"),
        Placed::File(bytes) => {
            *files += 1;
            let name = format!("s{files}.rhai");
            std::fs::write(dir.join(&name), bytes).expect("the temp dir is writable");
            format!("ScriptFile(\"{name}\")")
        }
    };
    for (i, (trigger, condition, action, repeat)) in events.iter().enumerate() {
        let when = match trigger {
            0 => "At(0.0)".to_string(),
            1 => "Every(0.25)".to_string(),
            _ => place(condition, &mut files),
        };
        let then = place(action, &mut files);
        text.push(format!(
            "        Event(name: \"e{i}\", when: {when}, then: [{then}], repeat: {repeat}),"
        ));
    }
    let path = dir.join("fuzz.ron");
    std::fs::write(&path, scene_with_events(&text.join("\n"))).expect("the temp dir is writable");
    path
}

/// Checks an error that names `file`: its message shows `file:LINE`.
fn check_script_error(message: &str, file: &Path) -> Result<Outcome, TestCaseError> {
    check_error(message, file, true)
}

/// Loads the scene at `path`, builds its simulation and runs `ticks` ticks; checks every error.
fn load_build_run(path: &Path, ticks: u32) -> Result<Outcome, TestCaseError> {
    let bytes = std::fs::read(path).expect("the scene was just written");
    load_build_run_text(path, &bytes, ticks)
}

/// [`load_build_run`] of scene text that claims to come from `path`.
fn load_build_run_text(path: &Path, bytes: &[u8], ticks: u32) -> Result<Outcome, TestCaseError> {
    let text = String::from_utf8_lossy(bytes).into_owned();
    let loaded = match LoadedScene::from_text(path, text) {
        Ok(loaded) => loaded,
        Err(e) => {
            let needs_line = matches!(e, SceneError::Parse { .. });
            return check_error(&e.to_string(), path, needs_line);
        }
    };
    let mut run = match build_simulation(&loaded, &RunOptions::default()) {
        Ok(run) => run,
        Err(e) => {
            let message = e.to_string();
            return match &e {
                // A script's syntax error names the script's file (the scene for inline ones).
                SceneError::Invalid {
                    path: file,
                    line,
                    message: m,
                } if m.starts_with("script:") => {
                    prop_assert!(line.is_some(), "a script error without a line: {}", message);
                    check_script_error(&message, file)
                }
                _ => check_error(&message, path, false),
            };
        }
    };
    for _ in 0..ticks {
        if run.is_finished() {
            break;
        }
        run.sim.step();
    }
    if let Some(err) = run
        .sim
        .world
        .get_resource::<ScriptState>()
        .and_then(|s| s.error.clone())
    {
        return check_script_error(&err.to_string(), &err.file);
    }
    Ok(Outcome::Ok)
}

#[test]
fn scripts_generated() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let script = || {
        (script(), mutations(2), prop::bool::weighted(0.3)).prop_map(|(s, m, mutate)| {
            if mutate {
                apply(s.as_bytes(), &m)
            } else {
                s.into_bytes()
            }
        })
    };
    fuzz("scripts_generated", CASES, events(script), |events| {
        let path = write_scene(dir.path(), &events);
        load_build_run(&path, TICKS)
    });
}

/// Real scripts: the shipped patrol (it drives "husky"), the stuck condition of office_team_95,
/// and a few that use every action.
fn script_seeds() -> Vec<Vec<u8>> {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/scripts/patrol.rhai");
    vec![
        std::fs::read(shipped).expect("the shipped patrol script"),
        b"// Any robot blocked for 20 s in a row ends the experiment.\nrobots.values().some(|r| r.blocked_secs >= 20.0)\n".to_vec(),
        b"if time > 0.1 {\n    open_door(\"d\");\n    move_obstacle(\"o\", 3.5, 3.0, 45.0);\n}\nlet i = state.i ?? 0;\nstate.i = i + 1;\ngoal(\"husky\", 1.0 * i, 0.5);\n".to_vec(),
        b"spawn_robot(\"husky\", \"second\", -3.0, -3.0, 90.0);\nwaypoints(\"husky\", [[1.0, 1.0], [2.0, -1.0]]);\nset_max_speed(\"husky\", 0.5);\nset_inflation(0.2);\nset_stop_at_coverage(0.9);\n".to_vec(),
    ]
}

#[test]
fn scripts_mutated() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let seeds = std::sync::Arc::new(script_seeds());
    let script = || {
        let seeds = seeds.clone();
        (any::<Index>(), mutations(5)).prop_map(move |(seed, m)| apply(pick(&seeds, &seed), &m))
    };
    fuzz("scripts_mutated", CASES, events(script), |events| {
        let path = write_scene(dir.path(), &events);
        load_build_run(&path, TICKS)
    });
}

#[test]
fn shipped_scenes_mutated_build() {
    // The 1000- and 10,000-robot caves take seconds to place their crowds; the 100-robot cave
    // stands for them.
    let seeds: Vec<_> = shipped_scenes()
        .into_iter()
        .filter(|(p, _)| !p.to_string_lossy().contains("stage_cave_"))
        .collect();
    fuzz(
        "shipped_scenes_mutated_build",
        CASES,
        (any::<Index>(), mutations(6)),
        |(seed, m)| {
            // Under the original's path, so its relative paths (maps, scripts) still resolve.
            let (path, text) = pick(&seeds, &seed);
            load_build_run_text(path, &apply(text, &m), 0)
        },
    );
}
