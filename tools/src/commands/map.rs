//! `rove map export SCENE_OR_RUN --out DIR`: a scene's ground-truth world, or a run's final SLAM
//! map, as a Nav2 map_server map (binary PGM + YAML, written atomically).

use crate::scene_arg::load_scene;
use anyhow::{Context, Result};
use rove_engine::formats::nav2;
use rove_engine::grid::OccupancyGrid;
use rove_engine::math::Real;
use rove_engine::scene::BuiltWorld;
use rove_systems::setup::GROUND_TRUTH_MARGIN_M;
use std::path::{Path, PathBuf};

/// The subcommands of `rove map`.
#[derive(clap::Subcommand, Debug)]
pub enum MapCommand {
    /// Write a scene's ground truth or a run's final SLAM map as a Nav2 map (PGM + YAML).
    Export(ExportArgs),
}

/// Arguments of `rove map export`.
#[derive(clap::Args, Debug, Clone)]
pub struct ExportArgs {
    /// A scene (path or name of a scene in scenes/), or a run folder written by `rove run`.
    pub source: PathBuf,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Cell size of a scene's rasterised ground truth, metres (default 0.05; a map-based scene
    /// keeps its map's own cells unless this is given). Not for run folders.
    #[arg(long)]
    pub resolution: Option<Real>,
    /// File stem: writes `<name>.pgm` and `<name>.yaml`.
    #[arg(long, default_value = "map")]
    pub name: String,
}

/// Runs `rove map ...`.
pub fn run(command: MapCommand) -> Result<()> {
    match command {
        MapCommand::Export(args) => {
            let yaml = export(&args)?;
            println!("wrote {}", yaml.display());
            Ok(())
        }
    }
}

/// Cell size of an exported scene ground truth when none is given, metres.
pub const DEFAULT_RESOLUTION_M: Real = 0.05;

/// Does `rove map export`; returns the written YAML's path.
pub fn export(args: &ExportArgs) -> Result<PathBuf> {
    if let Some(r) = args.resolution
        && !(r > 0.0 && r.is_finite())
    {
        anyhow::bail!("--resolution must be a positive number of metres, found {r}");
    }
    if args.name.is_empty() || args.name.contains(['/', '\\']) {
        anyhow::bail!("--name must be a plain file stem, found `{}`", args.name);
    }
    let grid = if args.source.is_dir() {
        if args.resolution.is_some() {
            anyhow::bail!(
                "{}: --resolution applies to scenes; a run's SLAM map keeps its own cells",
                args.source.display()
            );
        }
        run_slam_map(&args.source)?
    } else {
        let loaded = load_scene(Some(&args.source))?;
        let built = loaded.build_world()?;
        ground_truth_grid(&built, args.resolution)
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create the output folder", args.out.display()))?;
    Ok(nav2::write_map(&grid, &args.out, &args.name)?)
}

/// The final SLAM map of a run folder (its `slam_map.yaml`).
pub fn run_slam_map(run_dir: &Path) -> Result<OccupancyGrid> {
    let yaml = run_dir.join("slam_map.yaml");
    if !yaml.exists() {
        let what = if run_dir.join("metrics.json").exists() {
            "the run wrote no slam_map.yaml (its robots did not explore)"
        } else {
            "not a run folder (no metrics.json or slam_map.yaml from `rove run`) and not a scene"
        };
        anyhow::bail!("{}: {what}", run_dir.display());
    }
    Ok(nav2::read_map(&yaml)?)
}

/// A scene's ground truth as a trinary grid. A map-based world with no `cell_m` asked for is its
/// source map unchanged (unknown cells stay unknown), so export then import is the identity.
/// Otherwise the walls are rasterised at `cell_m` (default [`DEFAULT_RESOLUTION_M`]) with the
/// same margin as the grid coverage is measured on: cells a wall passes through are occupied,
/// the rest free.
pub fn ground_truth_grid(built: &BuiltWorld, cell_m: Option<Real>) -> OccupancyGrid {
    match (&built.source_grid, cell_m) {
        (Some(grid), None) => grid.clone(),
        _ => built.world.rasterize(
            cell_m.unwrap_or(DEFAULT_RESOLUTION_M),
            GROUND_TRUTH_MARGIN_M,
        ),
    }
}
