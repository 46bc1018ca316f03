//! Scripted scenes: a timeline of events (time, tick or condition triggers; actions that spawn
//! and remove robots, give goals, open doors, move obstacles, change parameters, end the run),
//! optionally with rhai scripts for conditions and actions.
//!
//! - [`timeline::Timeline`] (plain): checks the triggers against a [`host::WorldView`] and
//!   returns the actions of the events that fire.
//! - [`host::ScriptHost`] (plain): the sandboxed rhai engine and the compiled scripts.
//! - [`geometry::DynamicGeometry`] (plain): static walls plus doors and obstacles.
//! - [`system`]: the thin ECS adapter, `run_timeline`, in the `Script` phase.

pub mod geometry;
pub mod host;
pub mod system;
pub mod timeline;
