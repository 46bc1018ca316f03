//! `rove bench slam` runs both variants on the CSAIL log and prints every row of its table
//! (skips with a message when the log is absent).

use std::path::PathBuf;
use std::process::Command;

#[test]
fn bench_slam_prints_hector_and_loop_closure_rows() {
    let data = std::env::var_os("ROVE_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"));
    let log = data.join("carmen/mit-csail.clf");
    if !log.exists() {
        println!("skipping: {} not found (set ROVE_DATA)", log.display());
        return;
    }
    let out = Command::new(env!("CARGO_BIN_EXE_rove"))
        .args(["bench", "slam", "--repeats", "1", "--no-office", "--log"])
        .arg(&log)
        .output()
        .expect("rove runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for row in [
        "ms per scan",
        "real-time factor",
        "relations, translational mean",
    ] {
        let line = text
            .lines()
            .find(|l| l.contains(row))
            .unwrap_or_else(|| panic!("no `{row}` row in:\n{text}"));
        // Both columns hold a number.
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        for cell in &cells[2..4] {
            let number: String = cell
                .chars()
                .take_while(|c| c.is_ascii_digit() || *c == '.')
                .collect();
            assert!(
                number.parse::<f64>().is_ok_and(|v| v > 0.0),
                "`{cell}` in {line}"
            );
        }
    }
}
