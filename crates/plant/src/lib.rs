//! The teleop plant in MuJoCo (design.md §9-§12).
//!
//! In: the robot (profile + MJCF), retargeted and curated reference clips, the hand and
//! gate configurations, and per step the residual heads (or none). Out: the frozen
//! generators composed through the merge and simulated at 50 Hz (4 substeps), rewards,
//! terminations, observations, the geometry metrics of Tables III/IV, vectorized
//! environments for training, benchmark suites and their evaluation.
//!
//! Data flow inside: [`reference`] (hand retargeter and gates run once per clip) →
//! [`control`] (the 50 Hz tick: gate, body tracker, hands, residual, merge) → [`env`]
//! (actuation, harness, physics, [`metrics`], [`reward`]) → [`observation`] →
//! [`vec_env`] (N environments on all cores) → [`suite`] and [`eval`]. Live:
//! [`live_reference`] builds the reference window tick by tick for the same controller,
//! and [`live`] is the plant it drives with `teleop --sim`.

pub mod conditions;
pub mod config;
pub mod control;
pub mod env;
pub mod error;
pub mod eval;
pub mod geometry;
pub mod harness;
pub mod live;
pub mod live_reference;
pub mod metrics;
pub mod observation;
pub mod pushes;
pub mod reference;
pub mod reward;
pub mod rng_state;
pub mod setup;
pub mod sim;
pub mod suite;
pub mod throughput;
pub mod trace;
pub mod tracker_task;
pub mod training;
pub mod vec_env;

pub use config::{PlantConfig, PlantConfigError};
pub use control::{BodyTracker, ClipWindow, Controller, ReferenceTracker, ReferenceWindow, ResidualPolicy, RobotState};
pub use env::{merge_layout, GateOverrides, PlantEnv, PlantModel, StepOutcome};
pub use error::PlantError;
pub use live::LivePlant;
pub use live_reference::LiveReference;
pub use metrics::{AggregateMetrics, EpisodeMetrics};
pub use reference::{PlantReference, PlantSites};
pub use setup::{load_setup, PlantSetup};
