//! The `rove` command-line tool.

use clap::Parser;

/// rove: autonomous 2D robot exploration, simulated. No ROS, Gazebo or RViz needed.
#[derive(Parser)]
#[command(name = "rove", version, about)]
struct Cli {
    #[command(subcommand)]
    command: rove_tools::commands::Command,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match rove_tools::commands::dispatch(cli.command) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
