//! Parallel planning.
