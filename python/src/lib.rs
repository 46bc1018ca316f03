//! rove's Python API. [`driver`] is the simulation driven step by step from outside (actions
//! in, observations out), plain Rust with its tests; `bindings` (the `python` feature, turned
//! on by maturin) is the thin PyO3 layer that makes it the `rove._rove` extension module.

pub mod driver;

#[cfg(feature = "python")]
mod bindings;
