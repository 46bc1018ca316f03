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
