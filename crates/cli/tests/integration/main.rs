//! The crate's integration tests, one module per file, linked into one test binary
//! (one link of the dependency tree instead of one per file).

#[path = "../common/mod.rs"]
mod common;

mod curate_cli;
mod gate_cli;
mod plant_cli;
mod plant_reference_rates;
mod retarget_cli;
mod robot_cli;
mod shard_cli;
mod shard_curate_cli;
mod teleop_cli;
mod train_cli;
