//! Observations of the residual policy (SPEC §11) and its asymmetric critic.
//!
//! Actor: the generator commands a^B and q^H, the action-gate multipliers, the
//! root-local body reference for the current frame and the buffered future (+3, +6, +9
//! frames: the teleop buffer supplies nine), the wrist-local hand reference, and
//! proprioception (projected gravity, base angular velocity, joint positions and
//! velocities, previous merged commands). Proprioception and reference positions carry
//! the seeded corruption. Critic: the clean actor inputs, every future frame up to +9,
//! local hand geometry of robot and human, root linear velocity and the reward gates.

use crate::env::{PlantEnv, BODY_DOF, HAND_DOF, RESIDUAL_DIM};
use crate::geometry::{dist, heading_inverse, inter_wrist, quat_to_mat, v, Mat3};
use bodyhand_learn::env::{layout, Segment};
use bodyhand_motion::canonical::FINGERTIPS;
use nalgebra::Vector3;

/// Future offsets the actor sees (frames at 50 Hz).
pub const ACTOR_FUTURE: [usize; 4] = [0, 3, 6, 9];
/// Future offsets only the critic sees.
pub const CRITIC_FUTURE: [usize; 6] = [1, 2, 4, 5, 7, 8];
const BODY_REF_PER_FRAME: usize = 25;
const JOINTS: usize = BODY_DOF + HAND_DOF;

pub fn actor_layout() -> Vec<Segment> {
    layout(&[
        ("a_body", BODY_DOF),
        ("q_hand", HAND_DOF),
        ("gate", 2),
        ("body_reference", BODY_REF_PER_FRAME * ACTOR_FUTURE.len()),
        ("hand_reference", 45),
        ("projected_gravity", 3),
        ("base_ang_vel", 3),
        ("joint_pos", JOINTS),
        ("joint_vel", JOINTS),
        ("prev_commands", RESIDUAL_DIM),
    ])
}

pub fn critic_layout() -> Vec<Segment> {
    let mut parts: Vec<(&str, usize)> = vec![];
    let actor = actor_layout();
    let mut out = actor.clone();
    let mut offset = actor.last().map(|s| s.offset + s.len).unwrap_or(0);
    parts.push(("future_body_reference", BODY_REF_PER_FRAME * CRITIC_FUTURE.len()));
    parts.push(("hand_geometry", 44));
    parts.push(("root_lin_vel", 3));
    parts.push(("reward_gates", 3));
    for (name, len) in parts {
        out.push(Segment { name: name.to_string(), offset, len });
        offset += len;
    }
    out
}

pub fn dim(l: &[Segment]) -> usize {
    l.last().map(|s| s.offset + s.len).unwrap_or(0)
}

struct Writer<'a> {
    out: &'a mut [f32],
    i: usize,
}

impl Writer<'_> {
    fn push(&mut self, x: f64) {
        self.out[self.i] = x as f32;
        self.i += 1;
    }
    fn push3(&mut self, x: Vector3<f64>) {
        self.push(x.x);
        self.push(x.y);
        self.push(x.z);
    }
    /// First two columns of a rotation (a continuous 6-D encoding).
    fn push_rot6(&mut self, r: &Mat3) {
        for c in 0..2 {
            for k in 0..3 {
                self.push(r[(k, c)]);
            }
        }
    }
}

impl PlantEnv {
    fn body_reference(&mut self, w: &mut Writer, offset: usize, noisy: bool) {
        let r = self.reference.clone();
        let k = (self.t + offset).min(r.frames() - 1);
        let g = &r.geometry[k];
        let sigma = if noisy { self.model.cfg.corruption.reference_pos_m } else { 0.0 };
        let hinv = heading_inverse(&g.root_rot);
        for h in 0..2 {
            let p = hinv * (v(g.wrist_pos[h]) - v(g.root_pos));
            w.push3(p + Vector3::new(self.noise(sigma) as f64, self.noise(sigma) as f64, self.noise(sigma) as f64));
        }
        for h in 0..2 {
            w.push_rot6(&(g.root_rot.transpose() * g.wrist_rot[h]));
        }
        w.push(g.root_pos[2] + self.noise(sigma) as f64);
        w.push3(g.root_rot.transpose() * Vector3::new(0.0, 0.0, -1.0));
        let robot_h = self.heading_frame();
        w.push3(robot_h * (v(g.root_pos) - v(self.robot_geometry.root_pos)));
    }

    /// Writes the actor observation (`actor_layout`) into `out`.
    pub fn write_actor_obs(&mut self, out: &mut [f32]) {
        let mut w = Writer { out, i: 0 };
        self.write_actor_into(&mut w, true);
        debug_assert_eq!(w.i, dim(&actor_layout()));
    }

    fn write_actor_into(&mut self, w: &mut Writer, noisy: bool) {
        let r = self.reference.clone();
        let t = self.t.min(r.frames() - 1);
        let nt = (t + 1).min(r.frames() - 1);
        for x in &r.a_body[nt] {
            w.push(*x);
        }
        for x in &r.q_hand[nt] {
            w.push(*x);
        }
        let gate = self.gate(nt);
        w.push(gate.manip);
        w.push(gate.loco);
        for off in ACTOR_FUTURE {
            self.body_reference(w, 1 + off, noisy);
        }
        // Hand reference: human fingertips in each human wrist frame, and the inter-hand
        // fingertip vectors in the left wrist frame.
        let hf = &r.human[nt];
        let wr = [quat_to_mat(hf.hands[0].wrist_quat), quat_to_mat(hf.hands[1].wrist_quat)];
        let sigma = if noisy { self.model.cfg.corruption.reference_pos_m } else { 0.0 };
        for h in 0..2 {
            let wrist = v(hf.hands[h].keypoints[0]);
            for f in FINGERTIPS {
                let p = wr[h].transpose() * (v(hf.hands[h].keypoints[f]) - wrist);
                w.push3(p + Vector3::new(self.noise(sigma) as f64, self.noise(sigma) as f64, self.noise(sigma) as f64));
            }
        }
        for f in FINGERTIPS {
            w.push3(wr[0].transpose() * (v(hf.hands[1].keypoints[f]) - v(hf.hands[0].keypoints[f])));
        }
        // Proprioception.
        let c = self.model.cfg.corruption;
        let (sg, sw, sp, sv) = if noisy { (c.gravity, c.ang_vel_rad_s, c.joint_pos_rad, c.joint_vel_rad_s) } else { (0.0, 0.0, 0.0, 0.0) };
        let rr = self.robot_geometry.root_rot;
        let grav = rr.transpose() * Vector3::new(0.0, 0.0, -1.0);
        for k in 0..3 {
            let n = self.noise(sg) as f64;
            w.push(grav[k] + n);
        }
        let d = self.model.robot.root_dof_adr;
        for k in 0..3 {
            let n = self.noise(sw) as f64;
            w.push(self.sim.qvel()[d + 3 + k] + n);
        }
        let model = self.model.clone();
        for j in model.robot.body_joints.iter().chain(&model.robot.hand_joints) {
            let n = self.noise(sp) as f64;
            w.push(self.sim.qpos()[j.qpos_adr] - j.default_pos + n);
        }
        for j in model.robot.body_joints.iter().chain(&model.robot.hand_joints) {
            let n = self.noise(sv) as f64;
            w.push(0.1 * (self.sim.qvel()[j.dof_adr] + n));
        }
        for x in self.merged {
            w.push(x);
        }
    }

    /// Writes the critic observation (`critic_layout`): clean actor inputs and privileged extras.
    pub fn write_critic_obs(&mut self, out: &mut [f32]) {
        let mut w = Writer { out, i: 0 };
        self.write_actor_into(&mut w, false);
        for off in CRITIC_FUTURE {
            self.body_reference(&mut w, 1 + off, false);
        }
        let r = self.reference.clone();
        let nt = (self.t + 1).min(r.frames() - 1);
        let rg = self.robot_geometry;
        let g = &r.geometry[self.t.min(r.frames() - 1)];
        let (pr, rotr) = inter_wrist(&rg.wrist_pos, &rg.wrist_rot);
        let (pg, rotg) = inter_wrist(&g.wrist_pos, &g.wrist_rot);
        w.push3(pr);
        w.push_rot6(&rotr);
        w.push3(pg);
        w.push_rot6(&rotg);
        for f in 0..5 {
            w.push(dist(rg.tips[0][f], rg.tips[1][f]));
            w.push(dist(g.tip_targets[0][f], g.tip_targets[1][f]));
        }
        for h in 0..2 {
            for f in 1..5 {
                w.push(dist(rg.tips[h][0], rg.tips[h][f]));
                w.push(r.human_thumb_dist[self.t.min(r.frames() - 1)][h][f - 1]);
            }
        }
        let d = self.model.robot.root_dof_adr;
        for k in 0..3 {
            w.push(self.sim.qvel()[d + k]);
        }
        let gates = self.reward_gates(nt);
        w.push(gates.interhand_tips);
        w.push(gates.inter_wrist);
        w.push(gates.wrist_dir_far);
        debug_assert_eq!(w.i, dim(&critic_layout()));
    }
}
