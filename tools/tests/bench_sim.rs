//! `rove bench sim` runs end to end and prints a row per configuration, with the tick times.

use std::ffi::OsStr;
use std::process::Command;

/// Runs `rove ARGS...`, which must succeed; returns its stdout.
fn rove_ok<S: AsRef<OsStr>>(args: &[S]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_rove"))
        .args(args)
        .output()
        .expect("rove runs");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "rove failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// Whether Stage's cave bitmap is in ../shared/data (printing why not, for a skipped test).
fn cave_bitmap_present() -> bool {
    let bitmap = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/stage/cave_filled.png");
    let present = bitmap.exists();
    if !present {
        println!("skipped: {} is absent", bitmap.display());
    }
    present
}

#[test]
fn bench_sim_prints_a_row_with_tick_times() {
    let stdout = rove_ok(&[
        "bench",
        "sim",
        "--world",
        "office",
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
        "--stage-tick-ms",
        "25,100",
    ]);
    let rows: Vec<Vec<&str>> = stdout
        .lines()
        .filter(|l| l.starts_with("office Stage 180 beams"))
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(rows.len(), 2, "a Stage row per tick in:\n{stdout}");
    for (fields, tick_ms) in rows.iter().zip(["25", "100"]) {
        let row = fields.join(" ");
        // ... tick ms, robots, threads, M rays/s, robot-ticks/s, x real time, cpu %, m/s,
        // contacts/min, items, segments, scan us, tick us (scan/other), peak MiB.
        let peak_mib: f64 = fields[fields.len() - 1].parse().expect("a peak memory");
        assert!(peak_mib > 1.0, "{row}");
        let n = fields.len() - 1;
        assert_eq!(fields[n - 13..n - 10], [tick_ms, "16", "2"], "{row}");
        let real_time: f64 = fields[n - 8].parse().expect("a real-time factor");
        assert!(real_time > 0.0, "{row}");
        // The figures agree with one another (not with a speed: that is the bench's to
        // measure): robot-ticks/s = robots x real-time factor / tick, and rays/s = robots x
        // 180 beams x 10 scans per simulated second x real-time factor.
        let tick_secs: f64 = tick_ms.parse::<f64>().expect("a tick") / 1000.0;
        let robot_ticks: f64 = fields[n - 9].parse().expect("robot-ticks/s");
        let rays_m: f64 = fields[n - 10].parse().expect("M rays/s");
        let close = |a: f64, b: f64| (a - b).abs() <= 0.02 * b.abs() + 0.1;
        assert!(
            close(robot_ticks, 16.0 * real_time / tick_secs),
            "robot-ticks/s {robot_ticks} vs 16 x {real_time} / {tick_secs}: {row}"
        );
        assert!(
            close(rays_m * 1e6, 16.0 * 180.0 * 10.0 * real_time),
            "M rays/s {rays_m} vs 16 x 1800 x {real_time}: {row}"
        );
        // Culling counts of one scan: what is kept is a part of what is in range, and the
        // office has walls in view of every robot (measured: 19 segments in range, 13 swept).
        let counts = |column: &str| -> (f64, f64) {
            let (all, kept) = column.split_once('/').expect("a pair of counts");
            (
                all.parse().expect("a count"),
                kept.parse().expect("a count"),
            )
        };
        let (items, items_kept) = counts(fields[n - 4]);
        let (segments, segments_swept) = counts(fields[n - 3]);
        assert!(items_kept <= items, "{row}");
        assert!(segments_swept > 0.0 && segments_swept <= segments, "{row}");
        // The robots move and run into things (the Stage benchmark's "moving and colliding").
        let speed_mps: f64 = fields[n - 6].parse().expect("a speed");
        let contacts_per_min: f64 = fields[n - 5].parse().expect("a contact rate");
        assert!(speed_mps > 0.2 && speed_mps <= 1.0, "{row}");
        // Measured: 0-15 stops per robot and minute for wanderers in the tiled office.
        assert!((0.0..60.0).contains(&contacts_per_min), "{row}");
        let ticks: Vec<&str> = fields[n - 1].split('/').collect();
        assert_eq!(ticks.len(), 2, "{row}");
        let scan_us: f64 = ticks[0].parse().expect("tick time in us");
        assert!(scan_us > 0.0, "{row}");
        if tick_ms == "25" {
            // 10 Hz scans at 40 Hz ticks: both kinds of tick ran (which costs more is not
            // asserted: a test machine under load may stall any tick).
            let other_us: f64 = ticks[1].parse().expect("tick time in us");
            assert!(other_us > 0.0, "{row}");
        } else {
            // At Stage's 100 ms step the laser fires every tick.
            assert_eq!(ticks[1], "-", "{row}");
        }
    }
}

#[test]
fn a_stage_tick_that_does_not_divide_the_laser_period_is_refused() {
    let out = Command::new(env!("CARGO_BIN_EXE_rove"))
        .args(["bench", "sim", "--stage-tick-ms", "30", "--no-raycast"])
        .output()
        .expect("rove runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("--stage-tick-ms 30") && stderr.contains("divide 100"),
        "{stderr}"
    );
    assert!(out.stdout.is_empty(), "nothing measured before the refusal");
}

/// Stage's cave benchmark: the shipped scene's row, and its JSON (skipped, with the reason,
/// when the bitmap in ../shared/data is absent).
#[test]
fn the_cave_rows_run_stages_benchmark_and_write_json() {
    if !cave_bitmap_present() {
        return;
    }
    let dir = tempfile::tempdir().expect("a temporary folder");
    let json = dir.path().join("rows.json");
    let mut args: Vec<&OsStr> = [
        "bench",
        "sim",
        "--world",
        "cave",
        "--cave-robots",
        "100,400",
        "--threads",
        "1,2",
        "--sim-secs",
        "1",
        "--min-wall-secs",
        "0",
        "--repeats",
        "3",
        "--json",
    ]
    .map(OsStr::new)
    .to_vec();
    args.push(json.as_os_str());
    let stdout = rove_ok(&args);
    let rows: Vec<Vec<&str>> = stdout
        .lines()
        .filter(|l| l.starts_with("cave "))
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(
        rows.len(),
        4,
        "a cave row per count and thread count in:\n{stdout}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("the JSON is written"))
            .expect("valid JSON");
    let runs = json.as_array().expect("an array of runs");
    assert_eq!(
        runs.len(),
        12,
        "3 repeats x 2 counts x 2 thread counts: {json}"
    );
    let configs = [(100u64, 1u64), (100, 2), (400, 1), (400, 2)];
    for ((robots, threads), fields) in configs.into_iter().zip(&rows) {
        let row = fields.join(" ");
        let mine: Vec<&serde_json::Value> = runs
            .iter()
            .filter(|r| r["threads"] == threads && r["robots"] == robots)
            .collect();
        assert_eq!(mine.len(), 3, "{json}");
        for r in &mine {
            assert_eq!(r["world"], "cave");
            assert_eq!(r["tick_ms"], 100, "Stage's step");
            // Rays per second = robots x 180 beams x 10 scans per simulated second x speed.
            let (rtf, rays) = (
                r["real_time_factor"].as_f64().unwrap(),
                r["rays_per_sec"].as_f64().unwrap(),
            );
            assert!(
                (rays - robots as f64 * 1800.0 * rtf).abs() <= 1e-6 * rays,
                "{r}"
            );
            assert!(r["peak_rss_mb"].as_f64().unwrap() > 1.0, "{r}");
            // The Pioneers move (Stage's wanderers: at most 0.5 m/s).
            let speed = r["mean_speed_mps"].as_f64().unwrap();
            assert!(speed > 0.05 && speed <= 0.5, "{r}");
        }
        // The table shows the median run of the three.
        let shown: Vec<&&serde_json::Value> = mine.iter().filter(|r| r["shown"] == true).collect();
        assert_eq!(shown.len(), 1, "{json}");
        let mut factors: Vec<f64> = mine
            .iter()
            .map(|r| r["real_time_factor"].as_f64().unwrap())
            .collect();
        factors.sort_by(f64::total_cmp);
        assert_eq!(
            shown[0]["real_time_factor"].as_f64(),
            Some(factors[1]),
            "{json}"
        );
        let n = fields.len();
        assert_eq!(
            fields[n - 13..n - 11],
            [robots.to_string(), threads.to_string()],
            "{row}"
        );
    }
}

/// `rove bench soak`: a short soak of the cave finds no penetration and reports memory.
#[test]
fn a_short_soak_finds_no_robot_in_a_wall_or_another_robot() {
    if !cave_bitmap_present() {
        return;
    }
    let stdout = rove_ok(&["bench", "soak", "--robots", "200", "--minutes", "0.5"]);
    // 300 ticks of 200 robots, each checked.
    assert!(
        stdout
            .contains("60000 footprint checks: 0 overlapping a wall, 0 overlapping another robot"),
        "{stdout}"
    );
}
