//! The tracking reward of the tracker task (BeyondMimic's recipe on the profile's key
//! sites): Gaussian kernels exp(−e²/σ²) on the anchor (root) position and orientation,
//! the key sites' positions relative to the anchor (head, wrists, ankles), the joint
//! positions, and the root's linear and angular velocity; minus costs on the action
//! rate, soft joint-limit violations, and the support harness's effort (so a policy that
//! leans on the harness pays for it while the curriculum lowers it).

use crate::geometry::{geodesic, heading_inverse, v, Mat3, RobotGeometry};
use crate::reference::FrameGeometry;
use bodyhand_robot::JointInfo;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Weights and kernel widths (SI: m, rad, m/s, rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackingRewardConfig {
    pub w_anchor_pos: f64,
    pub sigma_anchor_pos_m: f64,
    pub w_anchor_ori: f64,
    pub sigma_anchor_ori_rad: f64,
    pub w_body_pos: f64,
    pub sigma_body_pos_m: f64,
    pub w_joint_pos: f64,
    pub sigma_joint_pos_rad: f64,
    pub w_lin_vel: f64,
    pub sigma_lin_vel_m_s: f64,
    pub w_ang_vel: f64,
    pub sigma_ang_vel_rad_s: f64,
    /// Cost on Σ(a_t − a_{t−1})² (policy units).
    pub l_action_rate: f64,
    /// Cost per radian beyond the soft joint limits (the range shrunk by `soft_limit_margin` each side).
    pub l_joint_limit: f64,
    pub soft_limit_margin: f64,
    /// Cost on the harness force over the robot's weight.
    pub l_harness: f64,
}

impl Default for TrackingRewardConfig {
    // BeyondMimic's angular-velocity kernel width is the literal 3.14 rad/s, not π.
    #[allow(clippy::approx_constant)]
    fn default() -> Self {
        TrackingRewardConfig {
            w_anchor_pos: 0.5,
            sigma_anchor_pos_m: 0.3,
            w_anchor_ori: 0.5,
            sigma_anchor_ori_rad: 0.4,
            w_body_pos: 1.0,
            sigma_body_pos_m: 0.3,
            w_joint_pos: 1.0,
            sigma_joint_pos_rad: 0.5,
            w_lin_vel: 1.0,
            sigma_lin_vel_m_s: 1.0,
            w_ang_vel: 1.0,
            sigma_ang_vel_rad_s: 3.14,
            l_action_rate: 0.05,
            l_joint_limit: 10.0,
            soft_limit_margin: 0.05,
            l_harness: 1.0,
        }
    }
}

/// One step's reward terms, weighted (their sum is the reward).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TrackingTerms {
    pub anchor_pos: f64,
    pub anchor_ori: f64,
    pub body_pos: f64,
    pub joint_pos: f64,
    pub lin_vel: f64,
    pub ang_vel: f64,
    pub action_rate: f64,
    pub joint_limit: f64,
    pub harness: f64,
}

impl TrackingTerms {
    pub const NAMES: [&'static str; 9] =
        ["anchor_pos", "anchor_ori", "body_pos", "joint_pos", "lin_vel", "ang_vel", "action_rate", "joint_limit", "harness"];

    pub fn values(&self) -> [f64; 9] {
        [
            self.anchor_pos,
            self.anchor_ori,
            self.body_pos,
            self.joint_pos,
            self.lin_vel,
            self.ang_vel,
            self.action_rate,
            self.joint_limit,
            self.harness,
        ]
    }

    pub fn total(&self) -> f64 {
        self.values().iter().sum()
    }
}

/// What one step's reward reads.
pub struct TrackingContext<'a> {
    pub robot: &'a RobotGeometry,
    pub reference: &'a FrameGeometry,
    pub qpos: &'a [f64],
    pub qvel: &'a [f64],
    pub q_ref: &'a [f64],
    pub qvel_ref: &'a [f64],
    pub joints: &'a [JointInfo],
    pub root_dof_adr: usize,
    pub action: &'a [f32],
    pub prev_action: &'a [f32],
    /// Harness force magnitude over the robot's weight.
    pub harness_load: f64,
}

fn kernel(err_sq: f64, sigma: f64) -> f64 {
    (-err_sq / (sigma * sigma)).exp()
}

/// Site positions relative to the root in a heading-aligned frame, so the body-shape term
/// does not double-count a root offset the anchor term already pays for.
fn relative(sites: &[[f64; 3]; 5], root: [f64; 3], rot: &Mat3) -> [Vector3<f64>; 5] {
    let h = heading_inverse(rot);
    sites.map(|p| h * (v(p) - v(root)))
}

pub fn tracking_reward(cfg: &TrackingRewardConfig, c: &TrackingContext) -> TrackingTerms {
    let (r, g) = (c.robot, c.reference);
    let anchor_pos = (v(r.root_pos) - v(g.root_pos)).norm_squared();
    let anchor_ori = geodesic(&r.root_rot, &g.root_rot).powi(2);
    let (rb, gb) = (relative(&r.distal, r.root_pos, &r.root_rot), relative(&g.ref_distal, g.root_pos, &g.root_rot));
    let body_pos = rb.iter().zip(&gb).map(|(a, b)| (a - b).norm_squared()).sum::<f64>() / rb.len() as f64;
    let joint_pos = c.joints.iter().map(|j| (c.qpos[j.qpos_adr] - c.q_ref[j.qpos_adr]).powi(2)).sum::<f64>() / c.joints.len().max(1) as f64;
    let d = c.root_dof_adr;
    let lin = (0..3).map(|k| (c.qvel[d + k] - c.qvel_ref[d + k]).powi(2)).sum::<f64>();
    let ang = (3..6).map(|k| (c.qvel[d + k] - c.qvel_ref[d + k]).powi(2)).sum::<f64>();
    let rate = c.action.iter().zip(c.prev_action).map(|(a, b)| ((a - b) as f64).powi(2)).sum::<f64>();
    let limit = c
        .joints
        .iter()
        .map(|j| {
            let (lo, hi) = (j.range[0] + cfg.soft_limit_margin, j.range[1] - cfg.soft_limit_margin);
            let q = c.qpos[j.qpos_adr];
            (lo - q).max(0.0) + (q - hi).max(0.0)
        })
        .sum::<f64>();
    TrackingTerms {
        anchor_pos: cfg.w_anchor_pos * kernel(anchor_pos, cfg.sigma_anchor_pos_m),
        anchor_ori: cfg.w_anchor_ori * kernel(anchor_ori, cfg.sigma_anchor_ori_rad),
        body_pos: cfg.w_body_pos * kernel(body_pos, cfg.sigma_body_pos_m),
        joint_pos: cfg.w_joint_pos * kernel(joint_pos, cfg.sigma_joint_pos_rad),
        lin_vel: cfg.w_lin_vel * kernel(lin, cfg.sigma_lin_vel_m_s),
        ang_vel: cfg.w_ang_vel * kernel(ang, cfg.sigma_ang_vel_rad_s),
        action_rate: -cfg.l_action_rate * rate,
        joint_limit: -cfg.l_joint_limit * limit,
        harness: -cfg.l_harness * c.harness_load,
    }
}
