//! Determinism where the per-robot passes split across threads: 256 robots exploring Stage's
//! cave as one team, with SLAM, scripted events and both recorders, give byte-identical
//! `traj.csv` and `run.mcap` on 1, 2, 3 and 8 threads (8 oversubscribes the 2-core CI machine,
//! which is the point: rayon then splits every pass differently).
//!
//! CI runs the first `ROVE_SWARM_SECS` simulated seconds (default 10); the full minute of the
//! scene is `ROVE_SWARM_SECS=60 cargo test --release --test swarm_determinism`.

use std::path::{Path, PathBuf};
use std::process::Command;

fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/cave_swarm.ron")
}

/// `rove run` of the swarm on `threads` threads into `out`.
fn run(threads: usize, secs: &str, out: &Path) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_rove"));
    command
        .env("RAYON_NUM_THREADS", threads.to_string())
        .args(["run", "--quiet", "--duration", secs, "--out"])
        .arg(out)
        .arg(scene());
    command
}

#[test]
fn a_swarm_of_256_explorers_gives_the_same_run_on_1_2_3_and_8_threads() {
    let bitmap =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/stage/cave_filled.png");
    if !bitmap.exists() {
        println!("skipped: {} is absent", bitmap.display());
        return;
    }
    let secs = std::env::var("ROVE_SWARM_SECS").unwrap_or_else(|_| "10".into());
    let dir = tempfile::tempdir().expect("a temporary folder");
    let outs: Vec<(usize, PathBuf)> = [1, 2, 3, 8]
        .into_iter()
        .map(|t| (t, dir.path().join(format!("t{t}"))))
        .collect();
    // Two runs at a time (the machine has two cores; each run is deterministic on its own).
    for pair in outs.chunks(2) {
        let mut children: Vec<_> = pair
            .iter()
            .map(|(t, out)| (*t, run(*t, &secs, out).spawn().expect("rove runs")))
            .collect();
        for (t, child) in &mut children {
            let status = child.wait().expect("rove ran");
            assert!(status.success(), "rove run on {t} threads failed");
        }
    }
    let read = |out: &Path, file: &str| {
        std::fs::read(out.join(file)).unwrap_or_else(|e| panic!("{}/{file}: {e}", out.display()))
    };
    let (_, first) = &outs[0];
    let metrics: serde_json::Value =
        serde_json::from_slice(&read(first, "metrics.json")).expect("metrics.json");
    // What the run exercised: the whole swarm, exploring with SLAM, and the timeline.
    assert_eq!(metrics["robots"], 256, "{metrics}");
    let goals = metrics["goals_chosen"].as_u64().unwrap_or(0);
    assert!(goals > 256, "the team chose {goals} goals");
    assert!(
        metrics["slam_error"]["map_recall"].as_f64().unwrap_or(0.0) > 0.5,
        "SLAM mapped the cave: {}",
        metrics["slam_error"]
    );
    let fired = metrics["events_fired"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    let secs: f64 = secs.parse().expect("ROVE_SWARM_SECS is a number");
    if secs > 20.0 {
        assert!(
            fired.iter().any(|e| e["event"] == "push_crate"),
            "the crate was pushed at 20 s: {fired:?}"
        );
    }
    let traj = read(first, "traj.csv");
    let mcap = read(first, "run.mcap");
    assert!(
        mcap.len() > 1_000_000,
        "a real recording ({} bytes)",
        mcap.len()
    );
    for (threads, out) in &outs[1..] {
        assert!(
            read(out, "traj.csv") == traj,
            "traj.csv differs between 1 and {threads} threads"
        );
        assert!(
            read(out, "run.mcap") == mcap,
            "run.mcap differs between 1 and {threads} threads"
        );
    }
}
