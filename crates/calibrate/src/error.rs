//! What can stop calibration work before the fit: a pair's robot pose the robot cannot
//! take, a calibration naming a joint the canonical skeleton lacks, a robot whose
//! effectors cannot be fitted to the canonical poses, or a pair sheet that cannot be
//! drawn. The fit's own errors are [`crate::CalibError`] (they name the pairs file).

use std::path::PathBuf;

/// A calibration pair's robot pose that the robot cannot take.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    #[error("root_quat has zero norm")]
    ZeroRootQuat,
    #[error("joint '{joint}' is not a commanded joint of robot '{robot}'")]
    UnknownJoint { joint: String, robot: String },
    #[error("joint '{joint}' = {value} is outside its range [{lo}, {hi}]")]
    OutOfRange { joint: String, value: f64, lo: f64, hi: f64 },
}

/// A calibration that names a joint the canonical human skeleton does not have.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown canonical joint '{0}' in calibration")]
pub struct UnknownCanonicalJoint(pub String);

/// Why `calibrate author` cannot fit this robot to the canonical poses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AuthorError {
    #[error("robot '{robot}' has no effector named 'root'")]
    NoRoot { robot: String },
    #[error("robot '{robot}' needs effectors for both '{left}' and '{right}' to author calibration pairs")]
    MissingLimb { robot: String, left: String, right: String },
    #[error("effector '{effector}' has fewer than two bodies below where the limbs meet")]
    ShortLimb { effector: String },
    #[error("effector '{effector}': no joint below where the limbs meet changes the limb's length")]
    NoLengthJoint { effector: String },
    #[error("robot '{robot}' has no ground-contact effector with collision geoms to stand on")]
    NoFeet { robot: String },
}

/// A picture (`calibrate --render`'s pair sheets, `retarget --strip`) that could not be
/// written.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("{}: cannot write", path.display())]
    Write { path: PathBuf, source: std::io::Error },
    #[error("pair '{pair}'")]
    Pose { pair: String, source: PoseError },
    #[error("{}: no frames to draw", path.display())]
    NoFrames { path: PathBuf },
    /// plotters' error, kept as its text (its types are generic over the backend).
    #[error("{}: drawing: {message}", path.display())]
    Draw { path: PathBuf, message: String },
}

/// A `--mode` that is neither calibration mode.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown calibration mode '{0}' (triaxial | scalar)")]
pub struct UnknownMode(pub String);
