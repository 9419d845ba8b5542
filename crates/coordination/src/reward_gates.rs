//! Geometry reward gates (design.md §10.4). In: one human reference frame.
//! Out: the weights G_k of the inter-hand fingertip, inter-wrist and wrist-direction
//! reward terms, from human distances only (no object state, no contact labels).
//!
//! Distances: the inter-hand fingertip distance is the mean of the five corresponding
//! left/right fingertip distances (thumb–thumb, index–index, …), matching the reward
//! term it gates; the inter-wrist distance is between the SMPL wrist joints. Each gate is
//! a logistic in the distance with its midpoint at the centre of its band and its slope
//! set so that the band edges give `edge_level` and 1 − `edge_level` (0.95 / 0.05).

use crate::config::{DistanceBand, RewardGateConfig};
use bodyhand_motion::canonical::{HumanFrame, FINGERTIPS};

const WRISTS: [usize; 2] = [20, 21];

/// Reward-term weights of one frame, each in (0, 1).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RewardGates {
    /// Close gate of the inter-hand fingertip terms.
    pub interhand_tips: f64,
    /// Close gate of the inter-wrist relative-transform terms.
    pub inter_wrist: f64,
    /// Far gate of the wrist-direction term.
    pub wrist_dir_far: f64,
}

/// The human distances the gates read (m).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct GateDistances {
    pub interhand_tips_m: f64,
    pub inter_wrist_m: f64,
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The distances of `frame` the gates are functions of.
pub fn gate_distances(frame: &HumanFrame) -> GateDistances {
    let [l, r] = &frame.hands;
    let tips = FINGERTIPS.iter().map(|&t| dist(l.keypoints[t], r.keypoints[t])).sum::<f64>() / FINGERTIPS.len() as f64;
    GateDistances { interhand_tips_m: tips, inter_wrist_m: dist(frame.body_pos[WRISTS[0]], frame.body_pos[WRISTS[1]]) }
}

/// Logistic falling from `edge` at `band.lo_m` to 1 − `edge` at `band.hi_m`.
pub fn close_gate(band: &DistanceBand, edge: f64, d: f64) -> f64 {
    let centre = 0.5 * (band.lo_m + band.hi_m);
    let slope = 2.0 * (edge / (1.0 - edge)).ln() / (band.hi_m - band.lo_m);
    1.0 / (1.0 + (slope * (d - centre)).exp())
}

/// Logistic rising from 1 − `edge` at `band.lo_m` to `edge` at `band.hi_m`.
pub fn far_gate(band: &DistanceBand, edge: f64, d: f64) -> f64 {
    1.0 - close_gate(band, edge, d)
}

/// The gates from already measured distances.
pub fn reward_gates_at(cfg: &RewardGateConfig, d: &GateDistances) -> RewardGates {
    RewardGates {
        interhand_tips: close_gate(&cfg.interhand_tips, cfg.edge_level, d.interhand_tips_m),
        inter_wrist: close_gate(&cfg.inter_wrist, cfg.edge_level, d.inter_wrist_m),
        wrist_dir_far: far_gate(&cfg.wrist_dir_far, cfg.edge_level, d.inter_wrist_m),
    }
}

/// The reward gates of one human reference frame.
pub fn reward_gates(cfg: &RewardGateConfig, frame: &HumanFrame) -> RewardGates {
    reward_gates_at(cfg, &gate_distances(frame))
}
