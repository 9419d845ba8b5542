//! One plant environment: ao29 with its hands in MuJoCo, driven at 50 Hz by the frozen
//! generators of a [`PlantReference`] through the merge of SPEC §9, with the support
//! harness, terminations, domain randomization, metrics and the reward.
//!
//! In: a reference, a start frame, a seed, and per step the raw residual heads u (61, or
//! none for Residual Off). Out: physics state, the step's reward and terms, termination,
//! the per-episode metrics, and observations (written by `observation`).

use crate::config::PlantConfig;
use crate::geometry::{heading_inverse, Mat3, RobotGeometry};
use crate::harness::{Anchor, Harness};
use crate::metrics::{saturated_channels, EpisodeMetrics, MetricAccumulator};
use crate::reference::{PlantReference, PlantSites};
use crate::reward::{RewardContext, RewardTerms};
use crate::sim::Sim;
use anyhow::{anyhow, Result};
use bodyhand_coordination::{merge_commands, GateChannel, GateMultipliers, MergeLayout, RewardGates};
use bodyhand_hands::{BimanualRetargeter, HandKinematics, HandsConfig};
use bodyhand_robot::Robot;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

pub const BODY_DOF: usize = 29;
pub const HAND_DOF: usize = 32;
pub const RESIDUAL_DIM: usize = BODY_DOF + HAND_DOF;

/// Per-channel residual bounds (s^R) and gates from the profile's groups.
pub fn merge_layout(robot: &Robot) -> MergeLayout {
    let mut body_bound = vec![0.0; robot.body_joints.len()];
    let mut body_gate = vec![GateChannel::Manipulation; robot.body_joints.len()];
    let mut hand_bound = vec![0.0; robot.hand_joints.len()];
    for g in &robot.groups {
        let gate = if g.gate == "locomotion" { GateChannel::Locomotion } else { GateChannel::Manipulation };
        match g.kind {
            bodyhand_robot::GroupKind::Body => {
                for i in g.range.clone() {
                    body_bound[i] = g.residual_bound;
                    body_gate[i] = gate;
                }
            }
            bodyhand_robot::GroupKind::Hand => {
                for i in g.range.clone() {
                    hand_bound[i] = g.residual_bound;
                }
            }
        }
    }
    MergeLayout { body_bound, body_gate, hand_bound }
}

/// Everything static the environments share: the robot, its resolved sites and hands,
/// the merge layout (which a condition may change), and the configuration.
#[derive(Clone)]
pub struct PlantModel {
    pub robot: Arc<Robot>,
    pub sites: PlantSites,
    pub hand_kinematics: Vec<HandKinematics>,
    pub layout: MergeLayout,
    pub cfg: PlantConfig,
    pub height: f64,
    pub mass: f64,
    /// Which legs channels exist (lower-body correction cost).
    pub leg_channels: Vec<bool>,
}

impl PlantModel {
    pub fn new(robot: Arc<Robot>, hands_cfg: &HandsConfig, cfg: PlantConfig) -> Result<PlantModel> {
        if robot.body_joints.len() != BODY_DOF || robot.hand_joints.len() != HAND_DOF {
            return Err(anyhow!(
                "{}: the plant needs {BODY_DOF} body and {HAND_DOF} hand command joints, the profile has {} and {}",
                robot.profile_path.display(),
                robot.body_joints.len(),
                robot.hand_joints.len()
            ));
        }
        let sites = PlantSites::new(&robot)?;
        let hand_kinematics = BimanualRetargeter::new(&robot, hands_cfg)?.hands.iter().map(|h| h.kinematics().clone()).collect();
        let layout = merge_layout(&robot);
        let height = bodyhand_robot::standing_height(&robot);
        let leg_channels = layout.body_gate.iter().map(|g| *g == GateChannel::Locomotion).chain(std::iter::repeat(false).take(HAND_DOF)).collect();
        let mass = Sim::new(&robot).body_mass_total();
        Ok(PlantModel { robot, sites, hand_kinematics, layout, cfg, height, mass, leg_channels })
    }

    /// Channels whose applied scale is nonzero (the raw-saturation denominator).
    pub fn active_channels(&self) -> Vec<bool> {
        self.layout.body_bound.iter().chain(&self.layout.hand_bound).map(|b| *b != 0.0).collect()
    }
}

/// Fixed multipliers replacing the state-dependent ones (the constant-gate ablations).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GateOverrides {
    pub action: Option<GateMultipliers>,
    pub reward: Option<RewardGates>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    pub reward: f64,
    /// Ended by a termination (failure).
    pub terminated: bool,
    /// Reached the end of the reference (success) or the episode step limit.
    pub truncated: bool,
}

pub struct PlantEnv {
    pub model: Arc<PlantModel>,
    pub sim: Sim,
    pub reference: Arc<PlantReference>,
    /// Current reference frame (the one the robot was last commanded towards).
    pub t: usize,
    pub steps: usize,
    pub overrides: GateOverrides,
    harness_strength: f64,
    rng: ChaCha8Rng,
    /// Merged commands of this and the previous tick: 29 normalized body, 32 hand (rad).
    pub merged: [f64; RESIDUAL_DIM],
    pub prev_merged: [f64; RESIDUAL_DIM],
    /// Applied residual (merged − generator) of this and the previous tick.
    applied: [f64; RESIDUAL_DIM],
    prev_applied: [f64; RESIDUAL_DIM],
    u: [f64; RESIDUAL_DIM],
    pub robot_geometry: RobotGeometry,
    pub terms: RewardTerms,
    metrics: MetricAccumulator,
    active: Vec<bool>,
    pub terminated: bool,
    /// Curriculum factor on every cost weight λ (1 = the configured weights).
    pub cost_scale: f64,
    /// Seeded observation noise draws of this tick (regenerated each step).
    pub(crate) noise_rng: ChaCha8Rng,
}

impl PlantEnv {
    pub fn new(model: Arc<PlantModel>, reference: Arc<PlantReference>) -> PlantEnv {
        let sim = Sim::new(&model.robot);
        let active = model.active_channels();
        let harness_strength = model.cfg.harness.strength;
        let mut env = PlantEnv {
            robot_geometry: RobotGeometry::read(&sim, &model.sites, model.robot.root_qpos_adr),
            sim,
            reference,
            t: 0,
            steps: 0,
            overrides: GateOverrides::default(),
            harness_strength,
            rng: ChaCha8Rng::seed_from_u64(0),
            merged: [0.0; RESIDUAL_DIM],
            prev_merged: [0.0; RESIDUAL_DIM],
            applied: [0.0; RESIDUAL_DIM],
            prev_applied: [0.0; RESIDUAL_DIM],
            u: [0.0; RESIDUAL_DIM],
            terms: RewardTerms::default(),
            metrics: MetricAccumulator::default(),
            active,
            terminated: false,
            cost_scale: 1.0,
            noise_rng: ChaCha8Rng::seed_from_u64(1),
            model,
        };
        env.reset(env.reference.clone(), 0, 0, false);
        env
    }

    /// Starts an episode at `frame` of `reference`: posture and velocities from the
    /// reference (hands at their generator command), model parameters redrawn from `seed`.
    pub fn reset(&mut self, reference: Arc<PlantReference>, frame: usize, seed: u64, randomize: bool) {
        self.reset_with(reference, frame, seed, if randomize { 1.0 } else { 0.0 }, false);
    }

    /// [`PlantEnv::reset`] with the curriculum's knobs: randomization ranges scaled by
    /// `randomization_scale`, and with `default_pose` the body starts in the robot's default
    /// posture (at the reference root) instead of the reference posture.
    pub fn reset_with(&mut self, reference: Arc<PlantReference>, frame: usize, seed: u64, randomization_scale: f64, default_pose: bool) {
        self.reference = reference;
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.noise_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9E37_79B9_7F4A_7C15);
        let r0 = self.model.cfg.randomization;
        let k = randomization_scale.clamp(0.0, 1.0);
        let dr = crate::sim::Randomization { friction: r0.friction * k, link_mass: r0.link_mass * k, pd_gains: r0.pd_gains * k };
        self.sim.randomize(&dr, &mut self.rng);
        let r = self.reference.clone();
        let t = frame.min(r.frames().saturating_sub(2));
        self.t = t;
        self.steps = 0;
        self.terminated = false;
        self.sim.clear_dynamics();
        self.sim.set_time(0.0);
        {
            let q = self.sim.qpos_mut();
            q.copy_from_slice(&r.q_ref[t]);
        }
        let mut q = r.q_ref[t].clone();
        if default_pose {
            for j in &self.model.robot.body_joints {
                q[j.qpos_adr] = j.default_pos;
            }
        }
        for (k, hk) in self.model.hand_kinematics.iter().enumerate() {
            hk.write_qpos(&r.q_hand[t][16 * k..16 * k + 16], &mut q);
        }
        self.sim.qpos_mut().copy_from_slice(&q);
        if default_pose {
            let d = self.model.robot.root_dof_adr;
            let v = self.sim.qvel_mut();
            v.fill(0.0);
            v[d..d + 6].copy_from_slice(&r.qvel_ref[t][d..d + 6]);
        } else {
            self.sim.qvel_mut().copy_from_slice(&r.qvel_ref[t]);
        }
        self.set_harness_damping();
        self.sim.forward();
        for i in 0..BODY_DOF {
            self.merged[i] = r.a_body[t][i];
        }
        for i in 0..HAND_DOF {
            self.merged[BODY_DOF + i] = r.q_hand[t][i];
        }
        self.prev_merged = self.merged;
        self.applied = [0.0; RESIDUAL_DIM];
        self.prev_applied = [0.0; RESIDUAL_DIM];
        self.u = [0.0; RESIDUAL_DIM];
        self.metrics = MetricAccumulator::default();
        self.robot_geometry = RobotGeometry::read(&self.sim, &self.model.sites, self.model.robot.root_qpos_adr);
    }

    /// Support-harness strength (0 = off, 1 = nominal weld); takes effect immediately.
    pub fn set_harness_strength(&mut self, s: f64) {
        self.harness_strength = s;
        self.set_harness_damping();
    }

    pub fn harness_strength(&self) -> f64 {
        self.harness_strength
    }

    pub fn gate(&self, t: usize) -> GateMultipliers {
        self.overrides.action.unwrap_or(GateMultipliers { manip: self.reference.gate[t].0, loco: self.reference.gate[t].1 })
    }

    pub fn reward_gates(&self, t: usize) -> RewardGates {
        self.overrides.reward.unwrap_or(self.reference.reward_gates[t])
    }

    /// Frames left before the reference ends.
    pub fn remaining(&self) -> usize {
        self.reference.frames() - 1 - self.t
    }

    /// One 50 Hz control step. `residual`: the raw heads (29 body then 32 hand), or None
    /// for zero heads (Residual Off still goes through the merge).
    pub fn step(&mut self, residual: Option<&[f32]>) -> StepOutcome {
        let model = self.model.clone();
        let robot = &model.robot;
        self.t += 1;
        self.steps += 1;
        let t = self.t;
        let reference = self.reference.clone();
        match residual {
            Some(u) => {
                for (d, s) in self.u.iter_mut().zip(u) {
                    *d = *s as f64;
                }
                self.metrics.add_saturation(saturated_channels(u, &self.active), self.active.iter().filter(|a| **a).count());
            }
            None => self.u = [0.0; RESIDUAL_DIM],
        }
        self.prev_merged = self.merged;
        self.prev_applied = self.applied;
        let gate = self.gate(t);
        let (body, hand) = self.merged.split_at_mut(BODY_DOF);
        let (ub, uh) = self.u.split_at(BODY_DOF);
        merge_commands(&model.layout, gate, 1.0, &reference.a_body[t], &reference.q_hand[t], ub, uh, body, hand);
        for i in 0..BODY_DOF {
            self.applied[i] = self.merged[i] - reference.a_body[t][i];
        }
        for i in 0..HAND_DOF {
            self.applied[BODY_DOF + i] = self.merged[BODY_DOF + i] - reference.q_hand[t][i];
        }
        for (i, j) in robot.body_joints.iter().enumerate() {
            let target = j.default_pos + self.merged[i] * j.action_scale;
            let r = self.sim.ctrl_range(j.actuator_id);
            self.sim.ctrl_mut()[j.actuator_id] = target.clamp(r[0], r[1]);
        }
        for (i, j) in robot.hand_joints.iter().enumerate() {
            let r = self.sim.ctrl_range(j.actuator_id);
            self.sim.ctrl_mut()[j.actuator_id] = self.merged[BODY_DOF + i].clamp(r[0], r[1]);
        }
        // MuJoCo's split step: the state is always left after `step1`, so the controls and
        // harness wrench set here feed `step2`, and after the last substep the kinematics
        // (site poses, contacts) already describe the new state without another pass.
        for _ in 0..model.cfg.substeps {
            self.apply_harness(t);
            self.sim.step2();
            self.sim.step1();
        }
        if self.sim.diverged() {
            self.terminated = true;
            return StepOutcome { reward: 0.0, terminated: true, truncated: false };
        }
        self.robot_geometry = RobotGeometry::read(&self.sim, &model.sites, robot.root_qpos_adr);
        let g = &reference.geometry[t];
        self.metrics.add(&self.robot_geometry, g, &reference.human_thumb_dist[t], model.height);

        let ctx = RewardContext {
            cfg: &model.cfg.reward,
            robot: &self.robot_geometry,
            reference: g,
            human_thumb_dist: &reference.human_thumb_dist[t],
            gates: self.reward_gates(t),
            qvel: self.sim.qvel(),
            qpos: self.sim.qpos(),
            body: &robot.body_joints,
            hand: &robot.hand_joints,
            self_contacts: self.sim.self_contacts(),
            u: &self.u,
            active: &self.active,
            leg_channels: &model.leg_channels,
            applied: &self.applied,
            prev_applied: &self.prev_applied,
            cost_scale: self.cost_scale,
        };
        let (reward, terms) = crate::reward::reward(&ctx);
        self.terms = terms;

        let failed = model.cfg.termination.failed(&self.robot_geometry, g, model.height);
        if failed {
            self.terminated = true;
        }
        let truncated = !failed && (self.remaining() == 0 || self.steps >= model.cfg.max_episode_steps);
        StepOutcome { reward, terminated: failed, truncated }
    }

    fn harness(&self) -> Harness {
        let mut h = Harness::new(&self.model.cfg.harness, self.model.mass, self.model.height);
        h.strength = self.harness_strength;
        h
    }

    fn set_harness_damping(&mut self) {
        let h = self.harness();
        h.set_damping(&mut self.sim, self.model.robot.root_dof_adr);
    }

    /// The soft weld towards the reference root of frame `t`.
    fn apply_harness(&mut self, t: usize) {
        let h = self.harness();
        let robot = &self.model.robot;
        let g = &self.reference.geometry[t];
        let vref = &self.reference.qvel_ref[t];
        let d = robot.root_dof_adr;
        let anchor = Anchor {
            pos: g.root_pos,
            rot: &g.root_rot,
            vel: Vector3::new(vref[d], vref[d + 1], vref[d + 2]),
            ang_vel: g.root_rot * Vector3::new(vref[d + 3], vref[d + 4], vref[d + 5]),
        };
        h.apply(&mut self.sim, robot.root_body, robot.root_qpos_adr, &anchor);
    }

    pub fn episode_metrics(&self) -> EpisodeMetrics {
        self.metrics.finish(!self.terminated && self.remaining() == 0)
    }

    pub(crate) fn noise(&mut self, sigma: f64) -> f32 {
        if sigma == 0.0 {
            return 0.0;
        }
        let n: f64 = self.noise_rng.sample(rand_distr::StandardNormal);
        (sigma * n) as f32
    }

    pub fn heading_frame(&self) -> Mat3 {
        heading_inverse(&self.robot_geometry.root_rot)
    }
}
