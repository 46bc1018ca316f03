//! The recorders of a run (MCAP with ROS 2 messages, Rerun) and `rove replay`'s converter.
//! They live in the tools crate, which owns the `mcap` and `rerun` dependencies; the frame they
//! consume and the message codecs are in `rove_systems::record`.

pub mod blueprint;
pub mod mcap_writer;
pub mod replay;
pub mod rerun_writer;

pub use mcap_writer::{McapConfig, McapRecorder, McapStats, McapWriter};
pub use replay::{ReplayError, ReplayStats, replay};
pub use rerun_writer::{LiveView, MapTarget, RecordingLabel, RerunConfig, RerunRecorder};
