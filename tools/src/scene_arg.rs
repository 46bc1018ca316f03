//! Finding the scene a command was given: a path, the name of a shipped scene, or nothing (the
//! embedded default, so `rove run` works with no file and no `../shared`).

use anyhow::Result;
use rove_engine::scene::LoadedScene;
use std::path::{Path, PathBuf};

/// The default scene's text, embedded at build time.
pub const EMBEDDED_OFFICE: &str = include_str!("../../scenes/office.ron");

/// Loads the scene named on the command line, or the embedded default.
pub fn load_scene(arg: Option<&Path>) -> Result<LoadedScene> {
    let Some(arg) = arg else {
        return Ok(LoadedScene::from_text(
            Path::new("<embedded>/office.ron"),
            EMBEDDED_OFFICE.to_string(),
        )?);
    };
    if arg.exists() {
        return Ok(LoadedScene::from_file(arg)?);
    }
    // A bare name: look in ./scenes/ and next to the workspace the binary was built from.
    let name = arg.to_string_lossy();
    if !name.contains('/') {
        let file = if name.ends_with(".ron") {
            name.to_string()
        } else {
            format!("{name}.ron")
        };
        for dir in [
            PathBuf::from("scenes"),
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes"),
        ] {
            let candidate = dir.join(&file);
            if candidate.exists() {
                return Ok(LoadedScene::from_file(&candidate)?);
            }
        }
        if name == "office" {
            return load_scene(None);
        }
    }
    anyhow::bail!(
        "{}: no such scene file; give a path to a .ron scene or the name of one in scenes/",
        arg.display()
    )
}
