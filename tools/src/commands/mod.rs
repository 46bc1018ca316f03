//! One module per subcommand.

pub mod plan_bench;

use clap::Subcommand;

/// The subcommands of `rove`.
#[derive(Subcommand)]
pub enum Command {
    /// Runs a Moving AI scenario file through the grid planner: optimality and timing.
    #[command(name = "plan-bench")]
    PlanBench(plan_bench::Args),
}

/// Runs one subcommand.
pub fn dispatch(command: Command) -> anyhow::Result<()> {
    match command {
        Command::PlanBench(args) => plan_bench::run(args),
    }
}
