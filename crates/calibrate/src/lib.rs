//! Morphology calibration (design.md §5).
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
//!
//! Ground-contact effectors (ankles; `ground_contact` in the robot profile) use the
//! world-anchored form of the same model: horizontally the target is the root's
//! horizontal scale times the human joint's world position, so a planted human foot
//! stays planted whatever the pelvis does; vertically the root height plus a fitted
//! scale times the root-relative height. Their fit has 1 + 3 unknowns per member.
//!
//! Targets are computed for the calibration's subject: a clip of a subject of another
//! height is first scaled to it ([`TargetGenerator::for_subject`]), as GMR-style
//! retargeters do, so a tall performer does not ask for a robot taller than it is.

mod author;
mod error;
mod pairs;
mod render;
mod rotation;
mod solve;
mod targets;

pub use author::{author_pairs, canonical_human_poses, PoseFit};
pub use error::{AuthorError, PoseError, RenderError, UnknownCanonicalJoint, UnknownMode};
pub use pairs::{PairSet, PosePair, RobotPose, RobotPoseFk};
pub use render::{render_pairs, render_strip, StripFrame};
pub use rotation::{mat_to_quat, quat_to_mat, rotation_angle};
pub use solve::{calibrate, CalibError, Calibration, EffectorCalibration, Mode, RootCalibration};
pub use solve::{fit_ground_contact, fit_scalar, fit_triaxial, EffectorSample, GroupFit};
pub use targets::{CalibratedTargets, EffectorTarget, TargetGenerator};
