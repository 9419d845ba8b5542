//! Why curation could not run or finish: a curator that does not fit the robot, a clip
//! that does not fit the curator, a folder that cannot be read or written, or shards
//! that cannot be merged. Each variant renders one line naming the file, clip or robot;
//! an underlying error is its `source`, which the CLI's `error:` line appends.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum CurateError {
    // The curator against the robot.
    #[error("body '{body}' (curation config) does not exist in robot '{robot}'")]
    UnknownBody { body: String, robot: String },
    #[error("robot '{robot}' has no ground-contact effector and the curation config names no foot bodies")]
    NoFeet { robot: String },
    #[error("foot body '{body}' of robot '{robot}' has no collision geom")]
    FootWithoutGeom { body: String, robot: String },

    // A clip against the curator.
    #[error("clip '{clip}' is for robot '{clip_robot}', not '{robot}'")]
    OtherRobot { clip: String, clip_robot: String, robot: String },
    #[error("clip '{clip}' has nq {nq}, robot '{robot}' has {robot_nq}")]
    Nq { clip: String, nq: usize, robot: String, robot_nq: usize },
    #[error("clip '{clip}' needs fps > 0 and at least 4 frames")]
    TooShort { clip: String },
    #[error("clip '{clip}' names effector '{effector}', unknown to robot '{robot}'")]
    UnknownEffector { clip: String, effector: String, robot: String },
    #[error(transparent)]
    Clip(#[from] bodyhand_retarget::ClipError),
    /// A clip file's own problem, named by its path.
    #[error("{}", file.display())]
    InClip { file: PathBuf, source: Box<CurateError> },

    // Folders and files.
    #[error("{}: cannot read input directory", dir.display())]
    ReadDir { dir: PathBuf, source: std::io::Error },
    #[error("{}: no *.retarget.npz clips", dir.display())]
    NoClips { dir: PathBuf },
    #[error("{}: cannot create directory", dir.display())]
    CreateDir { dir: PathBuf, source: std::io::Error },
    #[error("{}: cannot write", file.display())]
    Write { file: PathBuf, source: std::io::Error },
    /// The output folder belongs to another curation (its fingerprint says so) or
    /// cannot be claimed; the message says which and what to do.
    #[error(transparent)]
    Claim(std::io::Error),
    #[error("cannot fingerprint the input clips")]
    Fingerprint(#[source] std::io::Error),
    #[error("{}", file.display())]
    Plot { file: PathBuf, source: crate::plots::DrawError },

    // Shards.
    #[error("{}: merging 0 shards", out.display())]
    NoShards { out: PathBuf },
    #[error("{}: shard {shard} has not finished (no {})", out.display(), record.display())]
    ShardUnfinished { out: PathBuf, shard: String, record: PathBuf, source: std::io::Error },
    #[error("{}: not a curate shard record", file.display())]
    ShardRecord { file: PathBuf, source: serde_json::Error },
    #[error(
        "{}: shard {shard} was curated with another robot, curation configuration or retargeted input than this merge (fingerprint {there} there, {now} now); rerun it with the merge's settings",
        file.display()
    )]
    ShardFingerprint { file: PathBuf, shard: String, there: String, now: String },
    #[error(
        "{}: clip {clip} has no finished record although shard {owner} has finished ({} changed since?); rerun shard {owner}",
        out.display(),
        input.display()
    )]
    MissingRecord { out: PathBuf, clip: String, owner: String, input: PathBuf },
}
