//! Readers and writers of the file formats rove exchanges with other tools: Nav2 map_server maps,
//! Moving AI grid benchmarks and CARMEN laser logs.

pub mod carmen;
pub mod movingai;
pub mod nav2;
