//! Cost grids for robots.
