//! Runs Hector SLAM over a CARMEN log and prints the relations metric:
//! `cargo run --release -p rove_systems --example slam_log -- LOG.clf [RELATIONS] [--no-odom]`.
//! Without arguments it runs `$ROVE_DATA/carmen/mit-csail.clf` (default `../shared/data`).

use rove_systems::slam::offline::{OfflineOptions, run_log};
use rove_systems::slam::relations::RelationsMetric;
use std::path::PathBuf;

fn print_metric(name: &str, m: &RelationsMetric) {
    println!(
        "{name}: translational mean {:.3} m std {:.3} median {:.4} share>0.5m {:.1}% | rotational mean {:.2} deg std {:.2} median {:.3} | matched {}/{}",
        m.translation_m.mean,
        m.translation_m.std,
        m.translation_m.median,
        100.0 * m.share_translation_above_half_m,
        m.rotation_deg.mean,
        m.rotation_deg.std,
        m.rotation_deg.median,
        m.matched,
        m.relations
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let no_odom = args.iter().any(|a| a == "--no-odom");
    let positional: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    let data = std::env::var_os("ROVE_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"));
    let log = positional.first().map(PathBuf::from).unwrap_or_else(|| data.join("carmen/mit-csail.clf"));
    let relations = positional.get(1).map(PathBuf::from).or_else(|| {
        let r = log.with_extension("relations");
        r.exists().then_some(r)
    });
    let options = OfflineOptions { use_odometry: !no_odom, relations, ..OfflineOptions::default() };
    let report = run_log(&log, &options, &mut |_, _| {})?;
    println!(
        "{} scans, {} map updates, {} rejected, {} degenerate, {:.4} ms/scan, {:.3} s SLAM total, {:.1} iterations/scan",
        report.trajectory.len(),
        report.map_updates,
        report.rejected,
        report.degenerate,
        report.ms_per_scan(),
        report.slam_secs,
        report.iterations as f64 / report.trajectory.len().max(1) as f64
    );
    if let Some(out) = std::env::var_os("ROVE_TRAJECTORY_CSV") {
        std::fs::write(out, rove_systems::slam::offline::trajectory_csv(&report.trajectory))?;
    }
    if let Some(m) = &report.slam_metric {
        print_metric("slam", m);
    }
    if let Some(m) = &report.odom_metric {
        print_metric("odometry", m);
    }
    Ok(())
}
