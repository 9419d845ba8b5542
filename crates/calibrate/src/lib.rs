//! Morphology calibration (paper §III-A, SPEC §5).
//!
//! In: a robot, and a set of manually paired poses (a canonical human frame next to
//! the robot's joint angles). Out: a [`Calibration`] — per effector a triaxial scale in
//! the human root frame, an offset in the effector frame and a fixed orientation
//! offset, plus the root calibration — and, per human frame, the [`CalibratedTargets`]
//! the body IK reaches for:
//!
//!   p̂_j,t = b_r,t + R^h_r,t S_j (R^h_r,t)ᵀ Δp^h_j,t + R̂_j,t d_j,   R̂_j,t = R^h_j,t R^off_j
//!
//! With orientation offsets fixed, K poses give a 3K×6 linear least-squares problem per
//! effector (3K×9 for a bilateral pair: shared scales, side-specific offsets). It is
//! solved only when the design matrix has full column rank; the condition number is
//! reported. The scalar single-pose baseline uses one height-ratio scale and offsets
//! from the T-pose.

mod pairs;
mod render;
mod rotation;
mod solve;
mod targets;

pub use pairs::{PairSet, PosePair, RobotPose, RobotPoseFk};
pub use render::render_pairs;
pub use rotation::{mat_to_quat, quat_to_mat, rotation_angle};
pub use solve::{calibrate, CalibError, Calibration, EffectorCalibration, Mode, RootCalibration};
pub use solve::{fit_scalar, fit_triaxial, EffectorSample, GroupFit};
pub use targets::{CalibratedTargets, EffectorTarget, TargetGenerator};
