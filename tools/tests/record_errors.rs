//! A recording that cannot be written fails the run with one line naming the file, a non-zero
//! exit and no `metrics.json` (so a sweep redoes the run); the writers' threads report the error
//! rather than losing it or hanging.

use std::process::Command;

#[test]
#[ignore = "hangs: once a write to run.rrd fails (file size limit), rerun 0.36's file sink never \
            answers the final flush nor lets the recording stream shut down; the same happens \
            without the recorder threads. Run with --ignored once that is fixed."]
fn a_recording_that_cannot_be_written_fails_the_run_naming_the_file() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("run");
    // A 1 MB file size limit (SIGXFSZ ignored, so writes past it fail with EFBIG): 20 s of the
    // office make about 3 MB of MCAP and of Rerun data.
    let output = Command::new("sh")
        .args(["-c", "trap '' XFSZ; ulimit -f 1000; exec \"$0\" \"$@\""])
        .arg(env!("CARGO_BIN_EXE_rove"))
        .args(["run", "--quiet", "--duration", "20", "--out"])
        .arg(&out)
        .output()
        .expect("sh runs rove");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "the run fails: {stderr}");
    assert!(!stderr.contains("panicked"), "no panic: {stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    assert!(
        stderr.contains("recording failed") && stderr.contains("run.mcap"),
        "names the first file that failed: {stderr}"
    );
    assert!(
        !out.join("metrics.json").exists(),
        "a failed run is not marked complete"
    );
}
