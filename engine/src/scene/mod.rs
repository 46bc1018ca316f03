//! Scenes: a human-writable RON description of a world, its robots and the run's limits.
//!
//! See `scenes/README.md` for the format with examples. Unknown fields are errors; every field
//! with a default may be left out. Paths inside a scene are relative to the scene file.

mod build;
mod find;
mod schema;
mod validate;

pub use build::{BuiltWorld, DEFAULT_SCENE_NAME, LoadedScene, wall_segments};
pub use find::{EMBEDDED_OFFICE, load_scene, shipped_scene_dirs};
pub use schema::{
    ActionSpec, Behaviour, CrowdSpec, DoorSpec, EventSpec, ExplorationSpec, GainKind, LidarSpec,
    ObstacleSpec, OdometryNoise, Placement, PoseSpec, RobotModel, RobotSpec, Scene, ShapeSpec,
    SlamSpec, Strategy, TriggerSpec, WallSpec, WorldSpec,
};
pub use validate::{
    MAX_BEAMS, MAX_COORDINATE_M, MAX_CROWD, MAX_WORLD_SIZE_M, SceneError, extra_robot_name,
    line_of, line_of_nth,
};
