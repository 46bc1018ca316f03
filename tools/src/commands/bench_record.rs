//! `rove bench record`: what recording costs. Each scene runs in alternating pairs, with the
//! recorders and without (`--no-record`), one run at a time as `rove run` runs (all cores), and
//! two at a time as `rove sweep --jobs 2` runs (one thread each). The table shows the median
//! over the pairs of the wall time and of the process's CPU time (user + sys, every thread, from
//! `/proc/self/stat`) per run, and the median of the pairs' ratios.

use crate::commands::run::{RunConfig, execute_run};
use crate::scene_arg::load_scene;
use anyhow::{Context, Result, bail};
use indicatif::ProgressBar;
use rove_engine::scene::LoadedScene;
use rove_systems::planning::bench::median;
use rove_systems::setup::RunOptions;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `rove bench record`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Scenes (files or shipped names); default: the office with 1 robot and office_team.
    pub scenes: Vec<PathBuf>,
    /// Pairs of runs (with and without recording, in alternating order) per row.
    #[arg(long, default_value_t = 5)]
    pub pairs: usize,
    /// Runs at once: 1 (as `rove run`, on every core) and 2 (as `rove sweep --jobs 2`, one
    /// thread each), comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = [1usize, 2])]
    pub jobs: Vec<usize>,
    /// Simulated seconds per run (default: the scene's).
    #[arg(long)]
    pub duration: Option<f64>,
}

/// The process's CPU time so far (user + sys of every thread), seconds: fields 14 and 15 of
/// `/proc/self/stat`, in the kernel's fixed 100 ticks per second.
pub fn process_cpu_secs() -> Result<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").context("/proc/self/stat")?;
    // The command name (field 2) may hold spaces: the fields after it follow its ')'.
    let rest = stat
        .rsplit_once(')')
        .map(|(_, rest)| rest)
        .context("/proc/self/stat: no ')' after the command name")?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // `rest` starts at field 3 (state): utime is field 14, stime field 15.
    let ticks = |i: usize| -> Result<f64> {
        fields
            .get(i - 3)
            .and_then(|f| f.parse::<f64>().ok())
            .with_context(|| format!("/proc/self/stat: field {i} is not a number"))
    };
    Ok((ticks(14)? + ticks(15)?) / 100.0)
}

/// One batch of `jobs` runs at once: wall and CPU seconds per run.
struct Sample {
    wall_secs: f64,
    cpu_secs: f64,
}

/// Runs `jobs` copies of `loaded` at once (one alone runs on the global pool, as `rove run`;
/// several each on a one-thread pool, as `rove sweep` runs them).
fn batch(
    loaded: &LoadedScene,
    options: &RunOptions,
    record: bool,
    jobs: usize,
    out: &Path,
) -> Result<Sample> {
    let config = RunConfig {
        record,
        ..Default::default()
    };
    let run_one = |k: usize| -> Result<()> {
        let dir = out.join(format!("{}-{k}", if record { "on" } else { "off" }));
        execute_run(loaded, options, &dir, &config, &ProgressBar::hidden())?;
        std::fs::remove_dir_all(&dir).ok();
        Ok(())
    };
    let (cpu0, started) = (process_cpu_secs()?, Instant::now());
    if jobs == 1 {
        run_one(0)?;
    } else {
        std::thread::scope(|scope| -> Result<()> {
            let handles: Vec<_> = (0..jobs)
                .map(|k| {
                    let run_one = &run_one;
                    scope.spawn(move || -> Result<()> {
                        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
                        pool.install(|| run_one(k))
                    })
                })
                .collect();
            for h in handles {
                h.join().map_err(|_| anyhow::anyhow!("a run panicked"))??;
            }
            Ok(())
        })?;
    }
    Ok(Sample {
        wall_secs: started.elapsed().as_secs_f64(),
        cpu_secs: (process_cpu_secs()? - cpu0) / jobs as f64,
    })
}

/// A row: a scene at a job count, the medians over its pairs (seconds per run).
#[derive(Debug, Clone, PartialEq)]
struct Row {
    scene: String,
    jobs: usize,
    wall_off: f64,
    wall_on: f64,
    cpu_off: f64,
    cpu_on: f64,
    /// Median over the pairs of wall(on) / wall(off) - 1.
    wall_overhead: f64,
    /// Median over the pairs of cpu(on) / cpu(off) - 1.
    cpu_overhead: f64,
}

/// Measures one row.
fn measure(loaded: &LoadedScene, args: &Args, jobs: usize, out: &Path) -> Result<Row> {
    let options = RunOptions {
        duration_secs: args.duration,
        ..Default::default()
    };
    let (mut on, mut off) = (Vec::new(), Vec::new());
    for pair in 0..args.pairs {
        // Alternate which goes first, so a drift of the machine's speed cancels out.
        let order = if pair % 2 == 0 {
            [true, false]
        } else {
            [false, true]
        };
        for record in order {
            let sample = batch(loaded, &options, record, jobs, out)?;
            if record {
                on.push(sample);
            } else {
                off.push(sample);
            }
        }
    }
    let col =
        |v: &[Sample], f: fn(&Sample) -> f64| median(&mut v.iter().map(f).collect::<Vec<_>>());
    let ratios = |f: fn(&Sample) -> f64| {
        median(
            &mut on
                .iter()
                .zip(&off)
                .map(|(a, b)| f(a) / f(b).max(1e-9) - 1.0)
                .collect::<Vec<_>>(),
        )
    };
    Ok(Row {
        scene: loaded.scene.name.clone(),
        jobs,
        wall_overhead: ratios(|s| s.wall_secs),
        cpu_overhead: ratios(|s| s.cpu_secs),
        wall_off: col(&off, |s| s.wall_secs),
        wall_on: col(&on, |s| s.wall_secs),
        cpu_off: col(&off, |s| s.cpu_secs),
        cpu_on: col(&on, |s| s.cpu_secs),
    })
}

/// Runs `rove bench record`.
pub fn run(args: Args) -> Result<()> {
    if args.pairs == 0 {
        bail!("--pairs 0: a row needs at least one pair of runs");
    }
    if args.jobs.contains(&0) {
        bail!("--jobs 0: a batch needs at least one run");
    }
    let scenes = if args.scenes.is_empty() {
        vec![None, Some(PathBuf::from("office_team"))]
    } else {
        args.scenes.iter().cloned().map(Some).collect()
    };
    let out = tempfile::tempdir().context("cannot make a temporary folder for the runs")?;
    println!(
        "recording cost: median of {} alternating pairs with and without recording; per run; CPU = user + sys of every thread",
        args.pairs
    );
    println!(
        "{:<14} {:>4} {:>11} {:>11} {:>8} {:>11} {:>11} {:>8}",
        "scene", "jobs", "wall off s", "wall on s", "wall +%", "cpu off s", "cpu on s", "cpu +%"
    );
    for scene in &scenes {
        let loaded = load_scene(scene.as_deref())?;
        for &jobs in &args.jobs {
            let row = measure(&loaded, &args, jobs, out.path())?;
            println!(
                "{:<14} {:>4} {:>11.2} {:>11.2} {:>+8.1} {:>11.2} {:>11.2} {:>+8.1}",
                row.scene,
                row.jobs,
                row.wall_off,
                row.wall_on,
                100.0 * row.wall_overhead,
                row.cpu_off,
                row.cpu_on,
                100.0 * row.cpu_overhead
            );
        }
    }
    println!("target: at most +10% CPU and +10% wall with 2 jobs (issue 19)");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_time_grows_with_work_done() {
        // A fixed amount of work (about 0.3 s of one core), however loaded the machine is.
        let before = process_cpu_secs().unwrap();
        let mut x = 0u64;
        for i in 0..300_000_000u64 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(i));
        }
        std::hint::black_box(x);
        let spent = process_cpu_secs().unwrap() - before;
        assert!(spent >= 0.05, "{spent} s of CPU for 3e8 multiply-adds");
    }
}
