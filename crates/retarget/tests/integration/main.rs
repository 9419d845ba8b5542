//! The crate's integration tests, one module per file, linked into one test binary
//! (one link of the dependency tree instead of one per file).

mod first_frame;
mod ik;
mod second_robot;
