//! `rove bench slam`: SLAM speed, Hector alone against Hector with the pose-graph back end, in
//! the same run: the offline runner over a CARMEN log (milliseconds per scan, real-time factor
//! against the log's own duration, the relations metric when given) and the default office
//! run (wall time of the 1-robot exploration, recording off). Each row is the median of
//! `--repeats` runs.

use anyhow::{Context, Result};
use rove_systems::planning::bench::{data_dir, median};
use rove_systems::setup::{RunOptions, build_simulation};
use rove_systems::slam::LoopClosureConfig;
use rove_systems::slam::offline::{OfflineOptions, run_log};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `rove bench slam`.
#[derive(clap::Args)]
pub struct Args {
    /// The CARMEN log (default: MIT CSAIL in `$ROVE_DATA` or `../shared/data`).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Its relations (default: the log's name with `.relations`, when it exists).
    #[arg(long)]
    pub relations: Option<PathBuf>,
    /// Runs per row; the median is printed. Default 3.
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Skip the office rows.
    #[arg(long)]
    pub no_office: bool,
}

fn default_log() -> PathBuf {
    data_dir(&Path::new(env!("CARGO_MANIFEST_DIR")).join("..")).join("carmen/mit-csail.clf")
}

/// One offline row: median seconds of the whole run, ms per scan, the log's duration and the
/// relations mean.
fn offline_row(
    log: &Path,
    relations: Option<&Path>,
    loop_closure: bool,
    repeats: usize,
) -> Result<(f64, f64, f64, Option<f64>)> {
    let options = OfflineOptions {
        relations: relations.map(Path::to_path_buf),
        loop_closure: loop_closure.then(LoopClosureConfig::default),
        ..OfflineOptions::default()
    };
    let mut secs = Vec::new();
    let mut ms = Vec::new();
    let mut duration = 0.0;
    let mut metric = None;
    for _ in 0..repeats.max(1) {
        let started = Instant::now();
        let report = run_log(log, &options, &mut |_, _| {})?;
        secs.push(started.elapsed().as_secs_f64());
        ms.push(report.ms_per_scan());
        if let (Some(first), Some(last)) = (report.trajectory.first(), report.trajectory.last()) {
            duration = last.stamp_secs - first.stamp_secs;
        }
        metric = report.slam_metric.map(|m| m.translation_m.mean);
    }
    Ok((median(&mut secs), median(&mut ms), duration, metric))
}

/// One office row: median wall seconds of the default scene's run, and its simulated seconds.
fn office_row(loop_closure: bool, repeats: usize) -> Result<(f64, f64)> {
    let loaded = crate::scene_arg::load_scene(None)?;
    let mut secs = Vec::new();
    let mut sim_secs = 0.0;
    for _ in 0..repeats.max(1) {
        let options = RunOptions {
            loop_closure: Some(loop_closure),
            ..RunOptions::default()
        };
        let mut run = build_simulation(&loaded, &options)?;
        let started = Instant::now();
        run.run_to_end(|_| {});
        secs.push(started.elapsed().as_secs_f64());
        sim_secs = run.sim.clock().tick as f64 * loaded.scene.dt_secs;
    }
    Ok((median(&mut secs), sim_secs))
}

/// Runs `rove bench slam`.
pub fn run(args: Args) -> Result<()> {
    let log = args.log.clone().unwrap_or_else(default_log);
    let relations = args
        .relations
        .clone()
        .or_else(|| Some(log.with_extension("relations")).filter(|p| p.exists()));
    println!(
        "| row | Hector alone | with loop closure | ratio (loop closure / Hector) | target |\n|---|---|---|---|---|"
    );
    if log.exists() {
        let name = log
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let (h_secs, h_ms, duration, h_metric) =
            offline_row(&log, relations.as_deref(), false, args.repeats)
                .with_context(|| format!("{}: the Hector-alone run", log.display()))?;
        let (g_secs, g_ms, _, g_metric) =
            offline_row(&log, relations.as_deref(), true, args.repeats)
                .with_context(|| format!("{}: the loop-closure run", log.display()))?;
        println!(
            "| {name}: ms per scan (SLAM only) | {h_ms:.3} | {g_ms:.3} | {:.2} | Hector core: 0.126 (CSAIL) |",
            g_ms / h_ms
        );
        println!(
            "| {name}: whole run, s (real-time factor over its {duration:.0} s) | {h_secs:.2} ({:.0}x) | {g_secs:.2} ({:.0}x) | {:.2} | loop closure at least 200x |",
            duration / h_secs,
            duration / g_secs,
            g_secs / h_secs
        );
        if let (Some(h), Some(g)) = (h_metric, g_metric) {
            println!(
                "| {name}: relations, translational mean m | {h:.4} | {g:.4} | {:.2} | 0.025 (CSAIL) |",
                g / h
            );
        }
    } else {
        println!(
            "(skipped the offline rows: {} not found; pass --log or set ROVE_DATA)",
            log.display()
        );
    }
    if !args.no_office {
        let (h, sim) = office_row(false, args.repeats)?;
        let (g, _) = office_row(true, args.repeats)?;
        println!(
            "| office, 1 robot, {sim:.0} s simulated: wall s (real-time factor) | {h:.2} ({:.0}x) | {g:.2} ({:.0}x) | {:.2} | under 10 s |",
            sim / h,
            sim / g,
            g / h
        );
    }
    Ok(())
}
