//! One plant environment: the robot in MuJoCo, driven at 50 Hz by the [`Controller`]
//! (action gate, body tracker, hand command, merge) on a [`PlantReference`], with the
//! support harness, terminations, domain randomization, metrics and the reward.
//!
//! In: a reference, a start frame, a seed, and per step the raw residual heads u (body
//! then hand, or none for Residual Off). Out: physics state, the step's reward and terms,
//! termination, the per-episode metrics, and observations (written by `observation`).

use crate::config::{PlantConfig, TerminationCause};
use crate::control::{
    actuate, hold_placed_pose, Anchor, BodyTracker, ClipWindow, CommandRateLimit, Controller, HandCouplings, ReferenceTracker, RobotState,
};
use crate::error::PlantError;
use crate::geometry::RobotGeometry;
use crate::harness::Harness;
use crate::metrics::{saturated_channels, EpisodeMetrics, MetricAccumulator};
use crate::reference::{PlantReference, PlantSites};
use crate::reward::{RewardContext, RewardTerms};
use crate::sim::{Sim, SimState};
use bodyhand_coordination::{GateChannel, GateMultipliers, MergeLayout, RewardGates};
use bodyhand_hands::{HandKinematics, HandsConfig};
use bodyhand_policy::env::StateError;
use bodyhand_robot::Robot;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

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
/// the merge layout (which a condition may change), the body tracker every environment
/// copies, and the configuration.
pub struct PlantModel {
    pub robot: Arc<Robot>,
    pub sites: PlantSites,
    pub hand_kinematics: Vec<HandKinematics>,
    /// The hand config's declared couplings, simulated (empty for ao29: its MJCF's
    /// equalities couple its passive joints).
    pub couplings: HandCouplings,
    pub layout: MergeLayout,
    pub cfg: PlantConfig,
    pub height: f64,
    pub mass: f64,
    /// Which channels follow the locomotion gate (lower-body correction cost).
    pub leg_channels: Vec<bool>,
    pub tracker: Box<dyn BodyTracker>,
    /// The profile's command rate limit, applied unless `cfg.command_rate_limit` is off.
    pub rate_limit: CommandRateLimit,
}

impl Clone for PlantModel {
    fn clone(&self) -> PlantModel {
        PlantModel {
            robot: self.robot.clone(),
            sites: self.sites.clone(),
            hand_kinematics: self.hand_kinematics.clone(),
            couplings: self.couplings.clone(),
            layout: self.layout.clone(),
            cfg: self.cfg.clone(),
            height: self.height,
            mass: self.mass,
            leg_channels: self.leg_channels.clone(),
            tracker: self.tracker.boxed_clone(),
            rate_limit: self.rate_limit.clone(),
        }
    }
}

impl PlantModel {
    /// The plant with the reference tracker; [`PlantModel::with_tracker`] swaps it.
    /// `hands_cfg` may be None for a robot without hands.
    pub fn new(robot: Arc<Robot>, hands_cfg: Option<&HandsConfig>, cfg: PlantConfig) -> Result<PlantModel, PlantError> {
        let sites = PlantSites::new(&robot)?;
        let hand_kinematics = match crate::reference::hand_retargeter(&robot, hands_cfg)? {
            Some(bi) => bi.hands.iter().map(|h| h.kinematics().clone()).collect(),
            None => Vec::new(),
        };
        let couplings = HandCouplings::new(&robot, hands_cfg.map(|c| c.couplings.as_slice()).unwrap_or_default());
        let layout = merge_layout(&robot);
        let height = bodyhand_robot::standing_height(&robot);
        let leg_channels = layout
            .body_gate
            .iter()
            .map(|g| *g == GateChannel::Locomotion)
            .chain(std::iter::repeat_n(false, robot.hand_joints.len()))
            .collect();
        let mass = Sim::new(&robot).body_mass_total();
        let tracker = Box::new(ReferenceTracker::new(&robot));
        let rate_limit = CommandRateLimit::of_profile(&robot, crate::reward::CONTROL_DT);
        Ok(PlantModel { robot, sites, hand_kinematics, couplings, layout, cfg, height, mass, leg_channels, tracker, rate_limit })
    }

    pub fn with_tracker(mut self, tracker: Box<dyn BodyTracker>) -> PlantModel {
        self.tracker = tracker;
        self
    }

    pub fn body_dof(&self) -> usize {
        self.robot.body_joints.len()
    }
    pub fn hand_dof(&self) -> usize {
        self.robot.hand_joints.len()
    }
    /// Residual channels: body then hand command joints.
    pub fn residual_dim(&self) -> usize {
        self.body_dof() + self.hand_dof()
    }

    /// Channels whose applied scale is nonzero (the raw-saturation denominator).
    pub fn active_channels(&self) -> Vec<bool> {
        self.layout.body_bound.iter().chain(&self.layout.hand_bound).map(|b| *b != 0.0).collect()
    }

    /// The controller of one environment (or one live loop) on this plant.
    pub fn controller(&self) -> Controller {
        Controller::new(self.robot.clone(), self.layout.clone(), self.tracker.boxed_clone())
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

/// How an episode was started (the arguments of [`PlantEnv::reset_with`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeStart {
    pub frame: usize,
    pub seed: u64,
    pub randomization_scale: f64,
    pub default_pose: bool,
}

/// One plant environment's state between steps.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct PlantEnvState {
    pub start: EpisodeStart,
    pub t: usize,
    pub steps: usize,
    pub terminated: bool,
    pub harness: f64,
    pub cost_scale: f64,
    pub sim: SimState,
    pub time: f64,
    pub controller: crate::control::ControllerState,
    pub noise_rng: crate::rng_state::RngState,
}

pub struct PlantEnv {
    pub model: Arc<PlantModel>,
    pub sim: Sim,
    pub reference: Arc<PlantReference>,
    /// Current reference frame (the one the robot was last commanded towards).
    pub t: usize,
    pub steps: usize,
    overrides: GateOverrides,
    harness_strength: f64,
    rng: ChaCha8Rng,
    /// The control tick; between steps it holds the nominal commands of frame t + 1.
    pub controller: Controller,
    /// The robot's state after the last step (what the controller observes).
    pub state: RobotState,
    pub robot_geometry: RobotGeometry,
    pub terms: RewardTerms,
    metrics: MetricAccumulator,
    active: Vec<bool>,
    pub terminated: bool,
    /// What ended the episode (None while it runs, and after a checkpoint restore of an
    /// ended one: checkpoints do not keep it).
    pub termination: Option<TerminationCause>,
    /// Curriculum factor on every cost weight λ (1 = the configured weights).
    pub cost_scale: f64,
    /// Seeded observation noise draws of this tick (regenerated each step).
    pub(crate) noise_rng: ChaCha8Rng,
    /// The actor observation carries the configured corruption (off: clean, as live).
    pub corrupt_observations: bool,
    /// The merged joint targets of the step being taken (reused, sized once).
    targets: Vec<f64>,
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
            controller: model.controller(),
            state: RobotState::new(&model.robot),
            terms: RewardTerms::default(),
            metrics: MetricAccumulator::default(),
            active,
            terminated: false,
            termination: None,
            cost_scale: 1.0,
            noise_rng: ChaCha8Rng::seed_from_u64(1),
            corrupt_observations: true,
            targets: Vec::with_capacity(model.residual_dim()),
            model,
        };
        env.reset(env.reference.clone(), 0, 0, false);
        env
    }

    /// Fixed gates for this environment (the constant-gate conditions).
    pub fn set_overrides(&mut self, overrides: GateOverrides) {
        self.overrides = overrides;
        self.controller.gate_override = overrides.action;
    }

    pub fn overrides(&self) -> GateOverrides {
        self.overrides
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
        self.termination = None;
        self.sim.clear_dynamics();
        self.sim.set_time(0.0);
        let mut q = r.q_ref[t].clone();
        if default_pose {
            for j in &self.model.robot.body_joints {
                q[j.qpos_adr] = j.default_pos;
            }
        }
        let mut off = 0;
        for hk in &self.model.hand_kinematics {
            let n = hk.ndof();
            hk.write_qpos(&r.q_hand[t][off..off + n], &mut q);
            off += n;
        }
        self.sim.qpos_mut().copy_from_slice(&q);
        // The episode's first command is rate-limited from the pose it starts in.
        hold_placed_pose(&mut self.sim, &self.model.robot);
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
        self.state.copy_from_sim(&self.sim);
        self.controller.gate_override = self.overrides.action;
        self.controller.reset(&self.state, &ClipWindow::new(&r, t));
        self.controller.prepare(&self.state, &ClipWindow::new(&r, t + 1));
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

    pub fn reward_gates(&self, t: usize) -> RewardGates {
        self.overrides.reward.unwrap_or(self.reference.reward_gates[t])
    }

    /// Frames left before the reference ends.
    pub fn remaining(&self) -> usize {
        self.reference.frames() - 1 - self.t
    }

    /// The window whose frame 0 the next step commands.
    pub fn next_window(&self) -> ClipWindow<'_> {
        ClipWindow::new(&self.reference, self.t + 1)
    }

    /// One 50 Hz control step. `residual`: the raw heads (body then hand), or None for
    /// zero heads (Residual Off still goes through the merge).
    pub fn step(&mut self, residual: Option<&[f32]>) -> StepOutcome {
        let model = self.model.clone();
        let robot = &model.robot;
        if let Some(u) = residual {
            self.metrics.add_saturation(saturated_channels(u, &self.active), self.active.iter().filter(|a| **a).count());
        }
        let nb = robot.body_joints.len();
        let mut targets = std::mem::take(&mut self.targets);
        targets.clear();
        targets.extend_from_slice(self.controller.merge(residual, 1.0));
        let advanced = self.advance(&targets[..nb], &targets[nb..]);
        self.targets = targets;
        if !advanced {
            return StepOutcome { reward: 0.0, terminated: true, truncated: false };
        }
        let t = self.t;
        let reference = self.reference.clone();
        let g = &reference.geometry[t];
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
            u: self.controller.residual_heads(),
            active: &self.active,
            leg_channels: &model.leg_channels,
            applied: self.controller.applied(),
            prev_applied: self.controller.prev_applied(),
            cost_scale: self.cost_scale,
        };
        let (reward, terms) = crate::reward::reward(&ctx);
        self.terms = terms;

        let cause = model.cfg.termination.cause(&self.robot_geometry, g, model.height);
        let failed = cause.is_some();
        if let Some(c) = cause {
            self.terminate(c);
        }
        let truncated = !failed && (self.remaining() == 0 || self.steps >= model.cfg.max_episode_steps);
        self.controller.prepare(&self.state, &ClipWindow::new(&reference, t + 1));
        StepOutcome { reward, terminated: failed, truncated }
    }

    /// Commands reference frame t + 1 with these joint position targets (rad, profile
    /// order) and simulates one control period: harness, physics, then the robot's
    /// geometry, state and tracking metrics. False when the physics diverged (the episode
    /// is then terminated). The residual step and the tracker task both step through here.
    pub fn advance(&mut self, body_targets: &[f64], hand_targets: &[f64]) -> bool {
        let model = self.model.clone();
        let robot = &model.robot;
        self.t += 1;
        self.steps += 1;
        let t = self.t;
        let reference = self.reference.clone();
        let harness = self.harness();
        let window = ClipWindow::new(&reference, t);
        let anchor = Anchor::of_frame(&crate::control::ReferenceWindow::frame(&window, 0), robot.root_dof_adr);
        actuate(
            &mut self.sim,
            robot,
            &harness,
            &model.couplings,
            &anchor,
            body_targets,
            hand_targets,
            model.cfg.command_rate_limit.then_some(&model.rate_limit),
            model.cfg.substeps,
        );
        if self.sim.diverged() {
            self.terminate(TerminationCause::Diverged);
            return false;
        }
        self.robot_geometry = RobotGeometry::read(&self.sim, &model.sites, robot.root_qpos_adr);
        self.metrics.add(&self.robot_geometry, &reference.geometry[t], &reference.human_thumb_dist[t], model.height);
        self.state.copy_from_sim(&self.sim);
        true
    }

    /// Marks the episode as failed, for this cause (the first one counts).
    pub fn terminate(&mut self, cause: TerminationCause) {
        self.terminated = true;
        self.termination.get_or_insert(cause);
    }

    pub(crate) fn harness(&self) -> Harness {
        let mut h = Harness::new(&self.model.cfg.harness, self.model.mass, self.model.height);
        h.strength = self.harness_strength;
        h
    }

    fn set_harness_damping(&mut self) {
        let h = self.harness();
        h.set_damping(&mut self.sim, self.model.robot.root_dof_adr);
    }

    /// The episode's state between steps, for checkpoints. `start` says how the
    /// episode began (its reset arguments), so the restore redraws the same model.
    pub fn save(&self, start: EpisodeStart) -> PlantEnvState {
        PlantEnvState {
            start,
            t: self.t,
            steps: self.steps,
            terminated: self.terminated,
            harness: self.harness_strength,
            cost_scale: self.cost_scale,
            sim: self.sim.snapshot(),
            time: self.sim.time(),
            controller: self.controller.save(),
            noise_rng: crate::rng_state::RngState::of(&self.noise_rng),
        }
    }

    /// Continues the episode saved by [`PlantEnv::save`] on `reference` (the clip it ran on).
    pub fn restore(&mut self, st: &PlantEnvState, reference: Arc<PlantReference>) -> Result<(), StateError> {
        let e = st.start;
        self.cost_scale = st.cost_scale;
        self.set_harness_strength(st.harness);
        self.reset_with(reference, e.frame, e.seed, e.randomization_scale, e.default_pose);
        let s = &st.sim;
        if s.qpos.len() != self.sim.nq()
            || s.qvel.len() != self.sim.nv()
            || s.ctrl.len() != self.sim.nu()
            || s.warmstart.len() != self.sim.nv()
        {
            return Err(StateError::Mismatch("environment state does not match this robot".into()));
        }
        self.sim.restore(s);
        self.sim.set_time(st.time);
        // The state is always left after step1 (actuation's split step); redo it.
        self.sim.step1();
        self.t = st.t;
        self.steps = st.steps;
        self.terminated = st.terminated;
        self.state.copy_from_sim(&self.sim);
        self.robot_geometry = RobotGeometry::read(&self.sim, &self.model.sites, self.model.robot.root_qpos_adr);
        self.controller.restore(&st.controller)?;
        self.noise_rng = st.noise_rng.to_rng()?;
        Ok(())
    }

    pub fn episode_metrics(&self) -> EpisodeMetrics {
        self.metrics.finish(!self.terminated && self.remaining() == 0, self.terminated, self.termination)
    }
}
