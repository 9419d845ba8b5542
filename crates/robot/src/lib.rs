//! Robot side of bodyhand.
//!
//! In: an MJCF file and a robot profile TOML (joint groups, effectors, hands, default
//! pose, PD rule, residual bounds). Out: a validated [`Robot`], the single source of
//! truth every later stage (retargeting, hands, plant, policy) reads joint order,
//! limits, gains, action scales and site ids from. Nothing robot-specific lives in code.

pub mod draft;
pub mod geometry;
pub mod lint;
pub mod physics;
mod profile;
mod robot;
mod stats;

pub use profile::{ContactsSpec, EffectorSpec, FrameSpec, GainPolicy, GroupKind, GroupSpec, HandSpec, PdSpec, RobotProfile};
pub use robot::{Contacts, Effector, Group, Hand, JointInfo, Robot, RobotError, FINGER_NAMES, NO_SITE};
pub use stats::{hold_pose_check, standing_height, step_timing, HoldCheck};

/// Re-export of the MuJoCo binding so downstream crates use the exact same version.
/// The MuJoCo types other crates name: models and data (with the prelude's traits),
/// object kinds, state signatures, timer and warning enums, errors. MuJoCo's raw C API
/// stays inside this crate (`physics`), so no other crate needs `unsafe`.
pub mod mj {
    pub use mujoco_rs::error::{MjDataError, MjModelError};
    pub use mujoco_rs::mujoco_c::{mjtTimer, mjtWarning};
    pub use mujoco_rs::prelude::*;
    pub use mujoco_rs::wrappers::mj_data::MjtState;
    pub use mujoco_rs::wrappers::mj_model::MjtObjBase;
}
