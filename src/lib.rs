//! rove facade.
pub use rove_engine as engine;
pub use rove_systems as systems;
