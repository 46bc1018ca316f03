//! Hector SLAM throughput, one core: match + map update per scan.
//!
//! - `slam/csail_whole_log`: every scan of `$ROVE_DATA/carmen/mit-csail.clf` (361 beams, 180
//!   degrees; default data folder `../shared/data`), in file order, with odometry; skipped with a
//!   message when the log is absent. Parsing is outside the timing.
//! - `slam/synthetic_1081`: 364 scans (a 36 m path at 0.1 m per scan) of 1081 beams over 270
//!   degrees, 30 m range, ray cast in the synthetic indoor room, with odometry off by 3 % and a
//!   small turn bias. Always runs.
//!
//! Criterion reports the time per whole sequence; the throughput line is in scans per second.
//! Before that the bench prints the best of 5 runs in milliseconds per scan, wall and on-CPU (the
//! latter excludes time other processes held the core on a shared machine).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rove_engine::formats::carmen::{self, CarmenOptions};
use rove_engine::math::{Pose2, Vec2};
use rove_engine::scan::LaserScan;
use rove_systems::slam::synthetic::SegmentWorld;
use rove_systems::slam::{HectorConfig, HectorSlam};
use std::path::PathBuf;
use std::time::Instant;

fn run(scans: &[(LaserScan, Option<Pose2>)]) -> Pose2 {
    let mut slam = HectorSlam::new(HectorConfig::default()).expect("default config is valid");
    for (scan, odom) in scans {
        slam.update(scan, *odom);
    }
    slam.pose()
}

/// Time this thread has spent on a CPU, seconds (Linux `/proc/thread-self/schedstat`): on a
/// shared, loaded machine it excludes the time other processes hold the core.
fn thread_cpu_secs() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let nanos: u64 = text.split_whitespace().next()?.parse().ok()?;
    Some(nanos as f64 * 1e-9)
}

fn report_ms_per_scan(name: &str, scans: &[(LaserScan, Option<Pose2>)]) {
    let (mut best_wall, mut best_cpu) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..5 {
        let cpu_before = thread_cpu_secs();
        let started = Instant::now();
        std::hint::black_box(run(scans));
        best_wall = best_wall.min(started.elapsed().as_secs_f64());
        if let (Some(before), Some(after)) = (cpu_before, thread_cpu_secs()) {
            best_cpu = best_cpu.min(after - before);
        }
    }
    let per_scan = |secs: f64| secs * 1e3 / scans.len() as f64;
    println!(
        "{name}: best of 5 runs {:.4} ms per scan wall, {:.4} ms per scan on-CPU ({} scans)",
        per_scan(best_wall),
        per_scan(best_cpu),
        scans.len()
    );
}

fn csail_scans() -> Option<Vec<(LaserScan, Option<Pose2>)>> {
    let data = std::env::var_os("ROVE_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"));
    let path = data.join("carmen/mit-csail.clf");
    if !path.exists() {
        println!(
            "skipping slam/csail_whole_log: {} not found (set ROVE_DATA)",
            path.display()
        );
        return None;
    }
    let log = carmen::read_log(&path, CarmenOptions::default()).expect("mit-csail.clf parses");
    Some(
        log.lasers()
            .map(|l| (l.to_laser_scan(), Some(l.odom_from_laser)))
            .collect(),
    )
}

fn synthetic_scans() -> Vec<(LaserScan, Option<Pose2>)> {
    let world = SegmentWorld::indoor();
    let waypoints = [
        (-6.0, -4.0),
        (5.5, -4.0),
        (8.0, -1.0),
        (8.5, 0.5),
        (0.0, 0.5),
        (-0.5, 4.5),
        (-7.5, 4.0),
    ];
    let mut poses = Vec::new();
    for pair in waypoints.windows(2) {
        let (a, b) = (
            Vec2::new(pair[0].0, pair[0].1),
            Vec2::new(pair[1].0, pair[1].1),
        );
        let steps = ((b - a).length() / 0.1) as usize;
        for k in 0..steps {
            let p = a + (b - a) * (k as f32 / steps as f32);
            poses.push(Pose2::new(p.x, p.y, (b - a).to_angle()));
        }
    }
    poses.truncate(400);
    let mut odom = poses[0];
    let mut scans = Vec::with_capacity(poses.len());
    for (i, pose) in poses.iter().enumerate() {
        if i > 0 {
            let d = poses[i - 1].between(pose);
            // Odometry with a 3 % scale error and a small turn bias.
            odom = odom.compose(&Pose2::new(d.x * 1.03, d.y, d.theta * 1.03 + 0.002));
        }
        let scan = world.scan(
            pose,
            1081,
            -0.75 * std::f32::consts::PI,
            1.5 * std::f32::consts::PI,
            30.0,
        );
        scans.push((scan, Some(odom)));
    }
    scans
}

fn bench_slam(c: &mut Criterion) {
    let mut group = c.benchmark_group("slam");
    group.sample_size(10);
    if let Some(scans) = csail_scans() {
        report_ms_per_scan("slam/csail_whole_log (361 beams)", &scans);
        group.throughput(Throughput::Elements(scans.len() as u64));
        group.bench_function("csail_whole_log", |b| b.iter(|| run(&scans)));
    }
    let scans = synthetic_scans();
    report_ms_per_scan("slam/synthetic_1081 (1081 beams)", &scans);
    group.throughput(Throughput::Elements(scans.len() as u64));
    group.bench_function("synthetic_1081", |b| b.iter(|| run(&scans)));
    group.finish();
}

criterion_group!(benches, bench_slam);
criterion_main!(benches);
