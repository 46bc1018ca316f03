//! CARMEN laser logs (`FLASER`, `ROBOTLASER1`, `ODOM` lines).
