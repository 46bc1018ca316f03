//! Finding the scene a command was given: a path, the name of a shipped scene, or nothing (the
//! embedded default, so `rove run` works with no file and no `../shared`). The lookup itself is
//! [`rove_engine::scene::load_scene`], shared with the Python API.

use anyhow::Result;
use rove_engine::scene::LoadedScene;
use std::path::Path;

/// The default scene's text, embedded at build time.
pub use rove_engine::scene::EMBEDDED_OFFICE;

/// Loads the scene named on the command line, or the embedded default.
pub fn load_scene(arg: Option<&Path>) -> Result<LoadedScene> {
    Ok(rove_engine::scene::load_scene(arg)?)
}
