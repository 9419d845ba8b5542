//! Rig mappings: which BVH joint of a rig feeds which canonical body joint and hand
//! keypoint, in what unit and with which up axis. In: a mapping TOML (assets/rigs/) and a
//! [`crate::bvh::Bvh`]. Out: a canonical [`crate::canonical::HumanClip`] via [`to_canonical`].

mod convert;
mod mapping;
mod neutral_hand;

pub use convert::{convert, to_canonical, Conversion, UpAxisChoice};
pub use mapping::{detect_rig, load_rig_dir, LengthUnit, RestPose, RigMapping, Source, UpAxis};
pub use neutral_hand::neutral_open_hand;
