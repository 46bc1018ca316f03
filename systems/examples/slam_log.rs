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
    let args = args.clone();
    let data = std::env::var_os("ROVE_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"));
    let log = positional
        .first()
        .map(PathBuf::from)
        .unwrap_or_else(|| data.join("carmen/mit-csail.clf"));
    let relations = positional.get(1).map(PathBuf::from).or_else(|| {
        let r = log.with_extension("relations");
        r.exists().then_some(r)
    });
    let mut options = OfflineOptions {
        use_odometry: !no_odom,
        relations,
        ..OfflineOptions::default()
    };
    // `--set key=value` overrides a few settings, for exploring them on data/ (never on eval/).
    for setting in args.iter().filter_map(|a| a.strip_prefix("--set=")) {
        let (key, value) = setting.split_once('=').ok_or("--set=key=value")?;
        let v: f32 = value.parse()?;
        let c = &mut options.config;
        match key {
            "initial_map_size_m" => c.initial_map_size_m = v,
            "convergence_epsilon" => c.convergence_epsilon = v,
            "min_point_spacing_m" => c.min_point_spacing_m = v,
            "range_max_m" => c.range_max_m = v,
            "map_update_distance_m" => c.map_update_distance_m = v,
            "map_update_angle_rad" => c.map_update_angle_rad = v,
            "log_odds_min" => c.log_odds_min = v,
            "log_odds_max" => c.log_odds_max = v,
            "alternative_guess_rad" => c.alternative_guess_rad = v,
            "alternative_rotation_steps" => c.alternative_rotation_steps = v as usize,
            "iterations_coarse" => c.iterations_coarse = v as usize,
            "iterations_finest" => c.iterations_finest = v as usize,
            "no_return_clear_range_m" => c.no_return_clear_range_m = v,
            "cell_m" => c.cell_m = v,
            "match_range_margin_m" => c.match_range_margin_m = v,
            "hit_free_gap_m" => c.hit_free_gap_m = v,
            "degenerate_eigen_ratio" => c.degenerate_eigen_ratio = v as f64,
            "levels" => c.levels = v as usize,
            _ => return Err(format!("unknown setting {key}").into()),
        }
    }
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
        std::fs::write(
            out,
            rove_systems::slam::offline::trajectory_csv(&report.trajectory),
        )?;
    }
    if let Some(m) = &report.slam_metric {
        print_metric("slam", m);
    }
    if let Some(m) = &report.odom_metric {
        print_metric("odometry", m);
    }
    Ok(())
}
