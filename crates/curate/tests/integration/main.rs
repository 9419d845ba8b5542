//! The crate's integration tests, one module per file, linked into one test binary
//! (one link of the dependency tree instead of one per file).

#[path = "../common/mod.rs"]
mod common;

mod frame_rates;
mod plots;
mod selection;
mod stages;
mod transients;
