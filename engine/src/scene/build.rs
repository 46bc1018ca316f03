//! Loading a scene and turning it into a world: [`LoadedScene`] (read, parse, validate), the
//! walls of its items and [`LoadedScene::build_world`].

use super::schema::{Scene, WallSpec, WorldSpec, v};
use super::validate::{MAX_WORLD_SIZE_M, SceneError};
use crate::formats::nav2;
use crate::grid::OccupancyGrid;
use crate::math::{Pose2, Real, Vec2};
use crate::world::{Segment, StaticWorld, grid_boundary_segments, rectangle_segments};
use std::path::{Path, PathBuf};

/// The scene `rove run` uses when given none (embedded in the binary).
pub const DEFAULT_SCENE_NAME: &str = "office";

/// A scene loaded from a file (or the embedded default), with the folder its paths are
/// relative to and its text (for error line lookup).
#[derive(Clone, Debug)]
pub struct LoadedScene {
    /// The parsed scene.
    pub scene: Scene,
    /// Where it came from (`<embedded>/office.ron` for the default).
    pub path: PathBuf,
    /// The RON text.
    pub text: String,
}

impl LoadedScene {
    /// Reads and parses a scene file, then validates its numbers.
    pub fn from_file(path: &Path) -> Result<Self, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_text(path, text)
    }

    /// Parses scene text that claims to come from `path`, then validates its numbers.
    pub fn from_text(path: &Path, text: String) -> Result<Self, SceneError> {
        let scene: Scene =
            ron::Options::default()
                .from_str(&text)
                .map_err(|e| SceneError::Parse {
                    path: path.to_path_buf(),
                    line: e.span.start.line,
                    column: e.span.start.col,
                    message: e.code.to_string(),
                })?;
        let loaded = Self {
            scene,
            path: path.to_path_buf(),
            text,
        };
        loaded.validate()?;
        Ok(loaded)
    }

    /// The segments of the dynamic items as the scene starts: closed doors and obstacles.
    pub fn initial_dynamic_segments(&self) -> Vec<Segment> {
        let s = &self.scene;
        s.doors
            .iter()
            .filter(|d| !d.open)
            .flat_map(|d| d.walls.iter().flat_map(wall_segments))
            .chain(
                s.obstacles
                    .iter()
                    .flat_map(|o| o.shape.segments_at(&o.pose.to_pose())),
            )
            .collect()
    }

    /// Resolves a path written in the scene against the scene file's folder.
    pub fn resolve(&self, relative: &Path) -> PathBuf {
        if relative.is_absolute() {
            relative.to_path_buf()
        } else {
            self.path.parent().unwrap_or(Path::new(".")).join(relative)
        }
    }

    /// Builds the world (walls, closed doors, obstacles at their start poses); checks that every
    /// robot starts clear of them and of each other.
    pub fn build_world(&self) -> Result<BuiltWorld, SceneError> {
        let (segments, source_grid) = match &self.scene.world {
            WorldSpec::Geometry { walls } => (
                walls.iter().flat_map(wall_segments).collect::<Vec<_>>(),
                None,
            ),
            WorldSpec::Nav2Map { yaml } => {
                let grid = nav2::read_map(&self.resolve(yaml)).map_err(|e| SceneError::Map {
                    path: self.path.clone(),
                    source: Box::new(e),
                })?;
                (grid_boundary_segments(&grid), Some(grid))
            }
            WorldSpec::MovingAiMap { map, cell_m } => {
                let grid = crate::formats::movingai::MovingAiMap::read(self.resolve(map))
                    .map_err(|e| SceneError::Map {
                        path: self.path.clone(),
                        source: Box::new(e),
                    })?
                    .to_occupancy_grid(*cell_m, Vec2::ZERO);
                (grid_boundary_segments(&grid), Some(grid))
            }
            WorldSpec::FloorPlan {
                image,
                resolution_m,
                origin,
                dark_below,
                simplify_px,
            } => {
                use crate::formats::floor_plan::{FloorPlanOptions, read_floor_plan};
                let options = FloorPlanOptions {
                    resolution_m: *resolution_m,
                    origin_m: v(*origin),
                    dark_below: *dark_below,
                };
                // Reported as `Invalid` with the line of `FloorPlan`, so the message points at what to fix.
                let grid = read_floor_plan(&self.resolve(image), &options)
                    .map_err(|e| self.invalid(Some("FloorPlan"), format!("world map: {e}")))?;
                let outline = crate::world::simplify_boundary(
                    &grid_boundary_segments(&grid),
                    simplify_px * resolution_m,
                );
                (outline, Some(grid))
            }
        };
        if segments.is_empty() {
            return Err(self.invalid(
                Some("world"),
                "the world has no walls; add walls or a map".into(),
            ));
        }
        let static_segments = segments.clone();
        let mut segments = segments;
        segments.extend(self.initial_dynamic_segments());
        self.check_world_size(&segments)?;
        let world = StaticWorld::new(segments);
        let starts: Vec<Pose2> = self
            .scene
            .robots
            .iter()
            .map(|r| r.start.to_pose())
            .collect();
        for (i, r) in self.scene.robots.iter().enumerate() {
            let at = format!("\"{}\"", r.name);
            let pose = starts[i];
            let half = r.model.half_extents_m();
            if world.collides_rectangle(&pose, half) || !inside_bounds(&world, pose.translation()) {
                return Err(self.invalid(Some(&at), format!(
                    "robot \"{}\" starts inside or touching a wall at ({}, {}); move its start pose into free space",
                    r.name, r.start.x, r.start.y
                )));
            }
            if let Some(grid) = &source_grid
                && grid.at_world(pose.translation()) != crate::grid::Occupancy::Free
            {
                return Err(self.invalid(Some(&at), format!(
                    "robot \"{}\" starts on a cell of the map that is not free at ({}, {}); move its start pose",
                    r.name, r.start.x, r.start.y
                )));
            }
            for (j, other) in self.scene.robots[..i].iter().enumerate() {
                if crate::world::rectangles_overlap(
                    &pose,
                    half,
                    &starts[j],
                    other.model.half_extents_m(),
                ) {
                    return Err(self.invalid(
                        Some(&at),
                        format!(
                            "robot \"{}\" starts overlapping robot \"{}\"; move one of them",
                            r.name, other.name
                        ),
                    ));
                }
            }
        }
        Ok(BuiltWorld {
            world,
            source_grid,
            static_segments,
        })
    }
}

impl LoadedScene {
    /// Refuses a world whose walls are not finite or do not fit in a square of
    /// [`MAX_WORLD_SIZE_M`] (a map with a huge cell size, or walls far apart): the grids built
    /// over the world's bounds would not fit in memory.
    fn check_world_size(&self, segments: &[Segment]) -> Result<(), SceneError> {
        let (mut min_m, mut max_m) = (Vec2::splat(Real::MAX), Vec2::splat(Real::MIN));
        for s in segments {
            if !(s.a.is_finite() && s.b.is_finite()) {
                return Err(self.invalid(
                    Some("world"),
                    format!(
                        "a wall of the world has a coordinate that is not finite ({}, {}) - ({}, {}); check the map's resolution and origin",
                        s.a.x, s.a.y, s.b.x, s.b.y
                    ),
                ));
            }
            min_m = min_m.min(s.a).min(s.b);
            max_m = max_m.max(s.a).max(s.b);
        }
        let size_m = max_m - min_m;
        if f64::from(size_m.max_element()) > MAX_WORLD_SIZE_M {
            return Err(self.invalid(
                Some("world"),
                format!(
                    "the world's walls span {} x {} m, more than the limit of {MAX_WORLD_SIZE_M} m; check the map's resolution or the walls' coordinates",
                    size_m.x, size_m.y
                ),
            ));
        }
        Ok(())
    }
}

fn inside_bounds(world: &StaticWorld, p: Vec2) -> bool {
    p.x >= world.min_m.x && p.y >= world.min_m.y && p.x <= world.max_m.x && p.y <= world.max_m.y
}

/// The static world of a scene plus the grid it came from, when it came from a map.
#[derive(Debug)]
pub struct BuiltWorld {
    /// Walls, index and collision shape.
    pub world: StaticWorld,
    /// The source map, for map-based worlds.
    pub source_grid: Option<OccupancyGrid>,
    /// The walls that never change (`world` also holds the closed doors and the obstacles).
    pub static_segments: Vec<Segment>,
}

/// The segments of one wall item.
pub fn wall_segments(wall: &WallSpec) -> Vec<Segment> {
    match wall {
        WallSpec::Segment(a, b) => vec![Segment::new(v(*a), v(*b))],
        WallSpec::Polyline { points, closed } => {
            let mut out: Vec<Segment> = points
                .windows(2)
                .map(|w| Segment::new(v(w[0]), v(w[1])))
                .collect();
            if *closed && points.len() > 2 {
                out.push(Segment::new(v(points[points.len() - 1]), v(points[0])));
            }
            out
        }
        WallSpec::Box {
            center,
            size,
            angle_deg,
        } => rectangle_segments(
            &Pose2::new(center.0, center.1, angle_deg.to_radians()),
            Vec2::new(size.0 * 0.5, size.1 * 0.5),
        )
        .to_vec(),
        WallSpec::Polygon(points) => {
            let n = points.len();
            (0..n)
                .map(|i| Segment::new(v(points[i]), v(points[(i + 1) % n])))
                .collect()
        }
    }
}
