//! `rove replay RUN.mcap --rrd OUT.rrd`: an MCAP of ROS 2 messages into a Rerun recording.

use anyhow::Result;
use std::path::PathBuf;

/// Arguments of `rove replay`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// The MCAP file (rove's `run.mcap`, or a ROS 2 recording with the supported types).
    pub mcap: PathBuf,
    /// The Rerun recording to write (default: the MCAP's path with `.rrd`).
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    /// Skip topics with unsupported schemas instead of failing.
    #[arg(long)]
    pub skip_unknown: bool,
}

/// Runs `rove replay`.
pub fn run(args: Args) -> Result<()> {
    let rrd = args
        .rrd
        .clone()
        .unwrap_or_else(|| args.mcap.with_extension("rrd"));
    let stats = crate::record::replay(&args.mcap, &rrd, args.skip_unknown)?;
    let total: u64 = stats.messages_per_topic.values().sum();
    println!(
        "{}: {} messages on {} topics, robots [{}]{} -> {}",
        args.mcap.display(),
        total,
        stats.messages_per_topic.len(),
        stats.robots.join(", "),
        if stats.skipped > 0 {
            format!(", {} skipped", stats.skipped)
        } else {
            String::new()
        },
        rrd.display()
    );
    Ok(())
}
