//! Body IK retargeting (design.md §6).
//!
//! In: a robot, a calibration and canonical human clips. Out: per clip a
//! [`RetargetedClip`] — robot qpos at the source fps and at 50 Hz, the calibrated
//! targets, the human canonical frames (the human–robot correspondence is kept for
//! every later stage), and per-frame post-IK errors — plus BeyondMimic-style motion
//! `.npz` and SOMA-retargeter-style CSV exporters, and the scalar-vs-triaxial
//! comparison of Table I (design.md §6.5).
//!
//! The solver is Levenberg–Marquardt on MuJoCo site Jacobians over the floating base
//! and the body joints, with a posture regularizer, a smoothness term toward the
//! previous frame, warm starts, and joint limits held exactly by projection.

mod batch;
mod clip;
mod error;
mod export;
mod ik;
mod linalg;
mod pipeline;
pub mod shard;

pub use batch::{retarget_batch, retarget_batch_shard, ClipEntry, ErrorSums, Export, Manifest, FINGERPRINT_FILE};
pub use clip::ClipError;
pub use clip::{RetargetMeta, RetargetedClip};
pub use error::{MergeError, ParseError, SetupError};
pub use export::{export_beyondmimic, export_soma_csv};
pub use ik::{BodyIk, IkConfig, IkStats};
pub use pipeline::{resample_qpos, Retargeter};
