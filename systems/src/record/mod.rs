//! Recording a run: every tick the world is read into one [`RecordFrame`], which the recorders
//! (MCAP with ROS 2 messages, Rerun) consume. This module holds the format-free parts: the frame,
//! the CDR codec, the ROS 2 messages, the ECS systems and [`ThreadedSink`] (a sink on a thread of
//! its own, so that writing overlaps the next ticks); the file writers live in `rove_tools`
//! (`rove_tools::record`), which owns the `mcap` and `rerun` dependencies, so the algorithm
//! crate stays light for everyone who builds and tests it.
//!
//! # Feeding more streams into the recording
//!
//! The `Record` phase runs [`gather_core_streams`] (in [`RecordSet::Gather`]), then any system
//! that adds its own stream to the frame (also in [`RecordSet::Gather`], ordered
//! `.after(gather_core_streams)`), then [`record_tick`] (in [`RecordSet::Write`]). A SLAM crate
//! adds its maps like this:
//!
//! ```ignore
//! fn gather_slam_maps(mut frame: ResMut<RecordFrame>, robots: Query<(&Robot, &SlamMap)>) {
//!     if !frame.maps_due { return; }               // maps are rate limited (1 Hz by default)
//!     for (robot, map) in &robots {
//!         if let Some(r) = frame.robot_mut(robot.index) {
//!             r.map = Some(Arc::new(MapSnapshot::from_log_odds(map.geometry(), map.log_odds())));
//!         }
//!     }
//! }
//! schedule.add_systems(gather_slam_maps.in_set(RecordSet::Gather).after(gather_core_streams));
//! ```
//!
//! Plans (`RobotFrame::plan`), frontiers (`RobotFrame::frontiers`), the merged map
//! (`RecordFrame::merged_map`) and coverage (`RecordFrame::coverage_fraction`) plug in the same way.

pub mod cdr;
pub mod frame;
pub mod ros2;
pub mod threaded;

pub use frame::*;
pub use threaded::ThreadedSink;
