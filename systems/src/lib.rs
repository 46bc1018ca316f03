//! rove systems: plain algorithm cores (kinematics, LiDAR, Hector SLAM, A*, exploration) and the
//! thin bevy_ecs systems that adapt them to the simulation tick. Every algorithm is usable without
//! the ECS, by the offline tools and the benchmarks.

pub mod body;
pub mod control;
pub mod explore;
pub mod external;
pub mod kinematics;
pub mod lidar;
pub mod metrics;
pub mod odometry;
pub mod planning;
pub mod record;
pub mod robots;
pub mod rows;
pub mod run_metrics;
pub mod script;
pub mod setup;
pub mod slam;
pub mod trajectory;
