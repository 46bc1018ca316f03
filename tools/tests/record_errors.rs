//! A recording that cannot be written fails the run with one line naming the file, a non-zero
//! exit and no `metrics.json` (so a sweep redoes the run); the error travels from the MCAP
//! writer's thread to the end of the run rather than being lost.

use std::path::Path;
use std::process::{Command, Output};

/// `rove run` of 20 s of the office into `out`, with a file size limit (`ulimit -f`, 512-byte
/// blocks in a POSIX shell; SIGXFSZ ignored, so a write past it fails with EFBIG).
fn run_limited(out: &Path, limit_blocks: Option<u64>) -> Output {
    let limit = limit_blocks.map_or("unlimited".to_string(), |b| b.to_string());
    Command::new("sh")
        .args([
            "-c",
            &format!("trap '' XFSZ; ulimit -f {limit}; exec \"$0\" \"$@\""),
        ])
        .arg(env!("CARGO_BIN_EXE_rove"))
        .args(["run", "--quiet", "--duration", "20", "--out"])
        .arg(out)
        .output()
        .expect("sh runs rove")
}

/// The stderr of a run that failed cleanly: a non-zero exit and one line, no panic.
fn failed_run_stderr(output: &Output) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr).to_string();
    assert!(!output.status.success(), "the run fails: {stderr}");
    assert!(!stderr.contains("panicked"), "no panic: {stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    stderr
}

#[test]
fn a_recording_that_cannot_be_written_fails_the_run_naming_the_file() {
    let dir = tempfile::tempdir().expect("temp dir");
    let full = dir.path().join("full");
    let output = run_limited(&full, None);
    assert!(output.status.success(), "the unlimited run succeeds");
    let size = |name: &str| std::fs::metadata(full.join(name)).expect("written").len();
    let (mcap_bytes, rrd_bytes) = (size("run.mcap"), size("run.rrd"));
    // A limit between the two sizes fails only the MCAP.
    if mcap_bytes < rrd_bytes + rrd_bytes / 50 {
        eprintln!(
            "skipped: run.mcap ({mcap_bytes} bytes) is not clearly larger than run.rrd ({rrd_bytes})"
        );
        return;
    }
    let limit_blocks = (mcap_bytes + rrd_bytes) / 2 / 512;

    let out = dir.path().join("run");
    let stderr = failed_run_stderr(&run_limited(&out, Some(limit_blocks)));
    assert!(
        stderr.contains("recording failed") && stderr.contains("run.mcap"),
        "names the file: {stderr}"
    );
    assert!(
        !out.join("metrics.json").exists(),
        "a failed run is not marked complete"
    );
}

#[test]
fn a_rerun_file_that_cannot_be_written_fails_the_run_instead_of_hanging() {
    // A limit below both files: Rerun's file writer stops at its failed write, and a flush
    // that waited for it would never return (rerun 0.36); the run must end, with one line.
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("run");
    let started = std::time::Instant::now();
    let stderr = failed_run_stderr(&run_limited(&out, Some(64)));
    assert!(
        stderr.contains("recording failed") && stderr.contains("/run/run."),
        "names the file: {stderr}"
    );
    assert!(
        started.elapsed().as_secs() < 120,
        "it ended in {:?}",
        started.elapsed()
    );
    assert!(!out.join("metrics.json").exists());
}
