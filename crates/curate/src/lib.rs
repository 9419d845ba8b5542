//! Corpus curation (design.md §7).
//!
//! In: retargeted clips (`*.retarget.npz` from bodyhand-retarget), the robot, and
//! thresholds ([`CurateConfig`], configs/curate.toml). Out: per clip and stage a
//! [`Decision`] (kept / repaired / rejected, the reason and the figures), curated clips
//! (repaired and height-aligned, the human frames kept so the human–robot
//! correspondence survives) and the funnel of clips and hours after each stage.
//!
//! Stages, each its own module: [`geometric`] validation of post-IK target errors,
//! [`repair`] of transient IK branch switches, foot-height [`align`]ment from
//! double-support frames, and [`quality`] screening (foot sliding, joint speed, MuJoCo
//! self-collision in kinematic replay, jerk) aggregated into one clip score, then
//! density-aware [`select`]ion over percentile-normalized [`descriptors`]; [`plots`]
//! draws descriptor coverage before/after selection and the stages' clip figures.
//! [`shard`] runs the per-clip stages as shards of a corpus job and merges them before
//! the corpus-level selection.

pub mod align;
pub mod config;
pub mod descriptors;
pub mod error;
pub mod geometric;
pub mod pipeline;
pub mod plots;
pub mod quality;
pub mod record;
pub mod repair;
pub mod replay;
pub mod select;
pub mod shard;

pub use config::{CurateConfig, CurateConfigError};
pub use error::CurateError;
pub use pipeline::{
    curate_corpus, finish_corpus, funnel, list_clips, list_clips_or_none, rejected_by_reason, repaired_count, select_corpus,
    worker_threads, write_decisions, ClipResult, Curator, FunnelRow, SELECTION, STAGES,
};
pub use record::{Decision, Verdict};
pub use select::Target;
