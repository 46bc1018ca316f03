//! `rove run [SCENE]`: run a scene headless, as fast as possible (or paced with `--realtime`),
//! with a progress bar and a one-screen summary; writes `metrics.json` and `traj.csv` into the
//! run folder.

use crate::scene_arg::load_scene;
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rove_engine::formats::nav2::write_atomically;
use rove_systems::metrics::robot_metrics;
use rove_systems::setup::{RunOptions, SimRun, TrajectoryLog, build_simulation};
use serde_json::json;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Arguments of `rove run`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Scene file or shipped scene name; default: the embedded office scene.
    pub scene: Option<PathBuf>,
    /// Number of robots (extra robots start at free poses near the first).
    #[arg(long)]
    pub robots: Option<usize>,
    /// Seed of every random stream (default: the scene's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulated duration limit, seconds (default: the scene's).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Output folder (default: runs/<scene>-<seed>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Pace the simulation to wall-clock time.
    #[arg(long)]
    pub realtime: bool,
    /// No progress bar and no summary (for scripts).
    #[arg(long, short)]
    pub quiet: bool,
}

/// Runs `rove run`.
pub fn run(args: Args) -> Result<()> {
    let loaded = load_scene(args.scene.as_deref())?;
    let options = RunOptions {
        robots: args.robots,
        seed: args.seed,
        duration_secs: args.duration,
        trajectory_every_ticks: 0,
        core_only: false,
    };
    let mut run = build_simulation(&loaded, &options)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/{}-{}", loaded.scene.name, run.seed)));
    std::fs::create_dir_all(&out)
        .with_context(|| format!("{}: cannot create the output folder", out.display()))?;

    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(run.max_ticks)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} ticks {msg}",
        )
        .expect("the progress template is valid"),
    );
    let started = Instant::now();
    let dt = loaded.scene.dt_secs;
    let realtime = args.realtime;
    run.run_to_end(|sim| {
        let tick = sim.clock().tick;
        if tick.is_multiple_of(40) {
            bar.set_position(tick);
            bar.set_message(format!("t={:.0}s", sim.clock().time_secs()));
        }
        if realtime {
            let ahead = Duration::from_secs_f64(tick as f64 * dt).saturating_sub(started.elapsed());
            std::thread::sleep(ahead);
        }
    });
    bar.finish_and_clear();
    let wall_secs = started.elapsed().as_secs_f64();
    let summary = finish_run(&mut run, &loaded.scene.name, dt, wall_secs, &out)?;
    if !args.quiet {
        println!("{summary}");
    }
    Ok(())
}

/// Writes `metrics.json` and `traj.csv` for a finished run; returns the printed summary.
pub fn finish_run(
    run: &mut SimRun,
    scene_name: &str,
    dt_secs: f64,
    wall_secs: f64,
    out: &std::path::Path,
) -> Result<String> {
    let ticks = run.sim.clock().tick;
    let sim_secs = ticks as f64 * dt_secs;
    let robots = robot_metrics(run);
    let outcome = run
        .sim
        .outcome()
        .unwrap_or_else(|| "time limit".to_string());
    let exploration = exploration_metrics(run, out)?;
    let slam_error = slam_error_metrics(run);
    let metrics = json!({
        "scene": scene_name,
        "seed": run.seed,
        "robots": robots.len(),
        "ticks": ticks,
        "sim_secs": sim_secs,
        "wall_secs": wall_secs,
        "real_time_factor": sim_secs / wall_secs.max(1e-9),
        "outcome": outcome,
        "distance_m": robots.iter().map(|(n, m)| (n.clone(), json!(m.distance_m))).collect::<serde_json::Map<_, _>>(),
        "distance_total_m": robots.values().map(|m| m.distance_m).sum::<f64>(),
        "per_robot": robots,
    });
    let mut metrics = metrics;
    if let (Some(map), Some(extra)) = (
        metrics.as_object_mut(),
        exploration.as_ref().and_then(|e| e.json.as_object()),
    ) {
        for (k, v) in extra {
            map.insert(k.clone(), v.clone());
        }
    }
    if let Some(map) = metrics.as_object_mut() {
        map.insert("slam_error".into(), slam_error.clone());
    }
    let names = run.robot_names();
    let log = run.sim.world.resource::<TrajectoryLog>();
    let traj_path = out.join("traj.csv");
    write_atomically(&traj_path, log.to_csv(dt_secs, &names).as_bytes())
        .with_context(|| format!("{}: cannot write", traj_path.display()))?;
    let metrics_path = out.join("metrics.json");
    write_atomically(
        &metrics_path,
        serde_json::to_string_pretty(&metrics)?.as_bytes(),
    )
    .with_context(|| format!("{}: cannot write", metrics_path.display()))?;
    let mut s = format!(
        "scene {scene_name} (seed {}): {} robots, {sim_secs:.1} s simulated in {wall_secs:.2} s wall ({:.0}x real time), ended by {outcome}\n",
        run.seed,
        robots.len(),
        sim_secs / wall_secs.max(1e-9)
    );
    for (name, m) in &robots {
        s.push_str(&format!(
            "  {name:<12} distance {:7.2} m  contacts {:3}  odometry error {:5.2} m  estimate error {:5.2} m{}\n",
            m.distance_m,
            m.contacts,
            m.odometry_error_m,
            m.estimate_error_m,
            if m.blocked_at_end { "  (blocked)" } else { "" }
        ));
    }
    s.push_str(&format!(
        "  wrote {} and {}",
        metrics_path.display(),
        traj_path.display()
    ));
    Ok(s)
}

struct ExplorationReport {
    json: serde_json::Value,
    summary: String,
}

/// Coverage, T_90 / T_99, overlap and the coverage plot, when the run explored.
fn exploration_metrics(
    run: &mut SimRun,
    out: &std::path::Path,
) -> Result<Option<ExplorationReport>> {
    use rove_systems::explore::coverage::CoveragePlotOptions;
    use rove_systems::explore::system::{CoverageState, Explorer};
    let Some(state) = run.sim.world.get_resource::<CoverageState>() else {
        return Ok(None);
    };
    let coverage = state.tracker.latest();
    let t90 = state.tracker.t90_secs();
    let t99 = state.tracker.t99_secs();
    let overlap = state.latest.overlap_rate;
    let per_robot = state.latest.per_robot.clone();
    let samples: Vec<(f64, f64)> = state.tracker.samples().to_vec();
    let png = out.join("coverage.png");
    state
        .tracker
        .write_png(&png, &CoveragePlotOptions::default())
        .map_err(|e| anyhow::anyhow!("{}: cannot write the coverage plot: {e}", png.display()))?;
    let names = run.robot_names();
    let mut q = run
        .sim
        .world
        .query::<(&rove_engine::components::Robot, &Explorer)>();
    let mut goals: Vec<(u32, u32, u32)> = q
        .iter(&run.sim.world)
        .map(|(r, e)| (r.index, e.goals_chosen, e.plan_failures))
        .collect();
    goals.sort();
    let fmt_t = |t: Option<f64>| {
        t.map(|v| format!("{v:.1} s"))
            .unwrap_or_else(|| "never".into())
    };
    let summary = format!(
        "  coverage {:.1}% of the reachable free area; T_90 {}, T_99 {}; overlap {:.2}; goals {}\n  wrote {}\n",
        coverage * 100.0,
        fmt_t(t90),
        fmt_t(t99),
        overlap,
        goals.iter().map(|g| g.1).sum::<u32>(),
        png.display()
    );
    let json = json!({
        "coverage": coverage,
        "t90_secs": t90,
        "t99_secs": t99,
        "overlap": overlap,
        "coverage_per_robot": names.iter().cloned().zip(per_robot).collect::<std::collections::BTreeMap<_, _>>(),
        "goals_chosen": goals.iter().map(|g| g.1).sum::<u32>(),
        "plan_failures": goals.iter().map(|g| g.2).sum::<u32>(),
        "coverage_over_time": samples.iter().step_by(2).map(|(t, c)| json!([t, c])).collect::<Vec<_>>(),
    });
    Ok(Some(ExplorationReport { json, summary }))
}

/// RMSE of the robots' estimates against ground truth over the recorded trajectory.
fn slam_error_metrics(run: &SimRun) -> serde_json::Value {
    let log = run.sim.world.resource::<TrajectoryLog>();
    if log.rows.is_empty() {
        return serde_json::Value::Null;
    }
    let n = log.rows.len() as f64;
    let pos = log
        .rows
        .iter()
        .map(|r| (r.estimate.translation() - r.truth.translation()).length_squared() as f64)
        .sum::<f64>()
        / n;
    let head = log
        .rows
        .iter()
        .map(|r| (rove_engine::math::wrap_angle(r.estimate.theta - r.truth.theta) as f64).powi(2))
        .sum::<f64>()
        / n;
    let odom = log
        .rows
        .iter()
        .map(|r| (r.odometry.translation() - r.truth.translation()).length_squared() as f64)
        .sum::<f64>()
        / n;
    json!({
        "position_rmse_m": pos.sqrt(),
        "heading_rmse_deg": head.sqrt().to_degrees(),
        "odometry_position_rmse_m": odom.sqrt(),
    })
}
