//! Recording is deterministic and passive: the same seed gives byte-identical `run.mcap` files
//! whatever the thread count, and recording does not change the simulation (`traj.csv` is the
//! same with `--no-record`).

use std::path::Path;
use std::process::Command;

fn run(threads: &str, out: &Path, extra: &[&str]) {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/office_team.ron");
    let status = Command::new(env!("CARGO_BIN_EXE_rove"))
        .env("RAYON_NUM_THREADS", threads)
        .args(["run", "--quiet", "--duration", "4", "--out"])
        .arg(out)
        .args(extra)
        .arg(&scene)
        .status()
        .expect("rove runs");
    assert!(
        status.success(),
        "rove run with {threads} threads {extra:?}"
    );
}

#[test]
fn recordings_are_identical_with_one_and_two_threads_and_change_nothing() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (one, two, off) = (
        dir.path().join("t1"),
        dir.path().join("t2"),
        dir.path().join("off"),
    );
    run("1", &one, &[]);
    run("2", &two, &[]);
    run("2", &off, &["--no-record"]);
    let a = std::fs::read(one.join("run.mcap")).expect("run.mcap written");
    let b = std::fs::read(two.join("run.mcap")).expect("run.mcap written");
    assert!(a.len() > 100_000, "a real recording ({} bytes)", a.len());
    assert!(a == b, "run.mcap differs between RAYON_NUM_THREADS=1 and 2");
    assert!(
        one.join("run.rrd").exists() && !off.join("run.mcap").exists(),
        "--no-record writes no recording"
    );
    let traj = |d: &Path| std::fs::read(d.join("traj.csv")).expect("traj.csv");
    assert!(traj(&one) == traj(&off), "recording changed the simulation");
}

#[test]
fn replay_rejects_bad_input_with_one_line_and_replays_a_truncated_file_in_part() {
    let dir = tempfile::tempdir().expect("temp dir");
    let bad = dir.path().join("bad.mcap");
    std::fs::write(&bad, b"this is not an mcap file").expect("writes");
    let out = dir.path().join("out.rrd");
    let output = Command::new(env!("CARGO_BIN_EXE_rove"))
        .args(["replay"])
        .arg(&bad)
        .arg("--rrd")
        .arg(&out)
        .output()
        .expect("runs");
    assert!(!output.status.success(), "bad input fails");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    assert!(
        stderr.contains("bad.mcap") && stderr.contains("not an MCAP"),
        "{stderr}"
    );
    assert!(
        std::fs::read_dir(dir.path()).expect("dir").count() == 1,
        "nothing written next to the input"
    );

    // Cut inside its header: damaged before any message, named, nothing written.
    let run_dir = dir.path().join("run");
    run("1", &run_dir, &[]);
    let bytes = std::fs::read(run_dir.join("run.mcap")).expect("run.mcap");
    let stub = dir.path().join("stub.mcap");
    std::fs::write(&stub, &bytes[..12]).expect("writes");
    let output = Command::new(env!("CARGO_BIN_EXE_rove"))
        .args(["replay"])
        .arg(&stub)
        .arg("--rrd")
        .arg(&out)
        .output()
        .expect("runs");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success() && stderr.contains("stub.mcap") && stderr.contains("truncated"),
        "{stderr}"
    );
    assert!(!out.exists(), "no half-written output");
    std::fs::remove_file(&stub).expect("removes");

    // A real recording, truncated (a killed run): replayed up to its last complete chunk, with
    // a warning naming the file.
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).expect("writes");
    let output = Command::new(env!("CARGO_BIN_EXE_rove"))
        .args(["replay"])
        .arg(&cut)
        .arg("--rrd")
        .arg(&out)
        .output()
        .expect("runs");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success()
            && stderr.contains("cut.mcap")
            && stderr.contains("warning")
            && stderr.contains("truncated"),
        "{stderr}"
    );
    assert!(out.metadata().expect("written").len() > 10_000);
    std::fs::remove_file(&out).expect("removes");

    // The whole recording converts.
    let output = Command::new(env!("CARGO_BIN_EXE_rove"))
        .args(["replay"])
        .arg(run_dir.join("run.mcap"))
        .arg("--rrd")
        .arg(&out)
        .output()
        .expect("runs");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(out.metadata().expect("written").len() > 10_000);
}
