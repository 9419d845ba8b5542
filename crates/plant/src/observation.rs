//! Observations of the residual policy (design.md §11.2-11.3) in the training and evaluation plant:
//! the actor's from the one builder the live loop uses too
//! (`control::observation`), with the seeded corruption of the plant's configuration;
//! and the asymmetric critic's: the clean actor inputs, every future frame up to +9,
//! local hand geometry of robot and human, root linear velocity and the reward gates.

use crate::control::observation::{write_body_reference, ObsWriter, BODY_REFERENCE_PER_FRAME};
use crate::control::ReferenceWindow;
use crate::env::PlantEnv;
use crate::geometry::{dist, inter_wrist, v, FingerSet};
use bodyhand_policy::env::Segment;

pub use crate::control::observation::{actor_layout, dim, ACTOR_FUTURE};

/// Future offsets only the critic sees.
pub const CRITIC_FUTURE: [usize; 6] = [1, 2, 4, 5, 7, 8];
/// Robot and reference inter-wrist transforms (2 × (3 + 6)), and the robot's and the
/// reference's inter-hand fingertip distance of each finger both hands have (× 2) and
/// within-hand thumb distance of each thumb pair (× 2); ao29 (five fingers a hand):
/// 18 + 10 + 16.
pub fn hand_geometry_len(fingers: &FingerSet) -> usize {
    2 * 9 + 2 * fingers.shared().count() + 2 * fingers.thumb_pairs().count()
}

pub fn critic_layout(nb: usize, nh: usize, fingers: &FingerSet) -> Vec<Segment> {
    let mut out = actor_layout(nb, nh);
    let mut offset = dim(&out);
    for (name, len) in [
        ("future_body_reference", BODY_REFERENCE_PER_FRAME * CRITIC_FUTURE.len()),
        ("hand_geometry", hand_geometry_len(fingers)),
        ("root_lin_vel", 3),
        ("reward_gates", 3),
    ] {
        out.push(Segment { name: name.to_string(), offset, len });
        offset += len;
    }
    out
}

impl PlantEnv {
    pub fn actor_dim(&self) -> usize {
        dim(&actor_layout(self.model.body_dof(), self.model.hand_dof()))
    }

    /// Writes the actor observation (`actor_layout`) for the next step into `out`.
    pub fn write_actor_obs(&mut self, out: &mut [f32]) {
        let window = crate::control::ClipWindow::new(&self.reference, self.t + 1);
        let corruption = self.corrupt_observations.then_some((&mut self.noise_rng, self.model.cfg.corruption));
        self.controller.write_observation(&self.state, &window, corruption, out);
    }

    /// Writes the critic observation (`critic_layout`): clean actor inputs and privileged extras.
    pub fn write_critic_obs(&mut self, out: &mut [f32]) {
        let actor = self.actor_dim();
        let window = crate::control::ClipWindow::new(&self.reference, self.t + 1);
        self.controller.write_observation(&self.state, &window, None, &mut out[..actor]);
        let mut w = ObsWriter::new(&mut out[actor..]);
        let root = v(self.state.root_pos());
        for off in CRITIC_FUTURE {
            write_body_reference(&mut w, &window.frame(off), &self.state, root, &mut None);
        }
        let r = &self.reference;
        let nt = (self.t + 1).min(r.frames() - 1);
        let rg = self.robot_geometry;
        let tc = self.t.min(r.frames() - 1);
        let g = &r.geometry[tc];
        let (pr, rotr) = inter_wrist(&rg.wrist_pos, &rg.wrist_rot);
        let (pg, rotg) = inter_wrist(&g.wrist_pos, &g.wrist_rot);
        w.push3(pr);
        w.push_rot6(&rotr);
        w.push3(pg);
        w.push_rot6(&rotg);
        for f in rg.fingers.shared() {
            w.push(dist(rg.tips[0][f], rg.tips[1][f]));
            w.push(dist(g.tip_targets[0][f], g.tip_targets[1][f]));
        }
        for (h, f) in rg.fingers.thumb_pairs() {
            w.push(dist(rg.tips[h][0], rg.tips[h][f]));
            w.push(r.human_thumb_dist[tc][h][f - 1]);
        }
        let d = self.model.robot.root_dof_adr;
        for k in 0..3 {
            w.push(self.sim.qvel()[d + k]);
        }
        let gates = self.reward_gates(nt);
        w.push(gates.interhand_tips);
        w.push(gates.inter_wrist);
        w.push(gates.wrist_dir_far);
        debug_assert_eq!(actor + w.written(), dim(&critic_layout(self.model.body_dof(), self.model.hand_dof(), &self.model.sites.fingers)));
    }
}
