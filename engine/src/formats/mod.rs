//! Readers and writers of the file formats rove exchanges with other tools: Nav2 map_server maps,
//! Moving AI grid benchmarks, CARMEN laser logs and floor-plan images.

pub mod carmen;
pub mod floor_plan;
pub mod movingai;
pub mod nav2;
