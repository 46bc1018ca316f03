//! `rove run [SCENE]`: run a scene headless, as fast as possible (or paced with `--realtime`),
//! with a progress bar and a one-screen summary; writes `metrics.json` and `traj.csv` into the
//! run folder, and records the run into `run.mcap` (ROS 2 messages) and `run.rrd` (Rerun)
//! unless `--no-record`.

use crate::record::{
    LiveView, McapConfig, McapRecorder, McapStats, RecordingLabel, RerunConfig, RerunRecorder,
};
use crate::scene_arg::load_scene;
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rove_engine::formats::nav2::write_atomically;
use rove_engine::scene::LoadedScene;
use rove_engine::scene::Strategy;
use rove_systems::metrics::robot_metrics;
use rove_systems::record::{
    FrameSink, RecordError, RecordPlugin, Recorders, SinkQueue, ThreadedSink,
};
use rove_systems::run_metrics::{events_fired, run_metrics_json, shared_map};
use rove_systems::setup::{RunOptions, SimRun, build_simulation};
use rove_systems::trajectory::TrajectoryLog;
use serde_json::json;
use std::any::Any;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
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
    /// Do not write `run.mcap` and `run.rrd`.
    #[arg(long)]
    pub no_record: bool,
    /// Stream the run to a Rerun viewer while it goes on (and still write the files): the one
    /// listening on --viewer-port, or a new one (`rerun` of `pip install rerun-sdk==0.36.3`).
    #[arg(long, alias = "spawn", conflicts_with_all = ["no_record", "connect"])]
    pub viewer: bool,
    /// The port of --viewer's viewer.
    #[arg(long, default_value_t = crate::viewer::DEFAULT_GRPC_PORT, requires = "viewer")]
    pub viewer_port: u16,
    /// Stream the run to the Rerun viewer or server at this gRPC URL while it goes on (and still
    /// write the files), e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long, value_name = "URL", conflicts_with = "no_record")]
    pub connect: Option<String>,
    /// Exploration strategy (default: the scene's): nearest, greedy, hungarian,
    /// anticlockwise, mmpf or rrt.
    #[arg(long, value_parser = parse_strategy)]
    pub strategy: Option<Strategy>,
    /// Add the pose-graph back end (loop closure) to every robot's SLAM, whatever the scene says.
    #[arg(long, conflicts_with = "no_loop_closure")]
    pub loop_closure: bool,
    /// Hector SLAM alone (no loop closure), whatever the scene says.
    #[arg(long)]
    pub no_loop_closure: bool,
    /// The robots do not know where their teammates started (`slam: (known_starts: false)`),
    /// whatever the scene says: each maps in its own frame until matched with a teammate's map.
    #[arg(long)]
    pub unknown_starts: bool,
}

/// The run option of `--loop-closure` / `--no-loop-closure` (clap keeps them exclusive):
/// `None` leaves the scene's choice.
pub fn loop_closure_flag(on: bool, off: bool) -> Option<bool> {
    match (on, off) {
        (true, _) => Some(true),
        (_, true) => Some(false),
        _ => None,
    }
}

/// Parses a strategy name for clap.
pub fn parse_strategy(text: &str) -> Result<Strategy, String> {
    Strategy::from_name(text)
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
        strategy: args.strategy,
        loop_closure: loop_closure_flag(args.loop_closure, args.no_loop_closure),
        known_starts: args.unknown_starts.then_some(false),
    };
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/{}-{}",
            loaded.scene.name,
            options.seed.unwrap_or(loaded.scene.seed)
        ))
    });
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::no_length()
    };
    let live = if args.viewer {
        Some(crate::viewer::spawn_live(args.viewer_port)?)
    } else {
        args.connect
            .as_deref()
            .map(crate::viewer::connect)
            .transpose()?
    };
    let config = RunConfig {
        record: !args.no_record,
        realtime: args.realtime,
        live,
    };
    let report = execute_run(&loaded, &options, &out, &config, &bar)?;
    if !args.quiet {
        println!("{}", report.summary);
    }
    if let Some(err) = report.script_error {
        anyhow::bail!(
            "{err} (the run stopped there; its files are in {})",
            out.display()
        );
    }
    Ok(())
}

/// How one run is carried out (what `rove run` and `rove sweep` share).
#[derive(Clone, Debug, Default)]
pub struct RunConfig {
    /// Write `run.mcap`, `run.rrd` and `record_stats.json`.
    pub record: bool,
    /// Pace the simulation to wall-clock time.
    pub realtime: bool,
    /// Also stream the Rerun recording to this viewer (with `record`).
    pub live: Option<LiveView>,
}

/// What a finished run reports.
#[derive(Debug)]
pub struct RunReport {
    /// The one-screen summary `rove run` prints.
    pub summary: String,
    /// Wall-clock time of the simulation loop, seconds.
    pub wall_secs: f64,
    /// The final merged SLAM map, when the robots explored (the grid `slam_map.pgm` holds).
    pub slam_map: Option<rove_engine::grid::OccupancyGrid>,
    /// The error that stopped a scene script, if one did (the run's files are written; its
    /// outcome says so too).
    pub script_error: Option<String>,
}

/// Runs one scene to its end and writes its files into `out` (created if missing):
/// `traj.csv`, `coverage.png` and `slam_map.pgm/.yaml` when exploring, the recording when
/// `config.record`, and `metrics.json` last, atomically, so a run whose `metrics.json` exists
/// is complete. `bar` shows ticks (pass [`ProgressBar::hidden`] for none).
pub fn execute_run(
    loaded: &LoadedScene,
    options: &RunOptions,
    out: &Path,
    config: &RunConfig,
    bar: &ProgressBar,
) -> Result<RunReport> {
    let mut run = prepare_run(loaded, options, out, config)?;
    bar.set_length(run.max_ticks);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} ticks {msg}",
        )
        .expect("the progress template is valid"),
    );
    let started = Instant::now();
    let dt = loaded.scene.dt_secs;
    let realtime = config.realtime;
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
    let recorded = if config.record {
        Some(finish_recording(&mut run, out)?)
    } else {
        None
    };
    let mut summary = finish_run(&mut run, &loaded.scene.name, dt, wall_secs, out)?;
    if let Some(line) = recorded {
        summary.push('\n');
        summary.push_str(&line);
    }
    let slam_map = shared_map(&run).cloned();
    let script_error = run
        .sim
        .world
        .get_resource::<rove_systems::script::system::ScriptState>()
        .and_then(|s| s.error.as_ref().map(ToString::to_string));
    Ok(RunReport {
        summary,
        wall_secs,
        slam_map,
        script_error,
    })
}

/// The simulation `rove run` steps: the scene's plugins (see [`build_simulation`]) and, when
/// `config.record`, the recorders writing into `out` (created if missing).
pub fn prepare_run(
    loaded: &LoadedScene,
    options: &RunOptions,
    out: &Path,
    config: &RunConfig,
) -> Result<SimRun> {
    let mut run = build_simulation(loaded, options)?;
    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create the output folder", out.display()))?;
    if config.record {
        let strategy = match loaded.scene.behaviour {
            rove_engine::scene::Behaviour::Explore => options
                .strategy
                .unwrap_or(loaded.scene.exploration.strategy)
                .name(),
            _ => "none",
        };
        start_recording(
            &mut run,
            &loaded.scene.name,
            strategy,
            out,
            config.live.as_ref(),
        )?;
    }
    Ok(run)
}

/// The recording id of a run: the same scene, robot count and seed give the same id (and
/// recording); runs of one scene and seed with different robot counts (as a sweep makes) get
/// different ids, so that a viewer holding both keeps them apart.
pub fn recording_id(scene_name: &str, robots: usize, seed: u64) -> String {
    format!("rove-{scene_name}-{robots}robots-seed{seed}")
}

/// How frames travel to each recorder's thread: in batches of 8 (0.2 s of simulated time at
/// 40 Hz, one wake-up of the thread per batch), with up to 8 batches waiting (64 frames, 1.6 s).
/// A tick with maps or a full MCAP chunk takes a recorder several ticks to write, and the writer
/// threads share the cores with Rerun's own; with 4 frames waiting the simulation waited for them
/// about 1 s in 10 (office, 1 robot), with 64 hardly at all. Memory stays bounded: a frame is
/// about 5 KB per robot, shared by both queues, as are its maps (1 Hz).
pub const RECORD_QUEUE: SinkQueue = SinkQueue {
    batch_frames: 8,
    batches: 8,
};

/// The name and properties of a run's Rerun recording: `rove: <scene> (seed S, <strategy>)`
/// (and the robot count when more than one), and scene, seed, strategy and robots.
pub fn recording_label(
    scene_name: &str,
    strategy: &str,
    robots: usize,
    seed: u64,
) -> RecordingLabel {
    let team = if robots == 1 {
        String::new()
    } else {
        format!(", {robots} robots")
    };
    RecordingLabel {
        name: format!("rove: {scene_name} (seed {seed}, {strategy}{team})"),
        properties: vec![
            ("scene", scene_name.to_string()),
            ("seed", seed.to_string()),
            ("strategy", strategy.to_string()),
            ("robots", robots.to_string()),
        ],
    }
}

/// Adds the MCAP and Rerun recorders (`run.mcap`, `run.rrd` in `out`) to a run, each on a thread
/// of its own (a [`ThreadedSink`]), so that writing overlaps the simulation. `strategy` is the
/// exploration strategy's name (`none` without exploration), for the recordings' properties.
/// With `live`, the Rerun recording also streams to that viewer.
pub fn start_recording(
    run: &mut SimRun,
    scene_name: &str,
    strategy: &str,
    out: &Path,
    live: Option<&LiveView>,
) -> Result<()> {
    let id = recording_id(scene_name, run.robots.len(), run.seed);
    let label = recording_label(scene_name, strategy, run.robots.len(), run.seed);
    let mut metadata = BTreeMap::from([
        ("scene".to_string(), scene_name.to_string()),
        ("seed".to_string(), run.seed.to_string()),
        ("strategy".to_string(), strategy.to_string()),
        ("dt_secs".to_string(), run.sim.clock().dt_secs.to_string()),
        ("recording_id".to_string(), id.clone()),
    ]);
    for r in &run.robots {
        let h = r.model.half_extents_m();
        metadata.insert(
            format!("robot.{}.half_extents_m", r.name),
            format!("{},{}", h.x, h.y),
        );
    }
    let (mcap_path, rrd_path) = (out.join("run.mcap"), out.join("run.rrd"));
    let mcap = McapRecorder::create(&mcap_path, McapConfig::default(), metadata)?;
    let rerun = RerunRecorder::create(&rrd_path, &id, &label, RerunConfig::default(), live)?;
    let threaded = |path: &Path, sink: Box<dyn FrameSink>| {
        ThreadedSink::spawn(path.display().to_string(), RECORD_QUEUE, sink)
            .map(|s| Box::new(s) as Box<dyn FrameSink>)
    };
    let sinks = vec![
        threaded(&mcap_path, Box::new(mcap))?,
        threaded(&rrd_path, Box::new(rerun))?,
    ];
    run.sim.add_plugin(RecordPlugin::new(sinks));
    Ok(())
}

/// Waits for the recorders' threads, finishes both files, writes `record_stats.json`; returns
/// the summary line. The first error of the run or of finishing fails it (the other file is
/// still finished).
pub fn finish_recording(run: &mut SimRun, out: &Path) -> Result<String> {
    let mut recorders = run.sim.world.resource_mut::<Recorders>();
    let mut error = recorders.error.take();
    let sinks = recorders.take_sinks();
    let mut stats = None;
    for sink in sinks {
        match finish_sink(sink) {
            Ok(Some(mcap_stats)) => stats = Some(mcap_stats),
            Ok(None) => {}
            Err(err) => {
                error.get_or_insert(err);
            }
        }
    }
    if let Some(err) = error {
        return Err(err).context("recording failed");
    }
    let stats = stats.context("the MCAP recorder is missing")?;
    let rrd_bytes = std::fs::metadata(out.join("run.rrd"))
        .map(|m| m.len())
        .unwrap_or(0);
    let stats_path = out.join("record_stats.json");
    let json = json!({ "mcap": stats, "rrd_bytes": rrd_bytes });
    write_atomically(&stats_path, serde_json::to_string_pretty(&json)?.as_bytes())
        .with_context(|| format!("{}: cannot write", stats_path.display()))?;
    Ok(format!(
        "  recorded {} messages on {} topics in {} chunks: {} ({:.1} MB), {} ({:.1} MB); counts in {}",
        stats.messages,
        stats.messages_per_topic.len(),
        stats.chunks,
        out.join("run.mcap").display(),
        stats.file_bytes as f64 / 1e6,
        out.join("run.rrd").display(),
        rrd_bytes as f64 / 1e6,
        stats_path.display()
    ))
}

/// Waits for a recorder's thread (when it has one) and finishes its file; returns the MCAP
/// recorder's statistics.
fn finish_sink(sink: Box<dyn FrameSink>) -> Result<Option<McapStats>, RecordError> {
    let mut sink: Box<dyn Any> = match (sink as Box<dyn Any>).downcast::<ThreadedSink>() {
        Ok(threaded) => threaded.into_inner()?,
        Err(unthreaded) => unthreaded,
    };
    if let Some(m) = sink.downcast_mut::<McapRecorder>() {
        return m.finish().map(Some);
    }
    if let Some(r) = sink.downcast_mut::<RerunRecorder>() {
        r.finish()?;
        if let Some(warning) = r.live_warning() {
            eprintln!("warning: {warning} (the files are complete)");
        }
    }
    Ok(None)
}

/// Writes `metrics.json` and `traj.csv` for a finished run (and `slam_map.pgm/.yaml` and
/// `coverage.png` when it explored); returns the printed summary. The metrics are
/// [`run_metrics_json`]'s, the values the Python API's `Sim.metrics()` returns too.
pub fn finish_run(
    run: &mut SimRun,
    scene_name: &str,
    dt_secs: f64,
    wall_secs: f64,
    out: &std::path::Path,
) -> Result<String> {
    let metrics = run_metrics_json(run, scene_name, wall_secs);
    let robots = robot_metrics(run);
    let exploration = write_exploration_files(run, out)?;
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
    let f64_at = |value: &serde_json::Value, key: &str| value.get(key).and_then(|v| v.as_f64());
    let sim_secs = f64_at(&metrics, "sim_secs").unwrap_or(0.0);
    let outcome = metrics["outcome"].as_str().unwrap_or("time limit");
    let mut s = format!(
        "scene {scene_name} (seed {}): {} robots, {sim_secs:.1} s simulated in {wall_secs:.2} s wall ({:.0}x real time), ended by {outcome}\n",
        run.seed,
        robots.len(),
        sim_secs / wall_secs.max(1e-9)
    );
    for (name, m) in &robots {
        s.push_str(&format!(
            "  {name:<12} distance {:7.2} m  contacts {:3} (walls {}, robots {})  odometry error {:5.2} m  estimate error {:5.2} m{}\n",
            m.distance_m,
            m.contacts,
            m.wall_contacts,
            m.robot_contacts,
            m.odometry_error_m,
            m.estimate_error_m,
            if m.blocked_at_end { "  (blocked)" } else { "" }
        ));
    }
    if let Some(png) = exploration {
        let fmt_t = |t: Option<f64>| {
            t.map(|v| format!("{v:.1} s"))
                .unwrap_or_else(|| "never".into())
        };
        s.push_str(&format!(
            "  coverage {:.1}% of the reachable free area; T_90 {}, T_99 {}; overlap {:.2}; goals {}\n  wrote {}\n",
            f64_at(&metrics, "coverage").unwrap_or(0.0) * 100.0,
            fmt_t(f64_at(&metrics, "t90_secs")),
            fmt_t(f64_at(&metrics, "t99_secs")),
            f64_at(&metrics, "overlap").unwrap_or(0.0),
            metrics["goals_chosen"].as_u64().unwrap_or(0),
            png.display()
        ));
    }
    if let Some(events) = events_fired(run).filter(|e| !e.is_empty()) {
        s.push_str(&format!(
            "  events: {}\n",
            events
                .iter()
                .map(|(name, count, first, _)| if *count == 1 {
                    format!("{name} at {first:.1} s")
                } else {
                    format!("{name} {count} times from {first:.1} s")
                })
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let slam_error = &metrics["slam_error"];
    let slam_f64 = |key: &str| f64_at(slam_error, key).unwrap_or(f64::NAN);
    if let Some(rmse) = f64_at(slam_error, "position_rmse_m") {
        let slam_on = run
            .sim
            .world
            .contains_resource::<rove_systems::slam::system::SlamSettings>();
        let map = if slam_f64("map_precision").is_nan() {
            String::new()
        } else {
            format!(
                "; map precision {:.3}, recall {:.3}",
                slam_f64("map_precision"),
                slam_f64("map_recall")
            )
        };
        s.push_str(&format!(
            "  {} vs ground truth: position RMSE {:.3} m, heading RMSE {:.2} deg, ATE {:.3} m{map}\n",
            if slam_on {
                "SLAM estimate"
            } else {
                "dead-reckoned estimate (SLAM off)"
            },
            rmse,
            slam_f64("heading_rmse_deg"),
            slam_f64("ate_m"),
        ));
    }
    if let Some(alignment) = metrics.get("team_alignment").filter(|a| !a.is_null()) {
        let pairs: Vec<String> = alignment["pairs"]
            .as_array()
            .map(|pairs| {
                pairs
                    .iter()
                    .map(|p| {
                        let names = format!(
                            "{}-{}",
                            p["robots"][0].as_str().unwrap_or("?"),
                            p["robots"][1].as_str().unwrap_or("?")
                        );
                        match f64_at(p, "aligned_at_secs") {
                            Some(t) => format!(
                                "{names} at {t:.1} s ({:.3} m, {:.2} deg)",
                                f64_at(p, "error_m").unwrap_or(f64::NAN),
                                f64_at(p, "error_deg").unwrap_or(f64::NAN)
                            ),
                            None => format!("{names} never"),
                        }
                    })
                    .collect()
            })
            .unwrap_or_default();
        s.push_str(&format!(
            "  unknown starts: frames aligned {}\n",
            pairs.join(", ")
        ));
    }
    s.push_str(&format!(
        "  wrote {} and {}",
        metrics_path.display(),
        traj_path.display()
    ));
    Ok(s)
}

/// The final SLAM map (`slam_map.pgm/.yaml`) and the coverage plot (`coverage.png`), when the
/// run explored; returns the plot's path.
fn write_exploration_files(run: &SimRun, out: &std::path::Path) -> Result<Option<PathBuf>> {
    use crate::plot::{CoveragePlotOptions, write_coverage_png};
    let Some(state) = run
        .sim
        .world
        .get_resource::<rove_systems::explore::system::CoverageState>()
    else {
        return Ok(None);
    };
    if let Some(grid) = shared_map(run) {
        rove_engine::formats::nav2::write_map(grid, out, "slam_map")
            .map_err(|e| anyhow::anyhow!("cannot write the final SLAM map: {e}"))?;
    }
    let png = out.join("coverage.png");
    write_coverage_png(
        &png,
        state.tracker.samples(),
        &CoveragePlotOptions::default(),
    )?;
    Ok(Some(png))
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_schedule_of_rove_run_has_no_ambiguous_systems() {
        // Exploration, scripting (a spawn and a moved obstacle) and both recorders: everything
        // `rove run` can put into one schedule.
        let scene =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/office_join.ron");
        let loaded = crate::scene_arg::load_scene(Some(&scene)).expect("the shipped scene loads");
        let dir = tempfile::tempdir().expect("a temporary folder");
        let mut run = super::prepare_run(
            &loaded,
            &super::RunOptions::default(),
            dir.path(),
            &super::RunConfig {
                record: true,
                ..Default::default()
            },
        )
        .expect("the run builds");
        assert!(
            run.sim
                .world
                .contains_resource::<rove_systems::script::system::ScriptState>()
                && run
                    .sim
                    .world
                    .contains_resource::<rove_systems::explore::system::SharedMap>()
                && run
                    .sim
                    .world
                    .contains_resource::<rove_systems::record::Recorders>(),
            "scripting, exploration and recording are all on"
        );
        if let Err(err) = run.sim.check_ambiguities() {
            panic!("{err}");
        }
        super::finish_recording(&mut run, dir.path()).expect("the recorders finish");
    }

    use super::*;

    #[test]
    fn recording_ids_tell_robot_counts_and_seeds_apart() {
        let ids = [
            recording_id("office", 1, 1),
            recording_id("office", 4, 1),
            recording_id("office", 1, 2),
            recording_id("office_team", 1, 1),
        ];
        for (i, a) in ids.iter().enumerate() {
            for b in &ids[i + 1..] {
                assert_ne!(a, b);
            }
        }
        assert_eq!(recording_id("office", 4, 1), recording_id("office", 4, 1));
    }
}
