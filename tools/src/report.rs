//! What a finished sweep shows: the statistics across seeds per scene, strategy and robot count
//! ([`aggregate`]), a coverage-over-time plot per scene ([`write_coverage_plots`], PNG and SVG
//! with `plotters`), and the Markdown table of the README beside the Explore-Bench
//! nearest-frontier baseline ([`Baseline`], [`markdown_table`]).

use anyhow::{Context, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One run of a sweep, as read from its `metrics.json`.
#[derive(Clone, Debug, PartialEq)]
pub struct RunRecord {
    /// The run folder's name.
    pub run: String,
    /// Scene name.
    pub scene: String,
    /// Strategy name (`""` for runs from before strategies).
    pub strategy: String,
    /// Robot count.
    pub robots: u64,
    /// Seed.
    pub seed: u64,
    /// The run's `metrics.json`.
    pub metrics: serde_json::Value,
}

impl RunRecord {
    fn f(&self, key: &str) -> Option<f64> {
        self.metrics.get(key).and_then(|v| v.as_f64())
    }

    /// A figure of the run's `slam_error` section.
    fn slam(&self, key: &str) -> Option<f64> {
        self.metrics
            .get("slam_error")
            .and_then(|e| e.get(key))
            .and_then(|v| v.as_f64())
    }

    /// Simulated seconds the run lasted.
    pub fn sim_secs(&self) -> f64 {
        self.f("sim_secs").unwrap_or(0.0)
    }

    /// The duration limit, seconds (ticks allowed x the tick).
    pub fn limit_secs(&self) -> f64 {
        let ticks = self.f("max_ticks").unwrap_or(0.0);
        let dt = match (self.f("sim_secs"), self.f("ticks")) {
            (Some(s), Some(t)) if t > 0.0 => s / t,
            _ => 0.025,
        };
        ticks * dt
    }

    /// Coverage over time: (seconds, fraction).
    pub fn coverage_over_time(&self) -> Vec<(f64, f64)> {
        self.metrics
            .get("coverage_over_time")
            .and_then(|v| v.as_array())
            .map(|a| {
                a.iter()
                    .filter_map(|p| Some((p.get(0)?.as_f64()?, p.get(1)?.as_f64()?)))
                    .collect()
            })
            .unwrap_or_default()
    }

    /// Wall plus robot contacts.
    pub fn contacts(&self) -> f64 {
        self.f("wall_contacts").unwrap_or(0.0) + self.f("robot_contacts").unwrap_or(0.0)
    }
}

/// Every complete run directly inside `sweep_dir` (a folder with a `metrics.json` that parses),
/// sorted by scene, strategy, robots, seed and folder.
pub fn read_runs(sweep_dir: &Path) -> Result<Vec<RunRecord>> {
    let entries = std::fs::read_dir(sweep_dir)
        .with_context(|| format!("{}: cannot list the sweep folder", sweep_dir.display()))?;
    let mut runs = Vec::new();
    for entry in entries {
        let entry = entry.with_context(|| format!("{}: cannot list", sweep_dir.display()))?;
        let path = entry.path();
        if !path.is_dir() {
            continue;
        }
        let Some(m) = crate::commands::sweep::completed_metrics(&path) else {
            continue;
        };
        let s = |k: &str| m.get(k).and_then(|v| v.as_str()).unwrap_or("").to_string();
        let u = |k: &str| m.get(k).and_then(|v| v.as_u64()).unwrap_or(0);
        runs.push(RunRecord {
            run: entry.file_name().to_string_lossy().to_string(),
            scene: s("scene"),
            strategy: s("strategy"),
            robots: u("robots"),
            seed: u("seed"),
            metrics: m,
        });
    }
    runs.sort_by(|a, b| {
        (&a.scene, &a.strategy, a.robots, a.seed, &a.run).cmp(&(
            &b.scene,
            &b.strategy,
            b.robots,
            b.seed,
            &b.run,
        ))
    });
    Ok(runs)
}

/// Mean, standard deviation (population), min and max of the values there are.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Stats {
    /// How many values.
    pub n: usize,
    /// Their mean (`None` without values).
    pub mean: Option<f64>,
    /// Their standard deviation.
    pub std: Option<f64>,
    /// The smallest.
    pub min: Option<f64>,
    /// The largest.
    pub max: Option<f64>,
}

impl Stats {
    /// The statistics of `values`.
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        let spread = rove_systems::slam::relations::Stats::of(values);
        Self {
            n: values.len(),
            mean: Some(spread.mean),
            std: Some(spread.std),
            min: values.iter().copied().reduce(f64::min),
            max: values.iter().copied().reduce(f64::max),
        }
    }
}

/// The statistics of one (scene, strategy, robot count) across its seeds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AggregateRow {
    /// Scene name.
    pub scene: String,
    /// Strategy name.
    pub strategy: String,
    /// Robot count.
    pub robots: u64,
    /// Runs (seeds).
    pub runs: usize,
    /// Share of the runs that reached 90% coverage.
    pub reached_90: f64,
    /// Share that reached 98%.
    pub reached_98: f64,
    /// Share that reached 99%.
    pub reached_99: f64,
    /// T_90 over the runs that reached 90%, seconds.
    pub t90_secs: Stats,
    /// T_99 over the runs that reached 99%, seconds.
    pub t99_secs: Stats,
    /// Final coverage, 0..1.
    pub coverage: Stats,
    /// Distance driven by all robots, metres.
    pub distance_total_m: Stats,
    /// Overlap (sum of the robots' own coverage minus the union).
    pub overlap: Stats,
    /// Standard deviation of the robots' own coverage.
    pub coverage_std: Stats,
    /// Wall contacts per run.
    pub wall_contacts: Stats,
    /// Robot-robot contacts per run.
    pub robot_contacts: Stats,
    /// SLAM position RMSE, metres.
    pub slam_rmse_m: Stats,
    /// Absolute trajectory error (aligned RMSE), metres.
    pub ate_m: Stats,
    /// The run's map: share of occupied cells within 0.10 m of a true wall.
    pub map_precision: Stats,
    /// The run's map: share of the visible true walls it has within 0.10 m.
    pub map_recall: Stats,
    /// Contacts (walls and robots) per robot-minute over all these runs.
    pub contacts_per_robot_minute: f64,
}

/// The rows of [`AggregateRow`] of `runs`, in scene, strategy, robots order.
pub fn aggregate(runs: &[RunRecord]) -> Vec<AggregateRow> {
    let mut groups: BTreeMap<(String, String, u64), Vec<&RunRecord>> = BTreeMap::new();
    for r in runs {
        groups
            .entry((r.scene.clone(), r.strategy.clone(), r.robots))
            .or_default()
            .push(r);
    }
    groups
        .into_iter()
        .map(|((scene, strategy, robots), rs)| {
            let vals = |f: &dyn Fn(&RunRecord) -> Option<f64>| -> Vec<f64> {
                rs.iter().filter_map(|r| f(r)).collect()
            };
            let n = rs.len() as f64;
            let coverage = vals(&|r| r.f("coverage"));
            let share = |level: f64| coverage.iter().filter(|c| **c >= level).count() as f64 / n;
            let robot_minutes: f64 = rs
                .iter()
                .map(|r| r.robots as f64 * r.sim_secs() / 60.0)
                .sum();
            let contacts: f64 = rs.iter().map(|r| r.contacts()).sum();
            AggregateRow {
                scene,
                strategy,
                robots,
                runs: rs.len(),
                reached_90: vals(&|r| r.f("t90_secs")).len() as f64 / n,
                reached_98: share(0.98),
                reached_99: vals(&|r| r.f("t99_secs")).len() as f64 / n,
                t90_secs: Stats::of(&vals(&|r| r.f("t90_secs"))),
                t99_secs: Stats::of(&vals(&|r| r.f("t99_secs"))),
                coverage: Stats::of(&coverage),
                distance_total_m: Stats::of(&vals(&|r| r.f("distance_total_m"))),
                overlap: Stats::of(&vals(&|r| r.f("overlap"))),
                coverage_std: Stats::of(&vals(&|r| r.f("coverage_std"))),
                wall_contacts: Stats::of(&vals(&|r| r.f("wall_contacts"))),
                robot_contacts: Stats::of(&vals(&|r| r.f("robot_contacts"))),
                slam_rmse_m: Stats::of(&vals(&|r| r.slam("position_rmse_m"))),
                ate_m: Stats::of(&vals(&|r| r.slam("ate_m"))),
                map_precision: Stats::of(&vals(&|r| r.slam("map_precision"))),
                map_recall: Stats::of(&vals(&|r| r.slam("map_recall"))),
                contacts_per_robot_minute: contacts / robot_minutes.max(1e-9),
            }
        })
        .collect()
}

/// The aggregate as CSV: one line per row, each statistic as `_mean`, `_std`, `_min`, `_max`.
pub fn aggregate_csv(rows: &[AggregateRow]) -> String {
    let stats = [
        "t90_secs",
        "t99_secs",
        "coverage",
        "distance_total_m",
        "overlap",
        "coverage_std",
        "wall_contacts",
        "robot_contacts",
        "slam_rmse_m",
        "ate_m",
        "map_precision",
        "map_recall",
    ];
    let mut out = String::from(
        "scene,strategy,robots,runs,reached_90,reached_98,reached_99,contacts_per_robot_minute",
    );
    for s in stats {
        for k in ["mean", "std", "min", "max"] {
            out.push_str(&format!(",{s}_{k}"));
        }
    }
    out.push('\n');
    let num = |v: Option<f64>| v.map(|x| format!("{x:.4}")).unwrap_or_default();
    for r in rows {
        out.push_str(&format!(
            "{},{},{},{},{:.3},{:.3},{:.3},{:.4}",
            r.scene,
            r.strategy,
            r.robots,
            r.runs,
            r.reached_90,
            r.reached_98,
            r.reached_99,
            r.contacts_per_robot_minute
        ));
        for s in [
            &r.t90_secs,
            &r.t99_secs,
            &r.coverage,
            &r.distance_total_m,
            &r.overlap,
            &r.coverage_std,
            &r.wall_contacts,
            &r.robot_contacts,
            &r.slam_rmse_m,
            &r.ate_m,
            &r.map_precision,
            &r.map_recall,
        ] {
            for v in [s.mean, s.std, s.min, s.max] {
                out.push(',');
                out.push_str(&num(v));
            }
        }
        out.push('\n');
    }
    out
}

/// The Explore-Bench nearest-frontier figures of one map (`BASELINE.md`): steps (0.1 m moves,
/// so seconds at 1 m/s times ten) to 90% and 98% and the overlap, per robot count.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BaselineRow {
    /// Steps to 90% coverage, by robot count.
    pub steps_90: BTreeMap<u64, Option<f64>>,
    /// Steps to 98% coverage, by robot count.
    pub steps_98: BTreeMap<u64, Option<f64>>,
    /// Overlap, by robot count (none for one robot).
    pub overlap: BTreeMap<u64, f64>,
}

/// The baseline table, by map name (`corner`, `room`, ...).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Baseline {
    /// The rows.
    pub maps: BTreeMap<String, BaselineRow>,
    /// The file read.
    pub path: PathBuf,
}

impl Baseline {
    /// Reads the Markdown table of `BASELINE.md`: rows `| map | s90 / s98 | s90 / s98, overlap
    /// | s90 / s98, overlap |` for 1, 2 and 4 robots (`never ...` where a level was not reached).
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read the baseline", path.display()))?;
        Self::parse(&text, path)
    }

    /// Parses the text of `BASELINE.md` (see [`Baseline::read`]).
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let mut maps = BTreeMap::new();
        for (n, line) in text.lines().enumerate() {
            let cells: Vec<&str> = line
                .trim()
                .trim_matches('|')
                .split('|')
                .map(str::trim)
                .collect();
            if cells.len() != 4 || cells[0] == "map" || cells[0].starts_with("---") {
                continue;
            }
            let bad = |what: &str| {
                anyhow::anyhow!(
                    "{}:{}: {what}; expected `| map | s90 / s98 | s90 / s98, overlap | s90 / s98, overlap |`",
                    path.display(),
                    n + 1
                )
            };
            let steps = |t: &str| -> Result<Option<f64>> {
                let t = t.trim();
                if t.starts_with("never") {
                    return Ok(None);
                }
                t.parse::<f64>()
                    .map(Some)
                    .map_err(|_| bad(&format!("`{t}` is not a step count")))
            };
            let name = cells[0].split_whitespace().next().unwrap_or("").to_string();
            let mut row = BaselineRow::default();
            for (k, robots) in [1u64, 2, 4].into_iter().enumerate() {
                let cell = cells[k + 1];
                let (levels, overlap) = match cell.split_once(',') {
                    Some((l, o)) => (l, Some(o)),
                    None => (cell, None),
                };
                let (s90, s98) = levels
                    .split_once('/')
                    .ok_or_else(|| bad(&format!("`{cell}` has no `s90 / s98`")))?;
                row.steps_90.insert(robots, steps(s90)?);
                row.steps_98.insert(robots, steps(s98)?);
                if let Some(o) = overlap {
                    let o = o.trim();
                    let v = o
                        .parse::<f64>()
                        .map_err(|_| bad(&format!("`{o}` is not an overlap")))?;
                    row.overlap.insert(robots, v);
                }
            }
            maps.insert(name, row);
        }
        if maps.is_empty() {
            anyhow::bail!("{}: no baseline rows found", path.display());
        }
        Ok(Self {
            maps,
            path: path.to_path_buf(),
        })
    }

    /// The baseline row of a scene named `explore_bench_{map}` (or `{map}`).
    pub fn for_scene(&self, scene: &str) -> Option<&BaselineRow> {
        self.maps
            .get(scene.strip_prefix("explore_bench_").unwrap_or(scene))
    }
}

fn fmt_stat(s: &Stats, digits: usize) -> String {
    match (s.mean, s.min, s.max) {
        (Some(m), Some(lo), Some(hi)) => format!("{m:.digits$} ({lo:.digits$}-{hi:.digits$})"),
        _ => "never".to_string(),
    }
}

/// The geometric mean of `values` (`None` when empty).
pub fn geometric_mean(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    Some((values.iter().map(|v| v.ln()).sum::<f64>() / values.len() as f64).exp())
}

/// The README's tables: per strategy, the targets over the whole sweep; then every (map,
/// robots, strategy) beside the baseline.
pub fn markdown_table(
    runs: &[RunRecord],
    rows: &[AggregateRow],
    baseline: Option<&Baseline>,
) -> String {
    let mut out = String::new();
    let mut strategies: Vec<&str> = rows.iter().map(|r| r.strategy.as_str()).collect();
    strategies.sort_by_key(|s| {
        rove_engine::scene::Strategy::ALL
            .iter()
            .position(|x| x.name() == *s)
            .unwrap_or(usize::MAX)
    });
    strategies.dedup();
    out.push_str("| strategy | runs | reached 98% | reached 99% | runs without a wall contact | contacts per robot-minute | T_90 / baseline (1, 2, 4 robots; geometric mean) | overlap / baseline (2, 4 robots; mean) |\n|---|---|---|---|---|---|---|---|\n");
    for s in &strategies {
        let rs: Vec<&RunRecord> = runs.iter().filter(|r| r.strategy == *s).collect();
        let n = rs.len();
        let cov = |r: &RunRecord| r.f("coverage").unwrap_or(0.0);
        let r98 = rs.iter().filter(|r| cov(r) >= 0.98).count();
        let r99 = rs.iter().filter(|r| r.f("t99_secs").is_some()).count();
        let clean = rs
            .iter()
            .filter(|r| r.f("wall_contacts") == Some(0.0))
            .count();
        let minutes: f64 = rs
            .iter()
            .map(|r| r.robots as f64 * r.sim_secs() / 60.0)
            .sum();
        let contacts: f64 = rs.iter().map(|r| r.contacts()).sum();
        let mut speed = Vec::new();
        let mut overlap = Vec::new();
        for robots in [1u64, 2, 4] {
            let mut ratios = Vec::new();
            let mut overlaps = Vec::new();
            for row in rows
                .iter()
                .filter(|r| r.strategy == *s && r.robots == robots)
            {
                let Some(b) = baseline.and_then(|b| b.for_scene(&row.scene)) else {
                    continue;
                };
                // A run that never reached 90% counts with its time limit.
                let t90: Vec<f64> = runs
                    .iter()
                    .filter(|r| r.strategy == *s && r.robots == robots && r.scene == row.scene)
                    .map(|r| r.f("t90_secs").unwrap_or(r.limit_secs()))
                    .collect();
                if let (Some(Some(steps)), Some(mean)) =
                    (b.steps_90.get(&robots), Stats::of(&t90).mean)
                {
                    ratios.push(mean / (steps * 0.1));
                }
                if let (Some(bo), Some(o)) = (b.overlap.get(&robots), row.overlap.mean) {
                    overlaps.push(o / bo);
                }
            }
            speed.push(
                geometric_mean(&ratios)
                    .map(|g| format!("{g:.2}"))
                    .unwrap_or_else(|| "-".into()),
            );
            if robots > 1 {
                overlap.push(
                    Stats::of(&overlaps)
                        .mean
                        .map(|m| format!("{m:.2}"))
                        .unwrap_or_else(|| "-".into()),
                );
            }
        }
        out.push_str(&format!(
            "| {s} | {n} | {r98} ({:.0}%) | {r99} ({:.0}%) | {clean} ({:.0}%) | {:.3} | {} | {} |\n",
            100.0 * r98 as f64 / n.max(1) as f64,
            100.0 * r99 as f64 / n.max(1) as f64,
            100.0 * clean as f64 / n.max(1) as f64,
            contacts / minutes.max(1e-9),
            speed.join(", "),
            overlap.join(", "),
        ));
    }
    out.push_str("\n| map | robots | strategy | T_90 s, mean (min-max) | reached 90 / 98 / 99% | final coverage, mean (min) | distance m | overlap | wall / robot contacts | SLAM RMSE m | Explore-Bench nearest: T_90 s, T_98 s, overlap |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let b = baseline.and_then(|b| b.for_scene(&r.scene));
        let base = b
            .map(|b| {
                let s = |v: Option<&Option<f64>>| match v {
                    Some(Some(steps)) => format!("{:.1}", steps * 0.1),
                    _ => "never".into(),
                };
                format!(
                    "{}, {}, {}",
                    s(b.steps_90.get(&r.robots)),
                    s(b.steps_98.get(&r.robots)),
                    b.overlap
                        .get(&r.robots)
                        .map(|o| format!("{o:.2}"))
                        .unwrap_or_else(|| "-".into())
                )
            })
            .unwrap_or_else(|| "-".into());
        out.push_str(&format!(
            "| {} | {} | {} | {} | {:.0} / {:.0} / {:.0}% | {:.1}% ({:.1}%) | {:.0} | {:.2} | {:.0} / {:.0} | {:.3} | {base} |\n",
            r.scene.strip_prefix("explore_bench_").unwrap_or(&r.scene),
            r.robots,
            r.strategy,
            fmt_stat(&r.t90_secs, 1),
            100.0 * r.reached_90,
            100.0 * r.reached_98,
            100.0 * r.reached_99,
            100.0 * r.coverage.mean.unwrap_or(0.0),
            100.0 * r.coverage.min.unwrap_or(0.0),
            r.distance_total_m.mean.unwrap_or(0.0),
            r.overlap.mean.unwrap_or(0.0),
            r.wall_contacts.mean.unwrap_or(0.0) * r.runs as f64,
            r.robot_contacts.mean.unwrap_or(0.0) * r.runs as f64,
            r.slam_rmse_m.mean.unwrap_or(f64::NAN),
        ));
    }
    out
}

/// The font the plots are labelled with: `$ROVE_FONT`, else the first of the usual system
/// sans-serif TrueType fonts found.
fn load_font() -> Result<&'static [u8]> {
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Some(p) = std::env::var_os("ROVE_FONT") {
        candidates.push(PathBuf::from(p));
    }
    for p in [
        "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
        "/usr/share/fonts/TTF/DejaVuSans.ttf",
        "/usr/share/fonts/dejavu/DejaVuSans.ttf",
        "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
        "/usr/share/fonts/liberation/LiberationSans-Regular.ttf",
        "/usr/share/fonts/truetype/noto/NotoSans-Regular.ttf",
        "/usr/share/fonts/noto/NotoSans-Regular.ttf",
        "/Library/Fonts/Arial.ttf",
        "C:\\Windows\\Fonts\\arial.ttf",
    ] {
        candidates.push(PathBuf::from(p));
    }
    for p in &candidates {
        if let Ok(bytes) = std::fs::read(p) {
            return Ok(Box::leak(bytes.into_boxed_slice()));
        }
    }
    anyhow::bail!(
        "no TrueType font to label the plots with: set ROVE_FONT to a .ttf file, or install one (Debian: fonts-dejavu-core)"
    )
}

fn register_font() -> Result<()> {
    static REGISTERED: std::sync::OnceLock<std::result::Result<(), String>> =
        std::sync::OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            let bytes = load_font().map_err(|e| e.to_string())?;
            plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, bytes)
                .map_err(|_| "the font file is not a TrueType font".to_string())
        })
        .clone()
        .map_err(|e| anyhow::anyhow!(e))
}

/// One line of a coverage plot: the mean over the runs of a strategy and robot count at each
/// second, with the min-max band (a run that ended early keeps its final coverage).
#[derive(Clone, Debug, PartialEq)]
pub struct CoverageBand {
    /// Legend text.
    pub label: String,
    /// Seconds.
    pub t: Vec<f64>,
    /// Mean, min and max coverage, percent.
    pub mean: Vec<f64>,
    /// Min.
    pub min: Vec<f64>,
    /// Max.
    pub max: Vec<f64>,
}

/// The coverage bands of `runs` (one scene), one per strategy and robot count.
pub fn coverage_bands(runs: &[&RunRecord]) -> Vec<CoverageBand> {
    let mut groups: BTreeMap<(String, u64), Vec<&RunRecord>> = BTreeMap::new();
    for r in runs {
        groups
            .entry((r.strategy.clone(), r.robots))
            .or_default()
            .push(r);
    }
    groups
        .into_iter()
        .map(|((strategy, robots), rs)| {
            let end = rs
                .iter()
                .map(|r| r.limit_secs().max(r.sim_secs()))
                .fold(0.0, f64::max);
            let series: Vec<Vec<(f64, f64)>> = rs.iter().map(|r| r.coverage_over_time()).collect();
            let steps = end.ceil() as usize;
            let mut band = CoverageBand {
                label: format!(
                    "{} {} robot{}",
                    if strategy.is_empty() {
                        "default"
                    } else {
                        &strategy
                    },
                    robots,
                    if robots == 1 { "" } else { "s" }
                ),
                t: Vec::new(),
                mean: Vec::new(),
                min: Vec::new(),
                max: Vec::new(),
            };
            let mut cursor = vec![0usize; series.len()];
            for k in 0..=steps {
                let t = k as f64;
                let mut vals = Vec::with_capacity(series.len());
                for (s, c) in series.iter().zip(cursor.iter_mut()) {
                    while *c + 1 < s.len() && s[*c + 1].0 <= t {
                        *c += 1;
                    }
                    vals.push(s.get(*c).filter(|p| p.0 <= t).map_or(0.0, |p| p.1) * 100.0);
                }
                let st = Stats::of(&vals);
                band.t.push(t);
                band.mean.push(st.mean.unwrap_or(0.0));
                band.min.push(st.min.unwrap_or(0.0));
                band.max.push(st.max.unwrap_or(0.0));
            }
            band
        })
        .collect()
}

/// Draws the bands of one scene into `backend`'s drawing area.
fn draw_bands<DB: plotters::prelude::DrawingBackend>(
    root: plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    scene: &str,
    bands: &[CoverageBand],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    use plotters::prelude::*;
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("drawing the plot: {e}");
    root.fill(&WHITE).map_err(err)?;
    let end = bands
        .iter()
        .filter_map(|b| b.t.last().copied())
        .fold(1.0, f64::max);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("Coverage over time: {scene} (mean of the seeds, band: min to max)"),
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..end, 0.0..100.0)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("simulated time (s)")
        .y_desc("coverage (% of the reachable free area)")
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(err)?;
    for (i, b) in bands.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let mut polygon: Vec<(f64, f64)> = b.t.iter().copied().zip(b.max.iter().copied()).collect();
        polygon.extend(b.t.iter().copied().zip(b.min.iter().copied()).rev());
        chart
            .draw_series(std::iter::once(Polygon::new(
                polygon,
                color.mix(0.15).filled(),
            )))
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                b.t.iter().copied().zip(b.mean.iter().copied()),
                color.stroke_width(2),
            ))
            .map_err(err)?
            .label(b.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Writes `coverage_{scene}.png` and `.svg` into `dir` for every scene of `runs`; returns the
/// files written.
pub fn write_coverage_plots(dir: &Path, runs: &[RunRecord]) -> Result<Vec<PathBuf>> {
    use plotters::prelude::*;
    register_font()?;
    let mut scenes: Vec<&str> = runs.iter().map(|r| r.scene.as_str()).collect();
    scenes.dedup();
    let mut written = Vec::new();
    for scene in scenes {
        let rs: Vec<&RunRecord> = runs.iter().filter(|r| r.scene == scene).collect();
        let bands = coverage_bands(&rs);
        let png = dir.join(format!("coverage_{scene}.png"));
        let svg = dir.join(format!("coverage_{scene}.svg"));
        // Drawn to temporary files renamed at the end, so a failure leaves the old plots.
        let png_tmp = dir.join(format!(".coverage_{scene}.png.tmp"));
        let svg_tmp = dir.join(format!(".coverage_{scene}.svg.tmp"));
        {
            let mut buffer = vec![0u8; 1100 * 650 * 3];
            {
                let root = BitMapBackend::with_buffer(&mut buffer, (1100, 650)).into_drawing_area();
                draw_bands(root, scene, &bands)?;
            }
            image::save_buffer_with_format(
                &png_tmp,
                &buffer,
                1100,
                650,
                image::ColorType::Rgb8,
                image::ImageFormat::Png,
            )
            .with_context(|| format!("{}: cannot write", png.display()))?;
        }
        {
            let root = SVGBackend::new(&svg_tmp, (1100, 650)).into_drawing_area();
            draw_bands(root, scene, &bands)?;
        }
        for (tmp, path) in [(&png_tmp, &png), (&svg_tmp, &svg)] {
            std::fs::rename(tmp, path)
                .with_context(|| format!("{}: cannot write", path.display()))?;
            written.push(path.clone());
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(
        scene: &str,
        strategy: &str,
        robots: u64,
        seed: u64,
        coverage: &[(f64, f64)],
    ) -> RunRecord {
        let last = coverage.last().copied().unwrap_or((0.0, 0.0));
        let t = |level: f64| coverage.iter().find(|p| p.1 >= level).map(|p| p.0);
        RunRecord {
            run: format!("{strategy}-r{robots}-s{seed}"),
            scene: scene.into(),
            strategy: strategy.into(),
            robots,
            seed,
            metrics: serde_json::json!({
                "coverage": last.1,
                "t90_secs": t(0.9),
                "t99_secs": t(0.99),
                "sim_secs": last.0,
                "ticks": (last.0 / 0.025).round(),
                "max_ticks": 24000,
                "overlap": 0.5,
                "wall_contacts": seed - 1,
                "robot_contacts": 0,
                "distance_total_m": 100.0,
                "coverage_over_time": coverage.iter().map(|p| vec![p.0, p.1]).collect::<Vec<_>>(),
            }),
        }
    }

    #[test]
    fn statistics_across_seeds_count_what_was_reached() {
        let runs = vec![
            run(
                "explore_bench_corner",
                "nearest",
                2,
                1,
                &[(0.0, 0.1), (50.0, 0.95), (100.0, 0.995)],
            ),
            run(
                "explore_bench_corner",
                "nearest",
                2,
                2,
                &[(0.0, 0.1), (70.0, 0.92), (600.0, 0.97)],
            ),
        ];
        let rows = aggregate(&runs);
        assert_eq!(rows.len(), 1);
        let r = &rows[0];
        assert_eq!(r.runs, 2);
        assert_eq!(r.reached_90, 1.0);
        assert_eq!(r.reached_99, 0.5);
        assert_eq!(r.t90_secs.mean, Some(60.0));
        assert_eq!(r.t90_secs.min, Some(50.0));
        assert_eq!(r.t90_secs.std, Some(10.0));
        assert_eq!(r.t99_secs.n, 1);
        // One contact over 2 robots x (100 + 600) s.
        let expected = 1.0 / (2.0 * 700.0 / 60.0);
        assert!((r.contacts_per_robot_minute - expected).abs() < 1e-9);
        let csv = aggregate_csv(&rows);
        assert_eq!(csv.lines().count(), 2);
        assert!(
            csv.lines()
                .nth(1)
                .unwrap()
                .starts_with("explore_bench_corner,nearest,2,2,1.000,0.500,0.500")
        );
        // The band holds the final value of a run that ended early.
        let refs: Vec<&RunRecord> = runs.iter().collect();
        let bands = coverage_bands(&refs);
        assert_eq!(bands.len(), 1);
        let b = &bands[0];
        assert_eq!(b.t.len(), 601);
        assert!((b.max[300] - 99.5).abs() < 1e-9 && (b.min[300] - 92.0).abs() < 1e-9);
    }

    #[test]
    fn the_baseline_table_parses_and_a_bad_cell_names_its_line() {
        let text = "# title\n\n| map | 1 robot | 2 robots | 4 robots |\n|---|---|---|---|\n| corner | 782 / 1280 | 776 / 1287, 0.96 | 352 / 418, 1.13 |\n| room_with_corner | 1222 / never (stalls at 93.5%) | 743 / 1089, 0.30 | 396 / 787, 1.62 |\n";
        let b = Baseline::parse(text, Path::new("BASELINE.md")).unwrap();
        let corner = b.for_scene("explore_bench_corner").unwrap();
        assert_eq!(corner.steps_90[&1], Some(782.0));
        assert_eq!(corner.overlap[&4], 1.13);
        assert_eq!(b.maps["room_with_corner"].steps_98[&1], None);
        let bad = "| corner | 782 | 776 / 1287, 0.96 | 352 / 418, 1.13 |\n";
        let err = Baseline::parse(bad, Path::new("B.md"))
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("B.md:1:"), "{err}");
        assert_eq!(geometric_mean(&[1.0, 4.0]), Some(2.0));
    }

    #[test]
    fn plots_are_written_for_every_scene() {
        let dir = tempfile::tempdir().unwrap();
        let runs = vec![
            run("a", "nearest", 1, 1, &[(0.0, 0.1), (50.0, 0.95)]),
            run("b", "hungarian", 2, 1, &[(0.0, 0.1), (40.0, 0.99)]),
        ];
        match write_coverage_plots(dir.path(), &runs) {
            Ok(files) => {
                assert_eq!(files.len(), 4);
                let png = image::open(dir.path().join("coverage_a.png")).unwrap();
                assert_eq!((png.width(), png.height()), (1100, 650));
                let svg = std::fs::read_to_string(dir.path().join("coverage_b.svg")).unwrap();
                assert!(svg.contains("simulated time (s)") && svg.contains("hungarian 2 robots"));
            }
            Err(e) if e.to_string().contains("no TrueType font") => {
                println!("skipped: {e}");
            }
            Err(e) => panic!("{e:#}"),
        }
    }
}
