//! The same scene and seed give bit-identical trajectory files whatever the thread count.

use std::process::Command;

fn run_with_threads(threads: &str, out: &std::path::Path) -> Vec<u8> {
    let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/office_team.ron");
    let status = Command::new(env!("CARGO_BIN_EXE_rove"))
        .env("RAYON_NUM_THREADS", threads)
        .args(["run", "--quiet", "--duration", "8", "--out"])
        .arg(out)
        .arg(&scene)
        .status()
        .expect("rove runs");
    assert!(status.success(), "rove run with {threads} threads");
    std::fs::read(out.join("traj.csv")).expect("traj.csv written")
}

#[test]
fn trajectories_are_identical_with_one_and_two_threads() {
    let dir = tempfile::tempdir().expect("temp dir");
    let one = run_with_threads("1", &dir.path().join("t1"));
    let two = run_with_threads("2", &dir.path().join("t2"));
    assert!(
        one.len() > 1000,
        "a real trajectory was written ({} bytes)",
        one.len()
    );
    assert!(
        one == two,
        "traj.csv differs between RAYON_NUM_THREADS=1 and 2"
    );
}

/// A scripted scene: a door opens at 2 s, a second robot joins at 3 s, a rhai script gives
/// the first a goal at 4 s.
const SCRIPTED: &str = r#"Scene(
    name: "scripted",
    duration_secs: 6.0,
    world: Geometry(walls: [
        Polyline(points: [(-5, -3), (5, -3), (5, 3), (-5, 3)], closed: true),
        Segment((1, -3), (1, -0.6)),
        Segment((1, 0.6), (1, 3)),
    ]),
    doors: [Door(name: "d", walls: [Segment((1, -0.6), (1, 0.6))])],
    robots: [Robot(name: "a", start: (x: -2, y: 0))],
    events: [
        Event(when: At(2.0), then: [OpenDoor("d")]),
        Event(when: At(3.0), then: [Spawn(Robot(name: "b", start: (x: -3.5, y: 1.5)))]),
        Event(when: Script("time >= 4.0"), then: [Script("goal(\"a\", robots.a.x + 1, 0)")]),
    ],
)"#;

#[test]
fn a_scripted_scene_gives_identical_trajectories_with_one_and_two_threads() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scene = dir.path().join("scripted.ron");
    std::fs::write(&scene, SCRIPTED).expect("write the scene");
    let run = |threads: &str| {
        let out = dir.path().join(format!("t{threads}"));
        let status = Command::new(env!("CARGO_BIN_EXE_rove"))
            .env("RAYON_NUM_THREADS", threads)
            .args(["run", "--quiet", "--out"])
            .arg(&out)
            .arg(&scene)
            .status()
            .expect("rove runs");
        assert!(status.success(), "rove run with {threads} threads");
        (
            std::fs::read(out.join("traj.csv")).expect("traj.csv written"),
            std::fs::read(out.join("run.mcap")).expect("run.mcap written"),
        )
    };
    let (one, mcap_one) = run("1");
    let (two, mcap_two) = run("2");
    let text = String::from_utf8_lossy(&one);
    assert!(
        text.contains(",b,"),
        "the spawned robot has trajectory rows"
    );
    assert!(
        one == two,
        "traj.csv differs between RAYON_NUM_THREADS=1 and 2"
    );
    assert!(
        mcap_one == mcap_two,
        "run.mcap differs between RAYON_NUM_THREADS=1 and 2"
    );
}
