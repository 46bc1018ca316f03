//! `rove sweep`: a tiny sweep (2 seeds x robots 1,2, 5 s on the embedded office) writes one
//! folder per run and a summary of every completed run; a re-run skips complete runs; two
//! shards together give what one unsharded sweep gives; --jobs 1 and 2 give identical results;
//! bad input gets one line and a non-zero exit.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

const FOLDERS: [&str; 4] = ["r1-s1", "r1-s2", "r2-s1", "r2-s2"];

/// `rove sweep --seeds 1..2 --robots 1,2 --duration 5 --out OUT EXTRA...`.
fn sweep_command(out: &Path, extra: &[&str]) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_rove"));
    command
        .args([
            "sweep",
            "--seeds",
            "1..2",
            "--robots",
            "1,2",
            "--duration",
            "5",
            "--out",
        ])
        .arg(out)
        .args(extra);
    command
}

/// Runs [`sweep_command`]; returns stdout.
fn sweep(out: &Path, extra: &[&str]) -> String {
    let output = sweep_command(out, extra).output().expect("rove runs");
    let stdout = String::from_utf8_lossy(&output.stdout).to_string();
    assert!(
        output.status.success(),
        "rove sweep {extra:?} failed: {stdout}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    stdout
}

/// Every run folder's metrics.json without the wall-clock fields, and its traj.csv.
fn results(out: &Path) -> BTreeMap<String, (serde_json::Value, String)> {
    let mut map = BTreeMap::new();
    for entry in std::fs::read_dir(out).expect("the sweep folder") {
        let path = entry.expect("entry").path();
        if !path.is_dir() {
            continue;
        }
        let text = std::fs::read_to_string(path.join("metrics.json")).expect("metrics.json");
        let mut metrics: serde_json::Value = serde_json::from_str(&text).expect("parses");
        let object = metrics.as_object_mut().expect("an object");
        object.remove("wall_secs");
        object.remove("real_time_factor");
        let traj = std::fs::read_to_string(path.join("traj.csv")).expect("traj.csv");
        let name = path
            .file_name()
            .expect("a name")
            .to_string_lossy()
            .to_string();
        map.insert(name, (metrics, traj));
    }
    map
}

/// The summary.csv rows without the wall-clock column.
fn summary_rows(out: &Path) -> Vec<String> {
    let csv = std::fs::read_to_string(out.join("summary.csv")).expect("summary.csv");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let wall = header
        .iter()
        .position(|h| *h == "wall_secs")
        .expect("a wall_secs column");
    lines
        .map(|l| {
            let mut cells: Vec<&str> = l.split(',').collect();
            cells.remove(wall);
            cells.join(",")
        })
        .collect()
}

#[test]
fn tiny_sweep_writes_every_run_then_skips_them_and_jobs_do_not_matter() {
    let dir = tempfile::tempdir().expect("temp dir");
    let two = dir.path().join("jobs2");
    let printed = sweep(&two, &["--jobs", "2"]);
    assert!(printed.contains("ran 4"), "{printed}");
    for folder in FOLDERS {
        for file in ["metrics.json", "traj.csv", "coverage.png", "slam_map.yaml"] {
            assert!(
                two.join(folder).join(file).exists(),
                "{folder}/{file} written"
            );
        }
        assert!(
            !two.join(folder).join("run.mcap").exists(),
            "no recording unless --record"
        );
    }
    let rows = summary_rows(&two);
    assert_eq!(rows.len(), 4, "{rows:?}");
    // run, scene, strategy (the scene's own), seed, robots.
    assert!(
        rows[0].starts_with("r1-s1,office,hungarian,1,1,"),
        "sorted by robots then seed: {rows:?}"
    );
    assert!(
        rows[3].starts_with("r2-s2,office,hungarian,2,2,"),
        "{rows:?}"
    );
    // The statistics across seeds: one row per robot count, over its two seeds.
    let aggregate = std::fs::read_to_string(two.join("aggregate.csv")).expect("aggregate.csv");
    let lines: Vec<&str> = aggregate.lines().collect();
    assert_eq!(lines.len(), 3, "{aggregate}");
    assert!(
        lines[1].starts_with("office,hungarian,1,2,")
            && lines[2].starts_with("office,hungarian,2,2,"),
        "{aggregate}"
    );
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(two.join("summary.json")).expect("summary.json"),
    )
    .expect("parses");
    let first = &json.as_array().expect("an array of rows")[0];
    for key in [
        "scene",
        "strategy",
        "wall_contacts",
        "robot_contacts",
        "overlap",
        "seed",
        "robots",
        "t90_secs",
        "t99_secs",
        "coverage",
        "distance_total_m",
        "slam_translation_rmse_m",
        "slam_rotation_rmse_deg",
        "wall_secs",
        "outcome",
    ] {
        assert!(
            first.get(key).is_some(),
            "summary.json rows have {key}: {first}"
        );
    }

    // A re-run finds every run complete and touches none of them.
    let mtime = |folder: &str| {
        std::fs::metadata(two.join(folder).join("metrics.json"))
            .and_then(|m| m.modified())
            .expect("mtime")
    };
    let before: Vec<_> = FOLDERS.iter().map(|f| mtime(f)).collect();
    let printed = sweep(&two, &["--jobs", "2"]);
    assert!(printed.contains("ran 0, skipped 4"), "{printed}");
    let after: Vec<_> = FOLDERS.iter().map(|f| mtime(f)).collect();
    assert_eq!(before, after, "complete runs are not redone");

    // A sweep with another duration limit does not take these runs for its own.
    let output = Command::new(env!("CARGO_BIN_EXE_rove"))
        .args([
            "sweep",
            "--seeds",
            "1..2",
            "--robots",
            "1,2",
            "--duration",
            "6",
        ])
        .arg("--out")
        .arg(&two)
        .output()
        .expect("rove runs");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success(),
        "another duration must not be skipped"
    );
    assert!(
        stderr.contains("r1-s1") && stderr.contains("5 s limit, not 6 s"),
        "{stderr}"
    );
    assert_eq!(
        before,
        FOLDERS.iter().map(|f| mtime(f)).collect::<Vec<_>>(),
        "and leaves them alone"
    );

    // A run without metrics.json (killed) is redone; the others are still skipped.
    std::fs::remove_file(two.join("r2-s1/metrics.json")).expect("remove");
    let printed = sweep(&two, &["--jobs", "2"]);
    assert!(printed.contains("ran 1, skipped 3"), "{printed}");

    // One job at a time gives the same results (wall-clock time aside).
    let one = dir.path().join("jobs1");
    sweep(&one, &["--jobs", "1"]);
    let (a, b) = (results(&one), results(&two));
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        FOLDERS.iter().collect::<Vec<_>>()
    );
    for (name, (metrics, traj)) in &a {
        let (other_metrics, other_traj) = &b[name];
        assert_eq!(
            metrics, other_metrics,
            "{name}: metrics.json differ between --jobs 1 and 2"
        );
        assert!(
            traj == other_traj,
            "{name}: traj.csv differs between --jobs 1 and 2"
        );
    }
}

#[test]
fn two_shards_together_equal_one_unsharded_sweep() {
    let dir = tempfile::tempdir().expect("temp dir");
    let whole = dir.path().join("whole");
    sweep(&whole, &[]);
    let sharded = dir.path().join("sharded");
    let printed = sweep(&sharded, &["--shard", "0/2"]);
    assert!(
        printed.contains("shard 0/2 of 4 runs") && printed.contains("ran 2"),
        "{printed}"
    );
    assert_eq!(
        summary_rows(&sharded).len(),
        2,
        "the summary covers the runs done so far"
    );
    sweep(&sharded, &["--shard", "1/2"]);
    assert_eq!(
        summary_rows(&sharded),
        summary_rows(&whole),
        "after both shards the summary covers every run in the folder"
    );
    assert_eq!(results(&sharded), results(&whole));
}

#[test]
fn bad_sweep_input_gets_one_line() {
    let dir = tempfile::tempdir().expect("temp dir");
    for (args, needle) in [
        (vec!["--seeds", "5..1"], "5..1"),
        (vec!["--seeds", "1..x"], "`x`"),
        (vec!["--seeds", "1,,2"], "empty item"),
        (vec!["--seeds", "1", "--robots", "0"], "at least 1"),
        (vec!["--seeds", "1", "--robots", "two"], "--robots"),
        (vec!["--seeds", "1", "--shard", "3/2"], "--shard 3/2"),
        (vec!["--seeds", "1", "--shard", "1"], "INDEX/COUNT"),
        (vec!["--seeds", "1", "--shard", "0/0"], "at least 1"),
        (vec!["--seeds", "1", "--jobs", "0"], "--jobs"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_rove"))
            .arg("sweep")
            .args(&args)
            .arg("--out")
            .arg(dir.path().join("out"))
            .output()
            .expect("rove runs");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} must fail");
        assert_eq!(
            stderr.trim().lines().count(),
            1,
            "{args:?}: one line: {stderr}"
        );
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    assert!(!dir.path().join("out").exists(), "bad input writes nothing");
}

/// A sweep killed with SIGKILL at arbitrary moments, several times over, then run to the end:
/// every run is complete and the results, summary (but its wall-clock column) and aggregate
/// are those of a sweep never interrupted. The kill times are a fixed pseudo-random sequence
/// (the same every test run), spread from just after the start to 60% of a sweep's length.
#[test]
fn a_sweep_killed_at_random_moments_resumes_to_the_same_results() {
    let dir = tempfile::tempdir().expect("temp dir");
    let whole = dir.path().join("whole");
    let killed = dir.path().join("killed");
    let started = std::time::Instant::now();
    sweep(&whole, &["--jobs", "2"]);
    let sweep_secs = started.elapsed().as_secs_f64();
    let mut state: u64 = 0x2545_f491_4f6c_dd1d;
    let mut kills = 0;
    for _ in 0..6 {
        // xorshift64: a delay from 2% to 60% of the uninterrupted sweep's wall time.
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let fraction = 0.02 + 0.58 * (state % 1000) as f64 / 1000.0;
        let mut child = sweep_command(&killed, &["--jobs", "2", "--quiet"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("rove runs");
        std::thread::sleep(std::time::Duration::from_secs_f64(fraction * sweep_secs));
        if child.try_wait().expect("polls").is_none() {
            child.kill().expect("SIGKILL");
            kills += 1;
        } else {
            // It finished before the kill (this machine was faster than when it timed the
            // whole sweep): start over, so that the next kills land in a sweep with work left.
            std::fs::remove_dir_all(&killed).expect("removes the finished sweep");
        }
        child.wait().expect("reaped");
    }
    assert!(
        kills >= 3,
        "only {kills} of 6 sweeps were still running when killed"
    );
    sweep(&killed, &["--jobs", "2"]);
    assert_eq!(results(&killed), results(&whole), "the runs differ");
    assert_eq!(
        summary_rows(&killed),
        summary_rows(&whole),
        "summary.csv differs"
    );
    for file in ["aggregate.csv", "aggregate.json"] {
        let read = |d: &Path| std::fs::read_to_string(d.join(file)).expect(file);
        assert_eq!(read(&killed), read(&whole), "{file} differs");
    }
}
