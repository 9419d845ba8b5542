//! Human motion. In: BVH files of any rig (through a rig mapping TOML), SMPL-X / SMPL+H
//! parameter files (AMASS, GRAB) with a user-supplied body model, canonical clip files.
//! Out: [`canonical::HumanClip`] — 22 SMPL-order body joints and 21 keypoints per hand in
//! the world frame (Z-up, X forward, metres) — plus clip operations (resample, mirror,
//! trim) and the clip file format. The synthesizer (module `synth`) writes SOMA-rig BVH.

pub mod bvh;
pub mod canonical;
pub mod clipfile;
pub mod error;
pub mod ops;
pub mod pickle;
pub mod rig;
pub mod seed;
pub mod smpl;
pub mod source;
pub mod synth;
pub mod timing;

pub use error::{MotionError, Result};
