//! One module per subcommand.

pub mod bench;
pub mod replay;
pub mod run;
pub mod scene;

use clap::Subcommand;

/// The subcommands of `rove`.
#[derive(Subcommand)]
pub enum Command {
    /// Run a scene headless and write its metrics and trajectories.
    Run(run::Args),
    /// Convert a recorded MCAP (rove's or ROS 2's) into a Rerun recording.
    Replay(replay::Args),
    /// Work with scene files.
    #[command(subcommand)]
    Scene(scene::SceneCommand),
    /// Benchmarks that print a table.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// Runs one subcommand.
pub fn dispatch(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Run(args) => run::run(args),
        Command::Replay(args) => replay::run(args),
        Command::Scene(cmd) => scene::run(cmd),
        Command::Bench(cmd) => bench::run(cmd),
    }
}
