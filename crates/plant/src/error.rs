//! Why the plant could not be set up: a robot, configuration, clip, suite or trained run
//! that does not fit. Each variant renders one line naming the file (or clip) and the
//! problem; an underlying error is kept as its `source`, which a printed error chain
//! (the CLI's `error:` line) adds after it. Restoring saved environments fails with
//! [`bodyhand_policy::env::StateError`] instead.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    // Inputs other crates load, worded as they word them.
    #[error(transparent)]
    Robot(#[from] bodyhand_robot::RobotError),
    #[error(transparent)]
    HandsConfig(#[from] bodyhand_hands::HandsConfigError),
    #[error(transparent)]
    HandKinematics(#[from] bodyhand_hands::KinematicsError),
    #[error(transparent)]
    PlantConfig(#[from] crate::config::PlantConfigError),
    #[error(transparent)]
    GateConfig(#[from] bodyhand_coordination::GateConfigError),
    #[error(transparent)]
    Clip(#[from] bodyhand_retarget::ClipError),
    #[error(transparent)]
    Actor(#[from] bodyhand_policy::inference::ActorLoadError),
    #[error(transparent)]
    Io(#[from] std::io::Error),

    // The robot lacks what the plant needs.
    #[error("{profile}: the robot has hands but no hand-retargeting config was given")]
    NoHandsConfig { profile: PathBuf },
    #[error("{profile}: the plant needs an effector named '{name}'")]
    Effector { profile: PathBuf, name: String },
    #[error("{profile}: no 'root' effector")]
    RootEffector { profile: PathBuf },

    // The live reference's calibration and body IK.
    #[error(transparent)]
    Calibration(#[from] bodyhand_calibrate::UnknownCanonicalJoint),
    #[error("the calibration has no '{name}' effector")]
    CalibrationEffector { name: String },
    #[error(transparent)]
    BodyIk(#[from] bodyhand_retarget::SetupError),

    // A clip that cannot be a plant reference (named by the clip's name).
    #[error("{clip}")]
    Resample { clip: String, source: bodyhand_motion::MotionError },
    #[error("{clip}: only {frames} control frames at 50 Hz; the plant needs at least 30")]
    ClipTooShort { clip: String, frames: usize },
    #[error("{clip}: no '{name}' effector targets")]
    ClipEffector { clip: String, name: String },

    // Suites and corpora.
    #[error("{file}: cannot read the suite manifest")]
    SuiteRead { file: PathBuf, source: std::io::Error },
    #[error("{file}: invalid suite manifest")]
    SuiteInvalid { file: PathBuf, source: serde_json::Error },
    #[error("{file}: the suite lists no motions")]
    SuiteEmpty { file: PathBuf },
    #[error("{file}: motion '{motion}' points to missing file {missing}")]
    SuiteMissingFile { file: PathBuf, motion: String, missing: String },
    #[error("{dir}: cannot list")]
    ListDir { dir: PathBuf, source: std::io::Error },
    #[error("{file}: clip has no regime label")]
    NoRegime { file: PathBuf },
    #[error("{dir}: no *.retarget.npz clips")]
    NoClips { dir: PathBuf },
    /// A suite clip that could not be made a plant reference.
    #[error("{file}")]
    Reference { file: PathBuf, source: Box<PlantError> },
    #[error("the {task} task's training corpus")]
    TrainingCorpus { task: &'static str, source: Box<PlantError> },

    // Training tasks and trained runs.
    #[error("[task] table of the {task} task")]
    TaskTable { task: &'static str, source: Box<toml::de::Error> },
    #[error("[task] table of the {task} task")]
    TaskInvalid { task: &'static str, source: bodyhand_fileio::InvalidSetting },
    #[error("{file}: cannot read")]
    Read { file: PathBuf, source: std::io::Error },
    #[error("{file}")]
    ConstantGates { file: PathBuf, source: serde_json::Error },
    #[error("{dir}: not a trained run folder")]
    NotARun { dir: PathBuf, source: Box<bodyhand_policy::checkpoint::RunConfigError> },
    #[error("{dir}: trained task '{task}', not the residual")]
    NotResidual { dir: PathBuf, task: String },
    #[error("{dir}")]
    RunTask { dir: PathBuf, source: Box<PlantError> },
    #[error("serializing the {what} configuration")]
    Serialize { what: &'static str, source: toml::ser::Error },

    // `--tracker`.
    #[error("--tracker {spec}: neither 'reference' nor an existing ONNX file")]
    TrackerSpec { spec: String },
    #[error(transparent)]
    TrackerInterface(#[from] crate::control::tracker_observation::TrackerInterfaceError),
    #[error(transparent)]
    PolicySize(#[from] crate::control::controller::PolicySizeError),
}
