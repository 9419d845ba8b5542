//! bodyhand-policy: what a policy is outside the learner, in a crate without burn, so the
//! 50 Hz loop, evaluation and the plant's environments build without the training engine.
//! In: a run's files (training TOML, `checkpoint.ckpt`, `policy.onnx`). Out: the
//! [`TrainConfig`] they were made with, and a [`inference::DeployedActor`] that maps one
//! observation to one action without allocating.
//!
//! - [`env`]: the batched environment interface the learner trains against
//!   ([`Env`], [`EnvSpec`], [`StepBuffers`], observation [`env::Segment`]s).
//! - [`config`]: the training configuration (task, policy, PPO, runner), with `base` chains.
//! - [`checkpoint`]: the checkpoint file's named sections, and a run's configuration read
//!   back from it ([`checkpoint::run_config`]).
//! - [`onnx`]: the ONNX protobuf messages an MLP graph needs.
//! - [`inference`]: deployment-time inference of such graphs (bodyhand's own exports and
//!   other tools' MLP exports).

pub mod checkpoint;
pub mod config;
pub mod env;
pub mod inference;
pub mod onnx;

pub use config::TrainConfig;
pub use env::{Env, EnvSpec, StateError, StepBuffers};
