//! One module per subcommand.

use clap::Subcommand;

/// The subcommands of `rove`.
#[derive(Subcommand)]
pub enum Command {}

/// Runs one subcommand.
pub fn dispatch(command: Command) -> anyhow::Result<()> {
    match command {}
}
