//! The `rove` command-line tool's subcommands, as a library so that tests and other tools can
//! call them in-process. Each subcommand is one small module in `commands/`.

pub mod commands;
pub mod plot;
pub mod record;
pub mod report;
pub mod scene_arg;
pub mod viewer;
