//! bodyhand-learn: the PPO training engine (after rsl_rl) on burn's `flex` CPU backend.
//! In: a [`TrainConfig`] (TOML) naming a task from the [`tasks`] registry and every PPO
//! hyperparameter. Out: a run directory with per-iteration logs (CSV, PNG curves),
//! atomic checkpoints that resume bit-for-bit, and the deterministic actor as ONNX
//! (normalization folded in) plus its metadata JSON.
//!
//! The four parts follow rsl_rl: [`ppo`] (the algorithm), [`actor_critic`] (the network)
//! with [`normalizer`], [`storage`] (rollouts and GAE) and [`runner`]. Environments
//! implement the small batched [`env::Env`] trait.

pub mod actor_critic;
pub mod checkpoint;
pub mod config;
pub mod curves;
pub mod env;
pub mod inference;
pub mod normalizer;
pub mod onnx;
pub mod ppo;
pub mod runner;
pub mod storage;
pub mod tasks;

pub use config::TrainConfig;
pub use env::{Env, EnvSpec, StateError, StepBuffers};
pub use runner::{Outcome, Runner, RunnerError, Solved};
