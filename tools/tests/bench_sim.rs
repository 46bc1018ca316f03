//! `rove bench sim` runs end to end and prints a row per configuration, with the tick times.

use std::process::Command;

#[test]
fn bench_sim_prints_a_row_with_tick_times() {
    let out = Command::new(env!("CARGO_BIN_EXE_rove"))
        .args([
            "bench",
            "sim",
            "--robots",
            "16",
            "--threads",
            "2",
            "--lidar",
            "stage",
            "--sim-secs",
            "0.5",
            "--min-wall-secs",
            "0",
            "--no-raycast",
        ])
        .output()
        .expect("rove runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "bench failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let row = stdout
        .lines()
        .find(|l| l.starts_with("Stage 180 beams"))
        .unwrap_or_else(|| panic!("no Stage row in:\n{stdout}"));
    let fields: Vec<&str> = row.split_whitespace().collect();
    // ... robots, threads, M rays/s, robot-ticks/s, x real time, cpu %, items, segments, scan us,
    // tick us (scan/other).
    let n = fields.len();
    assert_eq!(fields[n - 10..n - 8], ["16", "2"], "{row}");
    let real_time: f64 = fields[n - 6].parse().expect("a real-time factor");
    assert!(real_time > 0.0, "{row}");
    let ticks: Vec<f64> = fields[n - 1]
        .split('/')
        .map(|t| t.parse().expect("tick times in us"))
        .collect();
    // 10 Hz scans at 40 Hz ticks: both kinds of tick ran (which costs more is not asserted:
    // a test machine under load may stall any tick).
    assert_eq!(ticks.len(), 2, "{row}");
    assert!(ticks.iter().all(|&t| t > 0.0), "{row}");
}
