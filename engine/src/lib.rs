//! rove engine core: the math types, occupancy grids, file formats, scenes, the static world
//! geometry (ray casting and collision) and the bevy_ecs tick schedule that the systems plug into.

pub mod components;
pub mod formats;
pub mod grid;
pub mod math;
pub mod rng;
pub mod scan;
pub mod scene;
pub mod sim;
pub mod spatial;
pub mod world;
