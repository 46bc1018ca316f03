//! `rove slam LOG.clf`: Hector SLAM over a CARMEN log, offline, in file order. Writes the final
//! map (Nav2 PGM + YAML) and the trajectory (CSV); with `--relations` prints the Kümmerle metric
//! for SLAM and for the raw odometry.

use anyhow::Context;
use rove_systems::slam::offline::{self, OfflineOptions};
use rove_systems::slam::relations::RelationsMetric;
use std::path::PathBuf;

/// Arguments of `rove slam`.
#[derive(clap::Args)]
pub struct Args {
    /// The CARMEN log (`FLASER` / `ROBOTLASER1` lines).
    pub log: PathBuf,
    /// Kümmerle `.relations` file to evaluate the trajectory against.
    #[arg(long)]
    pub relations: Option<PathBuf>,
    /// Output folder for `map.pgm`, `map.yaml` and `trajectory.csv` (created if missing).
    #[arg(long, default_value = "slam-out")]
    pub out: PathBuf,
    /// Count and skip malformed log lines instead of stopping at the first.
    #[arg(long)]
    pub skip_bad_lines: bool,
    /// Ignore the logged odometry (pure scan matching, as hector_mapping without odometry).
    #[arg(long)]
    pub no_odom: bool,
    /// Add the pose-graph back end (loop closure): the trajectory and map written are then
    /// the optimised ones.
    #[arg(long, conflicts_with = "no_loop_closure")]
    pub loop_closure: bool,
    /// Hector SLAM alone (the default).
    #[arg(long)]
    pub no_loop_closure: bool,
}

fn metric_lines(name: &str, m: &RelationsMetric) -> [String; 2] {
    [
        format!(
            "{name} translational error: mean {:.3} m, std {:.3} m, median {:.4} m, {:.1} % above 0.5 m ({} of {} relations matched)",
            m.translation_m.mean,
            m.translation_m.std,
            m.translation_m.median,
            100.0 * m.share_translation_above_half_m,
            m.matched,
            m.relations
        ),
        format!(
            "{name} rotational error: mean {:.2} deg, std {:.2} deg, median {:.3} deg",
            m.rotation_deg.mean, m.rotation_deg.std, m.rotation_deg.median
        ),
    ]
}

/// Runs `rove slam`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let options = OfflineOptions {
        use_odometry: !args.no_odom,
        skip_bad_lines: args.skip_bad_lines,
        relations: args.relations.clone(),
        loop_closure: (args.loop_closure && !args.no_loop_closure).then(Default::default),
        ..OfflineOptions::default()
    };
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} scans {elapsed_precise} (eta {eta})",
        )
        .context("progress bar template")?,
    );
    let report = offline::run_log(&args.log, &options, &mut |done, total| {
        if done == 1 {
            bar.set_length(total as u64);
        }
        if done % 64 == 0 || done == total {
            bar.set_position(done as u64);
        }
    });
    bar.finish_and_clear();
    let report = match report {
        Err(
            err @ offline::OfflineError::Log(rove_engine::formats::carmen::CarmenError::Malformed {
                ..
            }),
        ) => {
            anyhow::bail!("{err} (fix the line, or pass --skip-bad-lines to skip malformed lines)")
        }
        other => other?,
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create output folder", args.out.display()))?;
    let map = report
        .slam
        .to_occupancy_grid(0.5, 0.5)
        .context("no usable scan in the log: no map to write")?;
    let yaml = offline::write_nav2_map(&map, &args.out, "map")?;
    let csv_path = args.out.join("trajectory.csv");
    offline::write_atomically(
        &csv_path,
        offline::trajectory_csv(&report.trajectory).as_bytes(),
    )?;
    println!(
        "{} scans, {} map updates, {} rejected, {} degenerate matches, {:.3} ms per scan (SLAM only){}",
        report.trajectory.len(),
        report.map_updates,
        report.rejected,
        report.degenerate,
        report.ms_per_scan(),
        if report.skipped_lines > 0 {
            format!(", {} malformed lines skipped", report.skipped_lines)
        } else {
            String::new()
        }
    );
    if let Some(back) = report.slam.back_end() {
        let b = back.stats();
        println!(
            "loop closure: {} keyframes, {} searches, {} closures accepted ({} ambiguous, {} rejected at verification), {} optimisations, {} map re-renderings",
            back.keyframes().len(),
            b.searches,
            back.closures().len(),
            b.ambiguous,
            b.rejected,
            b.optimizations,
            b.rerenders
        );
    }
    println!(
        "map: {}\ntrajectory: {}",
        yaml.display(),
        csv_path.display()
    );
    if let (Some(slam), Some(odom)) = (&report.slam_metric, &report.odom_metric) {
        let online = report
            .online_metric
            .as_ref()
            .map(|m| metric_lines("SLAM online (before the final optimisation)", m));
        for line in metric_lines("SLAM", slam)
            .iter()
            .chain(online.iter().flatten())
            .chain(&metric_lines("odometry (baseline)", odom))
        {
            println!("{line}");
        }
    }
    Ok(())
}
