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
    /// Accepted for old scripts: topics of unsupported types are always skipped (and listed).
    #[arg(long, hide = true)]
    pub skip_unknown: bool,
}

/// Runs `rove replay`: prints what was converted on stdout, and on stderr one line per
/// skipped topic, the bad messages and a truncated end.
pub fn run(args: Args) -> Result<()> {
    let rrd = args
        .rrd
        .clone()
        .unwrap_or_else(|| args.mcap.with_extension("rrd"));
    let stats = crate::record::replay(&args.mcap, &rrd)?;
    let input = args.mcap.display();
    for (topic, t) in &stats.skipped_topics {
        eprintln!(
            "{input}: skipped topic {topic} ({} messages of \"{}\", encoding {}: not a supported type)",
            t.messages, t.schema, t.encoding
        );
    }
    if stats.bad_messages > 0 {
        eprintln!(
            "{input}: skipped {} messages that do not decode, first: {}",
            stats.bad_messages,
            stats.bad_examples.join("; ")
        );
    }
    if stats.scans_without_pose > 0 {
        eprintln!(
            "{input}: {} scans drawn at the origin: no transform reaches their frame",
            stats.scans_without_pose
        );
    }
    if let Some(why) = &stats.truncated {
        eprintln!(
            "{input}: warning: the file ends early (truncated or damaged): replayed up to its last complete chunk; {why}"
        );
    }
    let total: u64 = stats.messages_per_topic.values().sum();
    println!(
        "{input}: {} messages on {} topics, robots [{}]{} -> {}",
        total,
        stats.messages_per_topic.len(),
        stats.robots.join(", "),
        if stats.skipped() > 0 {
            format!(", {} skipped", stats.skipped())
        } else {
            String::new()
        },
        rrd.display()
    );
    Ok(())
}
