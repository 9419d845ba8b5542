//! The crate's integration tests, one module per file, linked into one test binary
//! (one link of the dependency tree instead of one per file).

#[path = "../common/mod.rs"]
mod common;

mod metrics;
mod other_robots;
mod plant;
mod residual;
mod tracker;
