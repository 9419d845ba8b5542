//! Gated residual coordination (design.md §10).
//!
//! In: the human reference (canonical frames at 50 Hz), generator commands (a^B, q^H),
//! residual head outputs and per-group bounds. Out: the action-gate multipliers m^M, m^L
//! (`action_gate`, over the window features of `features`), the geometry reward gates
//! (`reward_gates`), the merged body/hand commands (`merge`), and a PNG of a clip's gate
//! over time (`timeline_plot`). Gate constants come from configs/gate.toml (`config`).

pub mod action_gate;
pub mod config;
pub mod features;
pub mod merge;
pub mod reward_gates;
pub mod timeline_plot;

pub use action_gate::{gate_clip, smoothstep, ActionGate, GateOutput, FUTURE, GATE_FPS, PAST, WINDOW};
pub use config::{GateConfig, GateConfigError, RewardGateConfig};
pub use features::{FeatureValues, GateFeatures};
pub use merge::{merge_commands, GateChannel, GateMultipliers, MergeLayout};
pub use reward_gates::{reward_gates, RewardGates};
