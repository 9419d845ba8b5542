//! Hand retargeting, DexPilot style (design.md §8, Handa et al. 2019).
//!
//! In: a robot ([`bodyhand_robot::Robot`]) with hands in its profile, the retargeting
//! configuration (`hands.toml` next to the profile) and, per frame, the canonical human
//! hand keypoints (21 MANO/MediaPipe points per hand, world positions). Out: joint
//! targets for each hand's active joints (32 for ao29, in the profile's `hand_joints`
//! order), clamped to the joint ranges, plus per-frame solve reports and clip metrics.
//!
//! The robot hand's kinematic chains are read once from the MuJoCo model (body offsets,
//! joint axes and ranges, site offsets, joint-equality couplings) and evaluated by a
//! small allocation-free forward-kinematics + Jacobian ([`HandKinematics`]), checked
//! against MuJoCo in the tests. The human palm frame is built from the keypoints
//! themselves ([`human_palm_frame`]), never from a wrist orientation supplied by the
//! input format.

mod config;
mod human_hand;
mod kinematics;
mod metrics;
mod objective;
mod palm_frame;
mod retargeter;
mod solver;

pub use config::{BetaMode, HandsConfig, HandsConfigError};
pub use human_hand::{HumanHandModel, HumanHandPose, PinchSequence};
pub use kinematics::{Coupling, FingerFk, HandFk, HandKinematics, KinematicsError, MAX_HAND_DOF};
pub use metrics::{ClipMetrics, MetricsAccumulator, PINCH_HUMAN_M, PINCH_ROBOT_M};
pub use objective::{Objective, VectorKind, VectorSpec};
pub use palm_frame::{human_palm_frame, Degenerate, PalmFrame};
pub use retargeter::{human_hand_length, BimanualRetargeter, HandRetargeter, StepReport};
pub use solver::{solve_bounded, SolveStats, SolverSettings};
