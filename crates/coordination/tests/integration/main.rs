//! The crate's integration tests, one module per file, linked into one test binary
//! (one link of the dependency tree instead of one per file). The allocation-counting
//! tests keep binaries of their own: a global allocator counts every thread.

#[path = "../common/mod.rs"]
mod common;

mod gate_behaviour;
mod regimes;
mod reward_and_config;
