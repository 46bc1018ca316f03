//! `rove view RUN`: opens a finished run's recording (`RUN/run.rrd`, or an `.rrd` file) in the
//! Rerun viewer, or with `--web` serves it in Rerun's web viewer on localhost and prints the
//! page's URL. The viewer is the `rerun` CLI of `pip install rerun-sdk==0.36.3` (see
//! [`crate::viewer`]).

use crate::viewer::{self, DEFAULT_GRPC_PORT};
use anyhow::{Context, Result, bail};
use std::path::PathBuf;

/// Arguments of `rove view`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// A run folder (with run.rrd) or an .rrd file.
    pub run: PathBuf,
    /// Serve the recording in Rerun's web viewer on localhost (print its URL; Ctrl-C stops it)
    /// instead of opening the native viewer.
    #[arg(long)]
    pub web: bool,
    /// The web page's port (with --web).
    #[arg(long, default_value_t = 9090, requires = "web")]
    pub port: u16,
    /// The port the web viewer reads the recording from (with --web).
    #[arg(long, default_value_t = DEFAULT_GRPC_PORT, requires = "web")]
    pub grpc_port: u16,
}

/// Runs `rove view`.
pub fn run(args: Args) -> Result<()> {
    let rrd = viewer::recording_of(&args.run)?;
    let cli = viewer::find_rerun()?;
    if !args.web {
        let status = std::process::Command::new(&cli.path)
            .arg(&rrd)
            .status()
            .with_context(|| format!("cannot start `{} {}`", cli.path.display(), rrd.display()))?;
        if !status.success() {
            bail!("the viewer ended with {status}");
        }
        return Ok(());
    }
    if args.port == args.grpc_port {
        bail!(
            "--port and --grpc-port must differ (both are {})",
            args.port
        );
    }
    let mut server = viewer::serve_web(&cli, &rrd, args.port, args.grpc_port)?;
    println!("{}", viewer::web_url(args.port, args.grpc_port));
    eprintln!(
        "serving {} in Rerun's web viewer: open the URL above in a browser; Ctrl-C stops it",
        rrd.display()
    );
    let status = server.wait()?;
    if !status.success() {
        bail!("the web viewer ended with {status}");
    }
    Ok(())
}
