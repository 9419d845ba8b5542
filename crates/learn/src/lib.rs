//! bodyhand-learn: the PPO training engine (after rsl_rl) on burn's `flex` CPU backend.
//! In: a [`TrainConfig`] (TOML, `bodyhand_policy::config`) and a batched environment
//! ([`bodyhand_policy::Env`], built by a task registry such as `bodyhand-tasks`). Out: a
//! run directory with per-iteration logs (CSV, PNG curves), atomic checkpoints that
//! resume bit-for-bit, and the deterministic actor as ONNX (normalization folded in) plus
//! its metadata JSON, which `bodyhand_policy::inference` runs without this crate.
//!
//! The four parts follow rsl_rl: [`ppo`] (the algorithm), [`actor_critic`] (the network)
//! with [`normalizer`], [`storage`] (rollouts and GAE) and [`runner`]; [`export`] writes
//! the actor as ONNX and [`curves`] plots the log.

pub mod actor_critic;
pub mod curves;
pub mod export;
pub mod normalizer;
pub mod ppo;
pub mod runner;
pub mod storage;

pub use bodyhand_policy::TrainConfig;
pub use runner::{Outcome, Runner, RunnerError, Solved};
