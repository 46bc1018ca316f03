//! One module per subcommand.

pub mod slam;

use clap::Subcommand;

/// The subcommands of `rove`.
#[derive(Subcommand)]
pub enum Command {
    /// Hector SLAM over a CARMEN log: map, trajectory and (with relations) the accuracy metric.
    Slam(slam::Args),
}

/// Runs one subcommand.
pub fn dispatch(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Slam(args) => slam::run(args),
    }
}
