//! The crate's integration tests, one module per file, linked into one test binary
//! (one link of the dependency tree instead of one per file).

mod common;
mod kinematics;
mod retargeter;
mod synth_clips;
mod three_finger;
mod three_finger_robot;
