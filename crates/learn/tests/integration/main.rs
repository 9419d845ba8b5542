//! The crate's integration tests, one module per file, linked into one test binary
//! (one link of the dependency tree instead of one per file).

#[path = "../common/mod.rs"]
mod common;

mod config_base;
mod engine;
mod inference;
mod tracker_files;
