//! Why retargeting could not be set up or its shards joined: a calibration or robot
//! that do not fit each other, an unknown `--export` or `--shard`, shard manifests that
//! cannot be merged. A clip that fails inside a batch is not an error of the batch: it
//! is listed, with its reason, in the manifest's `failed`.

use std::path::PathBuf;

/// A robot and calibration the body IK cannot run with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetupError {
    #[error("calibration is for robot '{calibration}', not '{robot}'")]
    OtherRobot { calibration: String, robot: String },
    #[error("robot profile has no 'root' effector")]
    NoRoot,
    #[error("the 'root' effector's site must be on the root body of robot '{robot}'")]
    RootOffBody { robot: String },
    #[error("calibration effector '{effector}' is not an effector of robot '{robot}'")]
    UnknownEffector { effector: String, robot: String },
    #[error("robot '{robot}' has {joints} body joints; the IK supports up to {max}")]
    TooManyJoints { robot: String, joints: usize, max: usize },
    #[error(transparent)]
    Calibration(#[from] bodyhand_calibrate::UnknownCanonicalJoint),
}

/// A command-line value that names no export format or no shard.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParseError {
    #[error("unknown export '{0}' (beyondmimic | soma-csv)")]
    Export(String),
    #[error("shard {0:?}: expected I/N with 0 <= I < N (e.g. 0/4)")]
    Shard(String),
}

/// Shard manifests that cannot be joined into one run's manifest.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    #[error("{}: merging 0 shards", out.display())]
    NoShards { out: PathBuf },
    #[error("{}: shard {shard} has not finished (no {})", out.display(), manifest.display())]
    Unfinished { out: PathBuf, shard: String, manifest: PathBuf, source: std::io::Error },
    #[error("{}: not a retarget manifest", file.display())]
    NotAManifest { file: PathBuf, source: serde_json::Error },
    /// `this` and `first` read "robot 'NAME' (MODE)".
    #[error("{}: shard {shard} was retargeted for {this}, shard 0/{count} for {first}", file.display())]
    Disagree { file: PathBuf, shard: String, this: String, count: usize, first: String },
    #[error("{}: {what} {name} of a shard manifest is not one of the inputs", out.display())]
    NotAnInput { out: PathBuf, what: &'static str, name: String },
    #[error("{}: cannot write", file.display())]
    Write { file: PathBuf, source: std::io::Error },
}
