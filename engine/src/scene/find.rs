//! Finding a scene from what a user typed: a path, the name of a shipped scene, or nothing (the
//! embedded default, so a run works with no file at hand). Shared by the `rove` CLI and the
//! Python API, so both accept the same names and fail with the same messages.

use super::{LoadedScene, SceneError};
use std::path::{Path, PathBuf};

/// The default scene's text, embedded at build time.
pub const EMBEDDED_OFFICE: &str = include_str!("../../../scenes/office.ron");

/// Loads the scene `arg` names, or the embedded office scene for `None`. A path that exists is
/// read; a bare name (`office_team`, `corner.ron`) is looked up in `./scenes/` and in the
/// `scenes/` folder of the source tree this crate was built from; `office` falls back to the
/// embedded copy. Anything else is [`SceneError::NotFound`].
pub fn load_scene(arg: Option<&Path>) -> Result<LoadedScene, SceneError> {
    let Some(arg) = arg else {
        return LoadedScene::from_text(
            Path::new("<embedded>/office.ron"),
            EMBEDDED_OFFICE.to_string(),
        );
    };
    if arg.exists() {
        return LoadedScene::from_file(arg);
    }
    let name = arg.to_string_lossy();
    if !name.contains('/') {
        let file = if name.ends_with(".ron") {
            name.to_string()
        } else {
            format!("{name}.ron")
        };
        for dir in shipped_scene_dirs() {
            let candidate = dir.join(&file);
            if candidate.exists() {
                return LoadedScene::from_file(&candidate);
            }
        }
        if name == "office" {
            return load_scene(None);
        }
    }
    Err(SceneError::NotFound {
        path: arg.to_path_buf(),
    })
}

/// Where bare scene names are looked up, in order: `./scenes/`, then the source tree's.
pub fn shipped_scene_dirs() -> [PathBuf; 2] {
    [
        PathBuf::from("scenes"),
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes"),
    ]
}
