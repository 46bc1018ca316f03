//! The `rove` command-line tool.

mod commands;

use clap::Parser;

/// rove: autonomous 2D robot exploration, simulated.
#[derive(Parser)]
#[command(name = "rove", version, about)]
struct Cli {
    #[command(subcommand)]
    command: commands::Command,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match commands::dispatch(cli.command) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
