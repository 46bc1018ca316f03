//! `rove sweep SCENE... --seeds 1..20 --robots 1,2,4 --strategies a,b --out DIR`: the cross
//! product of scenes, strategies, robot counts and seeds as independent runs, several at a
//! time, one folder per run (the files of `rove run`), then over every completed run in `DIR`:
//! `summary.csv` / `summary.json` (one row per run), `aggregate.csv` / `aggregate.json` (per
//! scene, strategy and robot count: mean, std, min and max across seeds) and a coverage plot
//! per scene (`coverage_{scene}.png` and `.svg`); `rove report DIR` redraws those.
//!
//! A run's folder is `r{robots}-s{seed}`, prefixed by `{strategy}-` when `--strategies` is
//! given and by `{scene}-` when several scenes are. Each run is simulated on a rayon pool of its
//! own with one thread, so a run's results do not depend on `--jobs` (and runs are
//! deterministic whatever the thread count anyway). A run is complete when its `metrics.json`
//! exists and parses; `rove run` writes that file last and atomically, so a killed run is redone
//! by the next sweep and a complete one is skipped. A complete folder of another scene,
//! strategy, seed, robot count or duration limit is an error, not a skip. `--shard i/n` (0-based:
//! `0/n` .. `{n-1}/n`) runs only the runs whose index in the sweep's order (scene, strategy,
//! robots, then seed) is `i` modulo `n`.

use crate::commands::run::{RunConfig, execute_run};
use crate::scene_arg::load_scene;
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rove_engine::formats::nav2::write_atomically;
use rove_engine::scene::{LoadedScene, Strategy};
use rove_systems::setup::RunOptions;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Arguments of `rove sweep`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Scene files or shipped scene names; default: the embedded office scene.
    pub scenes: Vec<PathBuf>,
    /// Seeds: `A..B` (inclusive at both ends), a comma list, or both: `1..20`, `1,5,9`, `1..3,10`.
    #[arg(long)]
    pub seeds: String,
    /// Robot counts, the same syntax as --seeds: `1,2,4` (default: each scene's robots).
    #[arg(long)]
    pub robots: Option<String>,
    /// Exploration strategies, a comma list (`nearest,hungarian`) or `all` (default: each
    /// scene's own).
    #[arg(long)]
    pub strategies: Option<String>,
    /// Simulated duration limit of every run, seconds (default: the scene's).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Loop closure in every run, whatever the scenes say.
    #[arg(long, conflicts_with = "no_loop_closure")]
    pub loop_closure: bool,
    /// Hector SLAM alone in every run (no loop closure), whatever the scenes say.
    #[arg(long)]
    pub no_loop_closure: bool,
    /// Every run without known starts (`slam: (known_starts: false)`), whatever the scenes say.
    #[arg(long)]
    pub unknown_starts: bool,
    /// Runs at the same time (default: the available cores); each run uses one thread.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run only shard `i` of `n` (`i` from 0 to n-1): the runs whose index is i modulo n.
    #[arg(long)]
    pub shard: Option<String>,
    /// Output folder: one sub-folder per run plus the summary, aggregate and plots.
    #[arg(long)]
    pub out: PathBuf,
    /// Record every run (run.mcap, run.rrd); off by default in sweeps.
    #[arg(long)]
    pub record: bool,
    /// No progress bar and no summary line.
    #[arg(long, short)]
    pub quiet: bool,
}

/// One run of a sweep.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct RunKey {
    /// Index of the scene in the sweep's scene list.
    pub scene: usize,
    /// The strategy, when the sweep sets one (`None`: the scene's own).
    pub strategy: Option<StrategyKey>,
    /// Robot count.
    pub robots: usize,
    /// Seed.
    pub seed: u64,
}

/// A strategy as a sweep axis, ordered as given on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct StrategyKey {
    /// Position in `--strategies`.
    pub order: usize,
    /// The strategy.
    pub strategy: StrategyOrd,
}

/// [`Strategy`] with an order (by its position in [`Strategy::ALL`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StrategyOrd(pub Strategy);

impl PartialOrd for StrategyOrd {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for StrategyOrd {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        let index = |s: Strategy| Strategy::ALL.iter().position(|x| *x == s);
        index(self.0).cmp(&index(other.0))
    }
}

impl RunKey {
    /// The run's folder name inside the sweep folder: `r{robots}-s{seed}`, after
    /// `{strategy}-` when the sweep sets strategies and `{scene}-` when it has several scenes
    /// (`scene_prefix`).
    pub fn folder(&self, scene_prefix: Option<&str>) -> String {
        let mut name = String::new();
        if let Some(scene) = scene_prefix {
            name.push_str(scene);
            name.push('-');
        }
        if let Some(s) = self.strategy {
            name.push_str(s.strategy.0.name());
            name.push('-');
        }
        name.push_str(&format!("r{}-s{}", self.robots, self.seed));
        name
    }

    /// The strategy, when the sweep sets one.
    pub fn strategy(&self) -> Option<Strategy> {
        self.strategy.map(|s| s.strategy.0)
    }
}

/// A shard of a sweep: runs whose index is `index` modulo `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// 0-based shard index, below `count`.
    pub index: usize,
    /// Number of shards, at least 1.
    pub count: usize,
}

/// Parses `--strategies`: a comma list of names, or `all`.
pub fn parse_strategies(text: &str) -> Result<Vec<Strategy>> {
    if text.trim() == "all" {
        return Ok(Strategy::ALL.to_vec());
    }
    let mut out: Vec<Strategy> = Vec::new();
    for item in text.split(',') {
        let s =
            Strategy::from_name(item).map_err(|e| anyhow::anyhow!("--strategies {text}: {e}"))?;
        if !out.contains(&s) {
            out.push(s);
        }
    }
    Ok(out)
}

/// Parses `A..B` (inclusive), `A` and comma lists of them into a sorted list without repeats.
pub fn parse_list(flag: &str, text: &str) -> Result<Vec<u64>> {
    let mut values = Vec::new();
    let number = |s: &str| -> Result<u64> {
        s.trim().parse::<u64>().map_err(|_| {
            anyhow::anyhow!(
                "{flag} {text}: `{}` is not a non-negative whole number; write `A..B` (inclusive) or `A,B,C`",
                s.trim()
            )
        })
    };
    for item in text.split(',') {
        if item.trim().is_empty() {
            anyhow::bail!("{flag} {text}: an empty item; write `A..B` (inclusive) or `A,B,C`");
        }
        if let Some((low, high)) = item.split_once("..") {
            let (low, high) = (number(low)?, number(high.trim_start_matches('='))?);
            if low > high {
                anyhow::bail!(
                    "{flag} {text}: the range {low}..{high} is empty; write LOW..HIGH (both included)"
                );
            }
            if high - low >= 1_000_000 {
                anyhow::bail!("{flag} {text}: more than a million values; that is a typo");
            }
            values.extend(low..=high);
        } else {
            values.push(number(item)?);
        }
    }
    values.sort_unstable();
    values.dedup();
    Ok(values)
}

/// Parses `--shard i/n` (0-based `i`, `0 <= i < n`).
pub fn parse_shard(text: &str) -> Result<Shard> {
    let bad =
        || anyhow::anyhow!("--shard {text}: write INDEX/COUNT with 0 <= INDEX < COUNT, e.g. 0/4");
    let (i, n) = text.split_once('/').ok_or_else(bad)?;
    let index: usize = i.trim().parse().map_err(|_| bad())?;
    let count: usize = n.trim().parse().map_err(|_| bad())?;
    if count == 0 {
        anyhow::bail!("--shard {text}: the shard count must be at least 1");
    }
    if index >= count {
        anyhow::bail!(
            "--shard {text}: the index is 0-based and must be below {count} (0/{count} .. {}/{count})",
            count - 1
        );
    }
    Ok(Shard { index, count })
}

/// Every run of the sweep in its fixed order (scene, strategy, robot count, then seed; the
/// robot counts of each scene); a run's index is its position in this list.
pub fn plan_runs(
    robot_counts: &[Vec<usize>],
    strategies: &[Option<Strategy>],
    seeds: &[u64],
) -> Vec<RunKey> {
    let mut runs = Vec::new();
    for (scene, counts) in robot_counts.iter().enumerate() {
        for (order, strategy) in strategies.iter().enumerate() {
            for &robots in counts {
                for &seed in seeds {
                    runs.push(RunKey {
                        scene,
                        strategy: strategy.map(|s| StrategyKey {
                            order,
                            strategy: StrategyOrd(s),
                        }),
                        robots,
                        seed,
                    });
                }
            }
        }
    }
    runs.sort();
    runs.dedup();
    runs
}

/// The runs of `shard` (all when `None`).
pub fn shard_runs(runs: &[RunKey], shard: Option<Shard>) -> Vec<RunKey> {
    runs.iter()
        .enumerate()
        .filter(|(i, _)| shard.is_none_or(|s| i % s.count == s.index))
        .map(|(_, k)| *k)
        .collect()
}

/// The parsed `metrics.json` of a complete run folder, or `None` when the run is missing or
/// unfinished (no file, or one that does not parse).
pub fn completed_metrics(run_dir: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(run_dir.join("metrics.json")).ok()?;
    serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .filter(|v| v.is_object())
}

/// Runs `rove sweep`.
pub fn run(args: Args) -> Result<()> {
    let seeds = parse_list("--seeds", &args.seeds)?;
    let scenes: Vec<LoadedScene> = if args.scenes.is_empty() {
        vec![load_scene(None)?]
    } else {
        args.scenes
            .iter()
            .map(|p| load_scene(Some(p)))
            .collect::<Result<_>>()?
    };
    for (i, a) in scenes.iter().enumerate() {
        if let Some(b) = scenes[..i].iter().find(|b| b.scene.name == a.scene.name) {
            anyhow::bail!(
                "{} and {}: two scenes named `{}` in one sweep; their run folders would clash",
                b.path.display(),
                a.path.display(),
                a.scene.name
            );
        }
    }
    let robot_counts: Vec<Vec<usize>> = match &args.robots {
        Some(text) => {
            let counts = parse_list("--robots", text)?;
            if counts.contains(&0) {
                anyhow::bail!("--robots {text}: robot counts must be at least 1");
            }
            let counts: Vec<usize> = counts.into_iter().map(|n| n as usize).collect();
            vec![counts; scenes.len()]
        }
        None => scenes
            .iter()
            .map(|l| vec![l.scene.robots.len().max(1)])
            .collect(),
    };
    let strategies: Vec<Option<Strategy>> = match &args.strategies {
        Some(text) => parse_strategies(text)?.into_iter().map(Some).collect(),
        None => vec![None],
    };
    let shard = args.shard.as_deref().map(parse_shard).transpose()?;
    if let Some(d) = args.duration
        && !(d > 0.0 && d.is_finite())
    {
        anyhow::bail!("--duration {d}: give a positive number of seconds");
    }
    let jobs = match args.jobs {
        Some(0) => anyhow::bail!("--jobs 0: give at least 1"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let all = plan_runs(&robot_counts, &strategies, &seeds);
    let mine = shard_runs(&all, shard);
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create the sweep folder", args.out.display()))?;
    let prefix = |key: &RunKey| (scenes.len() > 1).then(|| scenes[key.scene].scene.name.clone());
    let folder = |key: &RunKey| key.folder(prefix(key).as_deref());

    let loop_closure =
        crate::commands::run::loop_closure_flag(args.loop_closure, args.no_loop_closure);
    let mut pending = Vec::new();
    let mut skipped = 0usize;
    for key in &mine {
        let dir = args.out.join(folder(key));
        match completed_metrics(&dir) {
            Some(m) => {
                let loaded = &scenes[key.scene];
                check_same_run(&dir, &m, loaded, key, args.duration, loop_closure)?;
                let want_known = !args.unknown_starts && loaded.scene.slam.known_starts;
                if m.get("team_alignment").is_some() == want_known {
                    anyhow::bail!(
                        "{}: holds a run {} known starts, and this sweep asks for one {}; sweep into another --out",
                        dir.display(),
                        if want_known { "without" } else { "with" },
                        if want_known { "with" } else { "without" }
                    );
                }
                skipped += 1;
            }
            None => pending.push(*key),
        }
    }

    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(pending.len() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} runs {msg}",
        )
        .expect("the progress template is valid"),
    );
    let config = RunConfig {
        record: args.record,
        ..Default::default()
    };
    let jobs_run = Jobs {
        scenes: &scenes,
        out: &args.out,
        duration_secs: args.duration,
        loop_closure,
        known_starts: args.unknown_starts.then_some(false),
        config: &config,
        folder: &folder,
    };
    let failures = run_all(&jobs_run, &pending, jobs, &bar);
    bar.finish_and_clear();

    let rows = write_summary(&args.out)?;
    if !args.quiet {
        let shard_text = shard
            .map(|s| format!(" (shard {}/{} of {} runs)", s.index, s.count, all.len()))
            .unwrap_or_default();
        let names: Vec<&str> = scenes.iter().map(|l| l.scene.name.as_str()).collect();
        println!(
            "sweep {}: {} runs{shard_text}: ran {}, skipped {skipped} already complete, failed {} ({} at a time)\n  {rows} completed runs in {}: summary.csv, aggregate.csv and coverage plots",
            names.join(", "),
            mine.len(),
            pending.len() - failures.len(),
            failures.len(),
            jobs.min(pending.len()).max(1),
            args.out.display(),
        );
    }
    if !failures.is_empty() {
        let list: Vec<String> = failures
            .iter()
            .map(|(k, e)| format!("{}: {e}", folder(k)))
            .collect();
        anyhow::bail!(
            "{} of {} runs failed: {}",
            failures.len(),
            pending.len(),
            list.join("; ")
        );
    }
    Ok(())
}

/// A complete folder must hold the run its name says, of this scene, strategy, duration limit
/// and loop-closure setting (`loop_closure`: the sweep's override of the scene's; not an older
/// sweep's).
fn check_same_run(
    dir: &Path,
    metrics: &serde_json::Value,
    loaded: &LoadedScene,
    key: &RunKey,
    duration_secs: Option<f64>,
    loop_closure: Option<bool>,
) -> Result<()> {
    let scene = loaded.scene.name.as_str();
    let dt_secs = loaded.scene.dt_secs;
    let duration_secs = duration_secs.unwrap_or(loaded.scene.duration_secs);
    let expected_ticks = rove_systems::setup::max_ticks(duration_secs, dt_secs);
    // (Folders from before `max_ticks` was recorded are taken as they are.)
    if let Some(found_ticks) = metrics.get("max_ticks").and_then(|v| v.as_u64())
        && found_ticks != expected_ticks
    {
        anyhow::bail!(
            "{}: holds a run with a {} s limit, not {duration_secs} s; sweep into another --out, or delete the folder to redo it",
            dir.display(),
            found_ticks as f64 * dt_secs
        );
    }
    let found_scene = metrics.get("scene").and_then(|v| v.as_str()).unwrap_or("");
    let found_seed = metrics.get("seed").and_then(|v| v.as_u64());
    let found_robots = metrics.get("robots").and_then(|v| v.as_u64());
    let found_strategy = metrics.get("strategy").and_then(|v| v.as_str());
    let strategy_differs = key
        .strategy()
        .is_some_and(|s| found_strategy != Some(s.name()));
    if found_scene != scene
        || found_seed != Some(key.seed)
        || found_robots != Some(key.robots as u64)
        || strategy_differs
    {
        anyhow::bail!(
            "{}: holds a run of scene `{found_scene}` (strategy {found_strategy:?}, seed {found_seed:?}, robots {found_robots:?}), not `{scene}` seed {} with {} robots{}; sweep into another --out",
            dir.display(),
            key.seed,
            key.robots,
            key.strategy()
                .map(|s| format!(" and strategy {}", s.name()))
                .unwrap_or_default()
        );
    }
    let want = loop_closure.unwrap_or(loaded.scene.slam.loop_closure);
    if let Some(found) = metrics.get("loop_closure").and_then(|v| v.as_bool())
        && found != want
    {
        anyhow::bail!(
            "{}: holds a run {} loop closure, and this sweep asks for one {}; sweep into another --out",
            dir.display(),
            if found { "with" } else { "without" },
            if want { "with" } else { "without" }
        );
    }
    Ok(())
}

/// What every run of a sweep shares.
struct Jobs<'a> {
    scenes: &'a [LoadedScene],
    out: &'a Path,
    duration_secs: Option<f64>,
    loop_closure: Option<bool>,
    known_starts: Option<bool>,
    config: &'a RunConfig,
    folder: &'a (dyn Fn(&RunKey) -> String + Sync),
}

/// Runs `pending` with `jobs` workers, each on a one-thread rayon pool; returns the failures in
/// run order.
fn run_all(
    shared: &Jobs<'_>,
    pending: &[RunKey],
    jobs: usize,
    bar: &ProgressBar,
) -> Vec<(RunKey, String)> {
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(pending.len()) {
            scope.spawn(|| {
                let pool = match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
                    Ok(pool) => pool,
                    Err(e) => {
                        let mut f = failures
                            .lock()
                            .expect("no worker panicked holding the lock");
                        f.push((
                            pending[0],
                            format!("cannot start a worker thread pool: {e}"),
                        ));
                        return;
                    }
                };
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(key) = pending.get(i) else { break };
                    let options = RunOptions {
                        robots: Some(key.robots),
                        seed: Some(key.seed),
                        duration_secs: shared.duration_secs,
                        trajectory_every_ticks: 0,
                        core_only: false,
                        strategy: key.strategy(),
                        loop_closure: shared.loop_closure,
                        known_starts: shared.known_starts,
                    };
                    let name = (shared.folder)(key);
                    let dir = shared.out.join(&name);
                    let loaded = &shared.scenes[key.scene];
                    let result = pool.install(|| {
                        execute_run(
                            loaded,
                            &options,
                            &dir,
                            shared.config,
                            &ProgressBar::hidden(),
                        )
                    });
                    match result {
                        Ok(report) => {
                            bar.set_message(format!("{name} done in {:.1} s", report.wall_secs))
                        }
                        // Reported once, with every other failure, when the sweep ends.
                        Err(e) => failures
                            .lock()
                            .expect("no worker panicked holding the lock")
                            .push((*key, format!("{e:#}"))),
                    }
                    bar.inc(1);
                }
            });
        }
    });
    let mut failures = failures
        .into_inner()
        .expect("no worker panicked holding the lock");
    failures.sort_by_key(|f| f.0);
    failures
}

/// One row of the sweep summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SummaryRow {
    /// The run's folder name.
    pub run: String,
    /// Scene name.
    pub scene: String,
    /// Exploration strategy.
    pub strategy: String,
    /// Seed.
    pub seed: u64,
    /// Robot count.
    pub robots: u64,
    /// Simulated time to 90% coverage, seconds (`None`: never).
    pub t90_secs: Option<f64>,
    /// Simulated time to 99% coverage, seconds (`None`: never).
    pub t99_secs: Option<f64>,
    /// Final coverage of the reachable free area, 0..1.
    pub coverage: Option<f64>,
    /// Distance driven by all robots, metres.
    pub distance_total_m: Option<f64>,
    /// Overlap: the robots' own coverage summed, minus the union.
    pub overlap: Option<f64>,
    /// Standard deviation of the robots' own coverage.
    pub coverage_std: Option<f64>,
    /// Times a wall stopped a robot.
    pub wall_contacts: Option<f64>,
    /// Times a robot stopped another.
    pub robot_contacts: Option<f64>,
    /// Seconds robots spent stalled (with a goal, not getting away from one spot).
    pub stalled_secs: Option<f64>,
    /// RMSE of the SLAM position estimate against ground truth, metres.
    pub slam_translation_rmse_m: Option<f64>,
    /// RMSE of the SLAM heading estimate against ground truth, degrees.
    pub slam_rotation_rmse_deg: Option<f64>,
    /// Absolute trajectory error (aligned RMSE), metres.
    pub ate_m: Option<f64>,
    /// Share of the run's map's occupied cells within 0.10 m of a true wall.
    pub map_precision: Option<f64>,
    /// Share of the visible true walls within 0.10 m of an occupied cell of the run's map.
    pub map_recall: Option<f64>,
    /// Wall-clock time of the run, seconds.
    pub wall_secs: Option<f64>,
    /// Why the run ended.
    pub outcome: String,
}

impl SummaryRow {
    /// The row of a run folder's `metrics.json`.
    pub fn from_metrics(run: &str, m: &serde_json::Value) -> Self {
        let f = |key: &str| m.get(key).and_then(|v| v.as_f64());
        let s = |key: &str| {
            m.get(key)
                .and_then(|v| v.as_str())
                .unwrap_or("")
                .to_string()
        };
        let slam = |key: &str| {
            m.get("slam_error")
                .and_then(|e| e.get(key))
                .and_then(|v| v.as_f64())
        };
        Self {
            run: run.to_string(),
            scene: s("scene"),
            strategy: s("strategy"),
            seed: m.get("seed").and_then(|v| v.as_u64()).unwrap_or(0),
            robots: m.get("robots").and_then(|v| v.as_u64()).unwrap_or(0),
            t90_secs: f("t90_secs"),
            t99_secs: f("t99_secs"),
            coverage: f("coverage"),
            distance_total_m: f("distance_total_m"),
            overlap: f("overlap"),
            coverage_std: f("coverage_std"),
            wall_contacts: f("wall_contacts"),
            robot_contacts: f("robot_contacts"),
            stalled_secs: m
                .get("stalled_secs")
                .and_then(|v| v.as_object())
                .map(|o| o.values().filter_map(|v| v.as_f64()).sum()),
            slam_translation_rmse_m: slam("position_rmse_m"),
            slam_rotation_rmse_deg: slam("heading_rmse_deg"),
            ate_m: slam("ate_m"),
            map_precision: slam("map_precision"),
            map_recall: slam("map_recall"),
            wall_secs: f("wall_secs"),
            outcome: s("outcome"),
        }
    }
}

/// The summary as CSV, one header line then one line per row; empty cells for "never" / absent.
pub fn summary_csv(rows: &[SummaryRow]) -> String {
    let mut out = String::from(
        "run,scene,strategy,seed,robots,t90_secs,t99_secs,coverage,distance_total_m,overlap,coverage_std,wall_contacts,robot_contacts,stalled_secs,slam_translation_rmse_m,slam_rotation_rmse_deg,ate_m,map_precision,map_recall,wall_secs,outcome\n",
    );
    let num = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
    for r in rows {
        let cells = [
            csv_field(&r.run),
            csv_field(&r.scene),
            csv_field(&r.strategy),
            r.seed.to_string(),
            r.robots.to_string(),
            num(r.t90_secs),
            num(r.t99_secs),
            num(r.coverage),
            num(r.distance_total_m),
            num(r.overlap),
            num(r.coverage_std),
            num(r.wall_contacts),
            num(r.robot_contacts),
            num(r.stalled_secs),
            num(r.slam_translation_rmse_m),
            num(r.slam_rotation_rmse_deg),
            num(r.ate_m),
            num(r.map_precision),
            num(r.map_recall),
            num(r.wall_secs),
            csv_field(&r.outcome),
        ];
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    out
}

fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

/// Writes `summary.csv` and `summary.json`, `aggregate.csv` and `aggregate.json` (atomically)
/// over every complete run in `sweep_dir`, and the coverage plots (a plot that cannot be drawn,
/// for want of a font, is a warning); returns the number of runs.
pub fn write_summary(sweep_dir: &Path) -> Result<usize> {
    let runs = crate::report::read_runs(sweep_dir)?;
    let rows: Vec<SummaryRow> = runs
        .iter()
        .map(|r| SummaryRow::from_metrics(&r.run, &r.metrics))
        .collect();
    let write = |name: &str, bytes: &[u8]| -> Result<()> {
        let path = sweep_dir.join(name);
        write_atomically(&path, bytes).with_context(|| format!("{}: cannot write", path.display()))
    };
    write("summary.csv", summary_csv(&rows).as_bytes())?;
    write(
        "summary.json",
        serde_json::to_string_pretty(&rows)?.as_bytes(),
    )?;
    let aggregate = crate::report::aggregate(&runs);
    write(
        "aggregate.csv",
        crate::report::aggregate_csv(&aggregate).as_bytes(),
    )?;
    write(
        "aggregate.json",
        serde_json::to_string_pretty(&aggregate)?.as_bytes(),
    )?;
    if let Err(e) = crate::report::write_coverage_plots(sweep_dir, &runs) {
        eprintln!("warning: no coverage plots: {e:#}");
    }
    Ok(rows.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_and_ranges_parse_inclusive_sorted_unique() {
        assert_eq!(parse_list("--seeds", "1..3").unwrap(), vec![1, 2, 3]);
        assert_eq!(parse_list("--seeds", "5,1..2,2").unwrap(), vec![1, 2, 5]);
        assert_eq!(parse_list("--seeds", "7").unwrap(), vec![7]);
        for bad in ["5..1", "a..3", "1,,2", "", "1..", "-1", "1.5"] {
            let err = parse_list("--seeds", bad).unwrap_err().to_string();
            assert!(err.starts_with("--seeds"), "{bad}: {err}");
        }
    }

    #[test]
    fn shards_are_zero_based_and_partition_the_runs() {
        assert_eq!(parse_shard("1/3").unwrap(), Shard { index: 1, count: 3 });
        for bad in ["3/2", "2/2", "0/0", "1", "a/2", "1/b"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
        let runs = plan_runs(&[vec![1, 2, 4]], &[None], &[1, 2, 3, 4, 5]);
        assert_eq!(runs.len(), 15);
        let mut union: Vec<RunKey> = (0..4)
            .flat_map(|i| shard_runs(&runs, Some(Shard { index: i, count: 4 })))
            .collect();
        union.sort();
        assert_eq!(
            union, runs,
            "the shards together are the whole sweep, once each"
        );
    }

    #[test]
    fn folders_name_the_scene_and_strategy_only_when_they_vary() {
        let strategies = parse_strategies("mmpf,nearest,mmpf").unwrap();
        assert_eq!(strategies, vec![Strategy::Mmpf, Strategy::Nearest]);
        assert_eq!(parse_strategies("all").unwrap(), Strategy::ALL.to_vec());
        let err = parse_strategies("nearest,spiral").unwrap_err().to_string();
        assert!(
            err.starts_with("--strategies nearest,spiral: unknown strategy `spiral`"),
            "{err}"
        );
        let axis: Vec<Option<Strategy>> = strategies.into_iter().map(Some).collect();
        let runs = plan_runs(&[vec![1], vec![2, 4]], &axis, &[3]);
        assert_eq!(runs.len(), 6);
        // In the order given: scene, then strategy as listed (mmpf before nearest), robots, seed.
        assert_eq!(runs[0].folder(Some("a")), "a-mmpf-r1-s3");
        assert_eq!(runs[1].folder(Some("a")), "a-nearest-r1-s3");
        assert_eq!(runs[2].folder(None), "mmpf-r2-s3");
        let plain = plan_runs(&[vec![1]], &[None], &[7]);
        assert_eq!(plain[0].folder(None), "r1-s7");
        assert_eq!(plain[0].strategy(), None);
    }

    #[test]
    fn csv_quotes_what_needs_it() {
        assert_eq!(csv_field("time limit"), "time limit");
        assert_eq!(csv_field("a, \"b\""), "\"a, \"\"b\"\"\"");
    }
}
