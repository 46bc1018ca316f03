//! The Rerun viewer behind `rove run --viewer`/`--connect` and `rove view`: the `rerun` CLI of
//! the pip package `rerun-sdk`, of the version rove's recordings are written with (viewers of
//! another minor version may not read them). It is found as `$ROVE_RERUN` or as `rerun` on PATH.

use crate::record::LiveView;
use anyhow::{Context, Result, bail};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// The version of the `rerun` crate rove records with; the viewer must share its minor version.
pub const RERUN_VERSION: &str = "0.36.3";

/// The port rerun's viewers and servers take gRPC streams on by default.
pub const DEFAULT_GRPC_PORT: u16 = 9876;

/// How to get a matching viewer, for the errors that lack one.
pub fn install_hint() -> String {
    format!(
        "install the viewer with `pip install rerun-sdk=={RERUN_VERSION}` (it puts `rerun` on PATH), or point ROVE_RERUN at a `rerun` {RERUN_VERSION} executable"
    )
}

/// A `rerun` executable that was found and answered with a matching version.
#[derive(Clone, Debug)]
pub struct RerunCli {
    /// The executable.
    pub path: PathBuf,
    /// What `rerun --version` said, e.g. `0.36.3`.
    pub version: String,
}

/// Finds the viewer (`$ROVE_RERUN`, else `rerun` on PATH) and checks its version.
pub fn find_rerun() -> Result<RerunCli> {
    let path = std::env::var_os("ROVE_RERUN")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("rerun"));
    let output = match Command::new(&path).arg("--version").output() {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => bail!(
            "no Rerun viewer: `{}` was not found; {}",
            path.display(),
            install_hint()
        ),
        Err(e) => {
            return Err(e).with_context(|| format!("cannot run `{} --version`", path.display()));
        }
    };
    let text = String::from_utf8_lossy(&output.stdout);
    let version = parse_version(&text).with_context(|| {
        format!(
            "`{} --version` printed {:?}, not a rerun-cli version; {}",
            path.display(),
            text.trim(),
            install_hint()
        )
    })?;
    if !same_minor(&version, RERUN_VERSION) {
        bail!(
            "`{}` is Rerun {version}, but rove records with Rerun {RERUN_VERSION}; {}",
            path.display(),
            install_hint()
        );
    }
    Ok(RerunCli { path, version })
}

/// The version in `rerun --version`'s answer (`rerun-cli 0.36.3 (features...) ...`).
fn parse_version(text: &str) -> Option<String> {
    let mut words = text.split_whitespace();
    while let Some(word) = words.next() {
        if word == "rerun-cli" {
            return words.next().map(str::to_string);
        }
    }
    None
}

/// Whether two `major.minor.patch` versions share major and minor.
fn same_minor(a: &str, b: &str) -> bool {
    fn minor(v: &str) -> Vec<&str> {
        v.split('.').take(2).collect()
    }
    minor(a).len() == 2 && minor(a) == minor(b)
}

/// The gRPC proxy URL of a viewer on this machine.
pub fn local_url(port: u16) -> String {
    format!("rerun+http://127.0.0.1:{port}/proxy")
}

/// Checks a `--connect` URL and says (on stderr) when nothing answers there yet: the run goes
/// on and writes its files either way.
pub fn connect(url: &str) -> Result<LiveView> {
    let parsed: rerun::external::re_uri::ProxyUri = url.parse().map_err(|e| {
        anyhow::anyhow!(
            "--connect {url}: not a Rerun viewer URL ({e}); expected one like {}",
            local_url(DEFAULT_GRPC_PORT)
        )
    })?;
    let origin = parsed.origin;
    let reachable =
        std::net::ToSocketAddrs::to_socket_addrs(&(origin.host.to_string(), origin.port))
            .ok()
            .and_then(|mut addrs| addrs.next())
            .is_some_and(|addr| TcpStream::connect_timeout(&addr, Duration::from_secs(2)).is_ok());
    if !reachable {
        eprintln!(
            "warning: nothing answers at {url} yet; the run goes on (and writes its files), and streams there once a viewer listens"
        );
    }
    Ok(LiveView {
        url: url.to_string(),
    })
}

/// Starts a viewer listening on `port` (or uses the one already listening there) and returns
/// where to stream.
pub fn spawn_live(port: u16) -> Result<LiveView> {
    let cli = find_rerun()?;
    let options = rerun::SpawnOptions {
        port,
        executable_path: Some(cli.path.display().to_string()),
        ..Default::default()
    };
    let spawned = rerun::spawn(&options)
        .with_context(|| format!("cannot start the viewer `{}`", cli.path.display()))?;
    Ok(LiveView {
        url: local_url(spawned.port),
    })
}

/// The recording of a run folder (`DIR/run.rrd`), or the `.rrd` file itself.
pub fn recording_of(run: &Path) -> Result<PathBuf> {
    let rrd = if run.is_dir() {
        run.join("run.rrd")
    } else {
        run.to_path_buf()
    };
    if rrd.is_file() {
        return Ok(rrd);
    }
    let mcap = rrd.with_extension("mcap");
    if mcap.is_file() {
        bail!(
            "{}: no Rerun recording here, but there is {}; make one with `rove replay {}`",
            rrd.display(),
            mcap.display(),
            mcap.display()
        );
    }
    bail!(
        "{}: no Rerun recording (expected a run folder with run.rrd, or an .rrd file; `rove run` writes them unless --no-record)",
        rrd.display()
    )
}

/// The page of a web viewer on `web_port` that reads the gRPC server on `grpc_port`.
pub fn web_url(web_port: u16, grpc_port: u16) -> String {
    let source = local_url(grpc_port)
        .replace('+', "%2B")
        .replace(':', "%3A")
        .replace('/', "%2F");
    format!("http://127.0.0.1:{web_port}/?url={source}")
}

/// Serves `rrd` in Rerun's web viewer: the page on `web_port`, the data from a gRPC server on
/// `grpc_port`, both on localhost; returns the server once both answer.
pub fn serve_web(cli: &RerunCli, rrd: &Path, web_port: u16, grpc_port: u16) -> Result<Child> {
    let mut child = Command::new(&cli.path)
        .arg("--serve-web")
        .args(["--bind", "127.0.0.1"])
        .args(["--web-viewer-port", &web_port.to_string()])
        .args(["--port", &grpc_port.to_string()])
        .arg(rrd)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot start `{} --serve-web`", cli.path.display()))?;
    let deadline = Instant::now() + Duration::from_secs(30);
    let answers = |port: u16| {
        TcpStream::connect_timeout(
            &SocketAddr::from(([127, 0, 0, 1], port)),
            Duration::from_millis(200),
        )
        .is_ok()
    };
    loop {
        if let Some(status) = child.try_wait()? {
            let mut why = String::new();
            if let Some(mut err) = child.stderr.take() {
                std::io::Read::read_to_string(&mut err, &mut why).ok();
            }
            bail!(
                "the web viewer stopped at once ({status}): {}",
                last_lines(&why, 3)
            );
        }
        if answers(web_port) && answers(grpc_port) {
            return Ok(child);
        }
        if Instant::now() > deadline {
            child.kill().ok();
            bail!(
                "the web viewer did not listen on ports {web_port} and {grpc_port} within 30 s (are they taken? choose others with --port and --grpc-port)"
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The last `n` non-empty lines of `text`, joined (rerun's log lines carry colour codes: dropped).
fn last_lines(text: &str, n: usize) -> String {
    let plain: String = strip_ansi(text);
    let lines: Vec<&str> = plain.lines().filter(|l| !l.trim().is_empty()).collect();
    lines[lines.len().saturating_sub(n)..].join(" | ")
}

fn strip_ansi(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for c in chars.by_ref() {
                if c.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn versions_are_read_from_rerun_cli_and_compared_by_minor() {
        let text = "rerun-cli 0.36.3 (base web_viewer) [rustc 1.95.0] x86_64-unknown-linux-gnu";
        assert_eq!(parse_version(text).as_deref(), Some("0.36.3"));
        assert_eq!(parse_version("Python 3.11"), None);
        assert!(same_minor("0.36.1", "0.36.3"));
        assert!(!same_minor("0.37.0", "0.36.3"));
        assert!(!same_minor("0", "0.36.3"));
    }

    #[test]
    fn the_web_page_names_its_grpc_source() {
        assert_eq!(
            web_url(9090, 9877),
            "http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9877%2Fproxy"
        );
    }

    #[test]
    fn a_run_folder_without_a_recording_says_what_to_do() {
        let dir = tempfile::tempdir().unwrap();
        let err = recording_of(dir.path()).unwrap_err().to_string();
        assert!(
            err.contains("run.rrd") && err.contains("--no-record"),
            "{err}"
        );
        std::fs::write(dir.path().join("run.mcap"), b"").unwrap();
        let err = recording_of(dir.path()).unwrap_err().to_string();
        assert!(err.contains("rove replay"), "{err}");
        std::fs::write(dir.path().join("run.rrd"), b"").unwrap();
        assert_eq!(
            recording_of(dir.path()).unwrap(),
            dir.path().join("run.rrd")
        );
    }

    #[test]
    fn colour_codes_are_dropped_from_the_viewer_s_last_words() {
        let text = "\u{1b}[2mline one\u{1b}[0m\n\n\u{1b}[31mError: port taken\u{1b}[0m\n";
        assert_eq!(last_lines(text, 1), "Error: port taken");
        assert_eq!(last_lines(text, 5), "line one | Error: port taken");
    }
}
