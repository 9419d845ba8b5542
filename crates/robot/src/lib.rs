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
pub use mujoco_rs;
