//! The `rove` command-line tool's subcommands, as a library so that tests and other tools can
//! call them in-process. Each subcommand is one small module in `commands/`.

pub mod commands;
pub mod plot;
pub mod record;
pub mod report;
pub mod scene_arg;

use anyhow::Context;
use std::path::Path;

/// Writes `bytes` to `path` so that the file is either its old self or complete, never half
/// written: into a temporary file beside it, flushed to disk, then renamed over it. A process
/// killed in between leaves at most the temporary file (`.<name>.tmp`), which the next write
/// replaces.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    use std::io::Write;
    let name = path
        .file_name()
        .with_context(|| format!("{}: not a file path", path.display()))?;
    let tmp = path.with_file_name(format!(".{}.tmp", name.to_string_lossy()));
    let write = || -> std::io::Result<()> {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    };
    write().with_context(|| format!("{}: cannot write", path.display()))
}
