//! `rove scene check FILE...`: validate scenes without running them.

use crate::scene_arg::load_scene;
use anyhow::Result;
use clap::Subcommand;
use rove_systems::setup::{RunOptions, build_simulation};
use std::path::PathBuf;

/// Scene subcommands.
#[derive(Subcommand)]
pub enum SceneCommand {
    /// Parse a scene, build its world, check every robot's start (with its crowd, or as many robots as its events name if more) and compile its scripts; exit non-zero on the first problem.
    Check {
        /// Scene files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
}

/// Runs a scene subcommand.
pub fn run(cmd: SceneCommand) -> Result<()> {
    match cmd {
        SceneCommand::Check { files } => {
            for file in files {
                let loaded = load_scene(Some(&file))?;
                // With as many robots as the events name (a scene may name one that only
                // `--robots N` adds), so that their start poses are checked too.
                let needed = loaded.robots_events_need();
                let default = loaded
                    .scene
                    .crowd
                    .map_or(loaded.scene.robots.len(), |c| c.robots);
                let options = RunOptions {
                    robots: (needed > default).then_some(needed),
                    ..Default::default()
                };
                let run = build_simulation(&loaded, &options)?;
                let world = run
                    .sim
                    .world
                    .resource::<rove_engine::components::WorldGeometry>();
                let truth = run
                    .sim
                    .world
                    .resource::<rove_engine::components::GroundTruthMap>();
                let s = &loaded.scene;
                let timeline =
                    if s.events.is_empty() && s.doors.is_empty() && s.obstacles.is_empty() {
                        String::new()
                    } else {
                        format!(
                            ", {} doors, {} obstacles, {} events (scripts compiled)",
                            s.doors.len(),
                            s.obstacles.len(),
                            s.events.len()
                        )
                    };
                println!(
                    "{}: ok: scene \"{}\", {} robots, {} wall segments, {:.1} m^2 reachable free area{timeline}",
                    file.display(),
                    loaded.scene.name,
                    run.robots.len(),
                    world.0.segments().len(),
                    truth.free_cells as f64 * (truth.grid.geometry.cell_m as f64).powi(2)
                );
            }
            Ok(())
        }
    }
}
