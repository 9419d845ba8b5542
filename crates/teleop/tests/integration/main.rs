//! The crate's integration tests, one module per file, linked into one test binary
//! (one link of the dependency tree instead of one per file). The allocation-counting
//! tests keep binaries of their own: a global allocator counts every thread.

mod buffer_order;
mod command_stream;
mod config_file;
mod convert_round_trip;
mod engage_estop;
mod link_monitor;
mod operator_link;
mod protocol_fuzz;
mod runtime_faults;
mod safety_invariants;
mod state_link;
mod udp_replay;
