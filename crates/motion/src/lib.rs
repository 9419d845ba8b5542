//! Human motion: every input format (BVH of any rig through a mapping file, SMPL-X /
//! AMASS / GRAB parameter files, the synthesizer) in, canonical human clips out.

pub mod canonical;
pub use canonical::*;
