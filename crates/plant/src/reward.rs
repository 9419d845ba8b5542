//! The residual reward of design.md §11.4:
//! r_t = Δt [ Σ_k w_k G_k,t ρ_k(E_k,t) + Σ_j λ_j c_j,t ],  ρ_k(E) = exp(−E/σ_k²).
//!
//! Rotations use squared geodesic angles, directions cosine error, positions and
//! distances mean squared errors; the gates G come from human-reference distances only
//! (bodyhand-coordination), every other term has G = 1. Each term is kept separately in
//! [`RewardTerms`] so training logs them per iteration.

use crate::config::RewardConfig;
use crate::geometry::{dist, geodesic, inter_wrist, v, RobotGeometry};
use crate::reference::FrameGeometry;
use bodyhand_coordination::RewardGates;
use bodyhand_robot::JointInfo;
use serde::Serialize;

pub use bodyhand_motion::timing::CONTROL_DT;

/// Names of the logged terms, in [`RewardTerms::values`] order.
pub const TERM_NAMES: [&str; RewardTerms::COUNT] = [
    "root_ori",
    "root_xy",
    "wrist_root_ori",
    "wrist_dir",
    "thumb_tips",
    "interhand_tips",
    "inter_wrist_pos",
    "inter_wrist_rot",
    "cost_joint_motion",
    "cost_soft_limit",
    "cost_self_collision",
    "cost_residual",
    "cost_lower_body",
    "cost_temporal",
    "total",
];

/// Weighted, gated contributions of every term to one step's reward (already × Δt);
/// the `cost_*` terms are ≤ 0 and carry the curriculum's cost scale.
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct RewardTerms {
    pub root_ori: f64,
    pub root_xy: f64,
    pub wrist_root_ori: f64,
    pub wrist_dir: f64,
    pub thumb_tips: f64,
    pub interhand_tips: f64,
    pub inter_wrist_pos: f64,
    pub inter_wrist_rot: f64,
    pub cost_joint_motion: f64,
    pub cost_soft_limit: f64,
    pub cost_self_collision: f64,
    pub cost_residual: f64,
    pub cost_lower_body: f64,
    pub cost_temporal: f64,
    /// The sum of the other terms: the step's reward.
    pub total: f64,
}

impl RewardTerms {
    /// Logged values a step (the terms and their total).
    pub const COUNT: usize = 15;

    /// Every term then the total, in [`TERM_NAMES`] order.
    pub fn values(&self) -> [f64; Self::COUNT] {
        [
            self.root_ori,
            self.root_xy,
            self.wrist_root_ori,
            self.wrist_dir,
            self.thumb_tips,
            self.interhand_tips,
            self.inter_wrist_pos,
            self.inter_wrist_rot,
            self.cost_joint_motion,
            self.cost_soft_limit,
            self.cost_self_collision,
            self.cost_residual,
            self.cost_lower_body,
            self.cost_temporal,
            self.total,
        ]
    }
}

pub struct RewardContext<'a> {
    pub cfg: &'a RewardConfig,
    pub robot: &'a RobotGeometry,
    pub reference: &'a FrameGeometry,
    pub human_thumb_dist: &'a [[f64; 4]; 2],
    pub gates: RewardGates,
    pub qpos: &'a [f64],
    pub qvel: &'a [f64],
    pub body: &'a [JointInfo],
    pub hand: &'a [JointInfo],
    pub self_contacts: usize,
    /// Raw residual heads.
    pub u: &'a [f64],
    pub active: &'a [bool],
    pub leg_channels: &'a [bool],
    /// Applied correction (merged − generator), this and the previous tick.
    pub applied: &'a [f64],
    pub prev_applied: &'a [f64],
    /// Curriculum factor on the costs.
    pub cost_scale: f64,
}

fn rho(e: f64, sigma: f64) -> f64 {
    (-e / (sigma * sigma)).exp()
}

/// Unit direction from the root to a point, in the root frame.
fn direction(root_rot: &crate::geometry::Mat3, root: [f64; 3], p: [f64; 3]) -> nalgebra::Vector3<f64> {
    let d = root_rot.transpose() * (v(p) - v(root));
    let n = d.norm();
    if n > 1e-9 {
        d / n
    } else {
        d
    }
}

pub fn reward(c: &RewardContext) -> (f64, RewardTerms) {
    let w = c.cfg;
    let (r, g) = (c.robot, c.reference);
    let e_root_ori = geodesic(&r.root_rot, &g.root_rot).powi(2);
    let root_ori = w.w_root_ori * rho(e_root_ori, w.sigma_root_ori_rad);
    let dxy = (r.root_pos[0] - g.root_pos[0]).powi(2) + (r.root_pos[1] - g.root_pos[1]).powi(2);
    let root_xy = w.w_root_xy * rho(dxy, w.sigma_root_xy_m);

    let mut e_wo = 0.0;
    let mut e_dir = 0.0;
    for h in 0..2 {
        let rr = r.root_rot.transpose() * r.wrist_rot[h];
        let rg = g.root_rot.transpose() * g.wrist_rot[h];
        e_wo += 0.5 * geodesic(&rr, &rg).powi(2);
        let dr = direction(&r.root_rot, r.root_pos, r.wrist_pos[h]);
        let dg = direction(&g.root_rot, g.root_pos, g.wrist_pos[h]);
        e_dir += 0.5 * (1.0 - dr.dot(&dg));
    }
    let wrist_root_ori = w.w_wrist_root_ori * rho(e_wo, w.sigma_wrist_root_ori_rad);
    let wrist_dir = w.w_wrist_dir * c.gates.wrist_dir_far * rho(e_dir, w.sigma_wrist_dir);

    // The fingertip terms over the fingers the robot has (as the metrics); a robot with
    // no such pair has no such term (0, not a free full reward).
    let thumb_pairs = r.fingers.thumb_pairs().count();
    let thumb_tips = if thumb_pairs == 0 {
        0.0
    } else {
        let mut e_thumb = 0.0;
        for (h, f) in r.fingers.thumb_pairs() {
            e_thumb += (dist(r.tips[h][0], r.tips[h][f]) - c.human_thumb_dist[h][f - 1]).powi(2) / thumb_pairs as f64;
        }
        w.w_thumb_tips * rho(e_thumb, w.sigma_thumb_tips_m)
    };
    let shared = r.fingers.shared().count();
    let interhand_tips = if shared == 0 {
        0.0
    } else {
        let e_tips = r
            .fingers
            .shared()
            .map(|f| (dist(r.tips[0][f], r.tips[1][f]) - dist(g.tip_targets[0][f], g.tip_targets[1][f])).powi(2))
            .sum::<f64>()
            / shared as f64;
        w.w_interhand_tips * c.gates.interhand_tips * rho(e_tips, w.sigma_interhand_tips_m)
    };
    let (pr, rr) = inter_wrist(&r.wrist_pos, &r.wrist_rot);
    let (pg, rg) = inter_wrist(&g.wrist_pos, &g.wrist_rot);
    let inter_wrist_pos = w.w_inter_wrist_pos * c.gates.inter_wrist * rho((pr - pg).norm_squared(), w.sigma_inter_wrist_pos_m);
    let inter_wrist_rot = w.w_inter_wrist_rot * c.gates.inter_wrist * rho(geodesic(&rr, &rg).powi(2), w.sigma_inter_wrist_rot_rad);

    // Costs (c ≥ 0, λ ≤ 0).
    let joints = || c.body.iter().chain(c.hand);
    let n = (c.body.len() + c.hand.len()).max(1) as f64;
    let motion = joints().map(|j| c.qvel[j.dof_adr].powi(2)).sum::<f64>() / n;
    let joint_motion = w.l_joint_motion * motion;
    let soft = joints()
        .map(|j| {
            let span = j.range[1] - j.range[0];
            let m = w.soft_limit_margin * span;
            let q = c.qpos[j.qpos_adr];
            ((j.range[0] + m - q).max(0.0) + (q - (j.range[1] - m)).max(0.0)) / m.max(1e-9)
        })
        .sum::<f64>()
        / n;
    let soft_limit = w.l_soft_limit * soft;
    let self_collision = w.l_self_collision * c.self_contacts as f64;
    let active = c.active.iter().filter(|a| **a).count().max(1) as f64;
    let resid = c.u.iter().zip(c.active).filter(|(_, a)| **a).map(|(u, _)| u.tanh().powi(2)).sum::<f64>() / active;
    let residual = w.l_residual * resid;
    let legs = c.leg_channels.iter().filter(|a| **a).count().max(1) as f64;
    let lower =
        c.u.iter().zip(c.leg_channels).zip(c.active).filter(|((_, l), a)| **l && **a).map(|((u, _), _)| u.tanh().powi(2)).sum::<f64>()
            / legs;
    let lower_body = w.l_lower_body * lower;
    let temporal = c.applied.iter().zip(c.prev_applied).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / active * 100.0;
    let temporal_cost = w.l_temporal * temporal;

    // Costs carry the curriculum scale, then every term the control period (in this
    // order, so the products round as they always have).
    let cost = |x: f64| x * c.cost_scale * CONTROL_DT;
    let mut terms = RewardTerms {
        root_ori: root_ori * CONTROL_DT,
        root_xy: root_xy * CONTROL_DT,
        wrist_root_ori: wrist_root_ori * CONTROL_DT,
        wrist_dir: wrist_dir * CONTROL_DT,
        thumb_tips: thumb_tips * CONTROL_DT,
        interhand_tips: interhand_tips * CONTROL_DT,
        inter_wrist_pos: inter_wrist_pos * CONTROL_DT,
        inter_wrist_rot: inter_wrist_rot * CONTROL_DT,
        cost_joint_motion: cost(joint_motion),
        cost_soft_limit: cost(soft_limit),
        cost_self_collision: cost(self_collision),
        cost_residual: cost(residual),
        cost_lower_body: cost(lower_body),
        cost_temporal: cost(temporal_cost),
        total: 0.0,
    };
    let total: f64 = terms.values()[..RewardTerms::COUNT - 1].iter().sum();
    terms.total = total;
    (total, terms)
}
