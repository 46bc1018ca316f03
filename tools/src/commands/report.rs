//! `rove report DIR [--baseline BASELINE.md]`: redraws a finished sweep's summary, aggregate
//! and coverage plots, and prints (and writes to `DIR/table.md`) its Markdown tables, beside
//! the Explore-Bench nearest-frontier figures when a baseline file is given.

use anyhow::{Context, Result};
use rove_engine::formats::nav2::write_atomically;
use std::path::PathBuf;

/// Arguments of `rove report`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// The sweep folder (`rove sweep --out`).
    pub dir: PathBuf,
    /// The Explore-Bench baseline (`../shared/data/explore-bench/BASELINE.md`) to compare with.
    #[arg(long)]
    pub baseline: Option<PathBuf>,
}

/// Runs `rove report`.
pub fn run(args: Args) -> Result<()> {
    let runs = crate::report::read_runs(&args.dir)?;
    if runs.is_empty() {
        anyhow::bail!(
            "{}: no complete run (a folder with a metrics.json) to report on",
            args.dir.display()
        );
    }
    crate::commands::sweep::write_summary(&args.dir)?;
    crate::report::write_coverage_plots(&args.dir, &runs)?;
    let baseline = args
        .baseline
        .as_deref()
        .map(crate::report::Baseline::read)
        .transpose()?;
    let rows = crate::report::aggregate(&runs);
    let table = crate::report::markdown_table(&runs, &rows, baseline.as_ref());
    let path = args.dir.join("table.md");
    write_atomically(&path, table.as_bytes())
        .with_context(|| format!("{}: cannot write", path.display()))?;
    print!("{table}");
    eprintln!(
        "{} runs: {} summary.csv, aggregate.csv, table.md and coverage_*.png/svg",
        runs.len(),
        args.dir.display()
    );
    Ok(())
}
