//! Recording a run: every tick the world is read into one [`RecordFrame`], which the recorders
//! (MCAP with ROS 2 messages, Rerun) consume. This module holds the format-free parts: the frame,
//! the CDR codec, the ROS 2 messages, the [`RecordPlugin`] and its systems, and [`ThreadedSink`] (a sink on a thread of
//! its own, so that writing overlaps the next ticks); the file writers live in `rove_tools`
//! (`rove_tools::record`), which owns the `mcap` and `rerun` dependencies, so the algorithm
//! crate stays light for everyone who builds and tests it.
//!
//! # Feeding more streams into the recording
//!
//! [`RecordPlugin`] runs [`gather_core_streams`] (in [`RecordSystems::Core`]), then every system
//! that adds its own stream to the frame (in [`RecordSystems::Gather`]), then [`record_tick`]
//! (in [`RecordSystems::Write`]). A plugin adds its maps like this (the exploration plugin
//! puts in plans, frontiers, the SLAM maps, the merged map and coverage the same way):
//!
//! ```
//! use bevy_ecs::prelude::*;
//! use rove_engine::components::Robot;
//! use rove_engine::grid::OccupancyGrid;
//! use rove_engine::sim::{SimSystems, Simulation};
//! use rove_systems::record::{MapSnapshot, RecordFrame, RecordSystems};
//! use std::sync::Arc;
//!
//! #[derive(Component)]
//! struct MyMap(OccupancyGrid);
//!
//! fn gather_my_maps(mut frame: ResMut<RecordFrame>, robots: Query<(&Robot, &MyMap)>) {
//!     if !frame.maps_due {
//!         return; // maps are rate limited (1 Hz by default)
//!     }
//!     for (robot, map) in &robots {
//!         if let Some(r) = frame.robot_mut(robot.index) {
//!             r.map = Some(Arc::new(MapSnapshot::from_grid(&map.0)));
//!         }
//!     }
//! }
//!
//! let mut sim = Simulation::new(0.025);
//! sim.add_systems(
//!     gather_my_maps
//!         .in_set(RecordSystems::Gather)
//!         .in_set(SimSystems::Record)
//!         .run_if(resource_exists::<RecordFrame>),
//! );
//! ```

pub mod cdr;
pub mod frame;
pub mod ros2;
pub mod threaded;

pub use frame::*;
pub use threaded::{SinkQueue, ThreadedSink};
