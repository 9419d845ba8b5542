//! Rig mappings: which BVH joint of a rig feeds which canonical body joint and hand
//! keypoint, in what unit and with which up axis. In: a mapping TOML (assets/rigs/) and a
//! [`crate::bvh::Bvh`] (or no mapping: [`detect_mapping`] builds one from the joint names and
//! the tree). Out: a canonical [`crate::canonical::HumanClip`] via [`to_canonical`].

mod convert;
mod detect;
mod mapping;
mod neutral_hand;

pub use convert::{convert, convert_with, parse_axis, to_canonical, unit_scale, Conversion, ConvertOptions, RestKind, UpAxisChoice};
pub use detect::{detect_mapping, DetectError, DetectProblem, Detection};
pub use mapping::{detect_rig, load_rig_dir, LengthUnit, RestPose, RigMapping, Source, UpAxis, FINGERS};
pub use neutral_hand::neutral_open_hand;
