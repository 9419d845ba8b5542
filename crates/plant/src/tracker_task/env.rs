//! One tracker-training environment: the plant stepped by a learned body tracker's
//! action (joint targets around the reference, q* = q_ref + s ⊙ a), the hands at their
//! generator command, the support harness at this episode's strength, pushes, and the
//! tracking reward and terminations.
//!
//! In: a reference, a start frame, a seed, a harness strength; per step the policy's
//! action. Out: the actor observation (written by [`TrackerObservation`], the same code
//! the deployed tracker runs), the critic observation, reward terms, termination.

use crate::config::TerminationCause;
use crate::control::{ClipWindow, ReferenceWindow, TrackerObservation};
use crate::env::{EpisodeStart, PlantEnv, PlantEnvState, PlantModel};
use crate::geometry::{heading_inverse, v};
use crate::reference::PlantReference;
use crate::tracker_task::reward::{tracking_reward, TrackingContext, TrackingRewardConfig, TrackingTerms};
use crate::tracker_task::TrackerTaskConfig;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

pub use crate::pushes::Pushes;

/// Reference-state initialization noise (uniform, ±).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartPerturbation {
    pub joint_pos_rad: f64,
    pub root_xy_m: f64,
    pub root_yaw_rad: f64,
    pub root_tilt_rad: f64,
    pub root_lin_vel_m_s: f64,
    pub root_ang_vel_rad_s: f64,
}

impl Default for StartPerturbation {
    fn default() -> Self {
        StartPerturbation {
            joint_pos_rad: 0.1,
            root_xy_m: 0.05,
            root_yaw_rad: 0.2,
            root_tilt_rad: 0.05,
            root_lin_vel_m_s: 0.2,
            root_ang_vel_rad_s: 0.2,
        }
    }
}

/// Extra terminations of the training episodes, on top of the plant's (root and distal
/// height errors at the evaluation thresholds).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerTerminations {
    /// Angle between the robot's and the reference's up axes (rad).
    pub anchor_tilt_rad: f64,
    /// The root-error limit over height in training instead of the plant's (0.15): set
    /// below it, training episodes end with a margin before an evaluation's would, so the
    /// policy learns to keep inside the evaluation's limit rather than at it.
    pub root_error_per_height: Option<f64>,
}

impl Default for TrackerTerminations {
    fn default() -> Self {
        TrackerTerminations { anchor_tilt_rad: 0.8, root_error_per_height: None }
    }
}

impl TrackerTerminations {
    pub fn validate(&self) -> Result<(), bodyhand_fileio::InvalidSetting> {
        if !(self.anchor_tilt_rad > 0.0) {
            return Err(bodyhand_fileio::InvalidSetting::new("terminations.anchor_tilt_rad", self.anchor_tilt_rad, "must be positive"));
        }
        match self.root_error_per_height {
            Some(r) if !(r > 0.0 && r <= 1.0) => {
                Err(bodyhand_fileio::InvalidSetting::new("terminations.root_error_per_height", r, "must be in (0, 1]"))
            }
            _ => Ok(()),
        }
    }

    /// The plant's termination tests with this task's root-error limit.
    pub fn plant_tests(&self, plant: &crate::config::TerminationConfig) -> crate::config::TerminationConfig {
        let mut t = *plant;
        if let Some(r) = self.root_error_per_height {
            t.root_error_per_height = r;
        }
        t
    }
}

pub struct TrackerEnv {
    pub plant: PlantEnv,
    pub interface: TrackerObservation,
    reward_cfg: TrackingRewardConfig,
    pushes: Pushes,
    perturbation: StartPerturbation,
    terminations: TrackerTerminations,
    /// The policy's last action and the one before (policy units).
    pub action: Vec<f32>,
    pub prev_action: Vec<f32>,
    body_targets: Vec<f64>,
    pub terms: TrackingTerms,
    rng: ChaCha8Rng,
    /// Control steps until the next push.
    next_push: usize,
    /// Which clip the episode runs on and how it started (frame for the start sampler,
    /// seed and randomization for checkpoints).
    pub clip: usize,
    pub episode: EpisodeStart,
}

/// An environment's state between steps: the plant's episode (physics, how it started)
/// and the policy-side history, what resuming a run needs to continue it exactly.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrackerEnvState {
    pub clip: usize,
    pub plant: PlantEnvState,
    pub action: Vec<f32>,
    pub prev_action: Vec<f32>,
    pub next_push: usize,
    pub rng: crate::rng_state::RngState,
}

impl TrackerEnv {
    pub fn new(model: Arc<PlantModel>, reference: Arc<PlantReference>, cfg: &TrackerTaskConfig) -> TrackerEnv {
        let interface = cfg.interface(&model.robot);
        let n = interface.joints.len();
        TrackerEnv {
            plant: PlantEnv::new(model.clone(), reference),
            interface,
            reward_cfg: cfg.reward,
            pushes: cfg.pushes,
            perturbation: cfg.start_perturbation,
            terminations: cfg.terminations,
            action: vec![0.0; n],
            prev_action: vec![0.0; n],
            body_targets: vec![0.0; model.body_dof()],
            terms: TrackingTerms::default(),
            rng: ChaCha8Rng::seed_from_u64(0),
            next_push: usize::MAX,
            clip: 0,
            episode: EpisodeStart { frame: 0, seed: 0, randomization_scale: 0.0, default_pose: false },
        }
    }

    pub fn obs_dim(&self) -> usize {
        self.interface.dim()
    }

    /// The critic's extra inputs after the actor observation.
    pub const CRITIC_EXTRA: usize = 1 + 3 + 3 + 1 + 1 + 15 + 15;

    /// Starts an episode at `frame` of clip `clip` (`reference`), perturbed, with the
    /// harness at `harness` and model parameters drawn from `seed`.
    pub fn reset(&mut self, clip: usize, reference: Arc<PlantReference>, frame: usize, seed: u64, randomization_scale: f64, harness: f64) {
        self.clip = clip;
        self.episode = EpisodeStart { frame, seed, randomization_scale, default_pose: false };
        self.plant.set_harness_strength(harness);
        self.plant.reset_with(reference, frame, seed, randomization_scale, false);
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5851_F42D_4C95_7F2D);
        self.perturb_start();
        self.action.fill(0.0);
        self.prev_action.fill(0.0);
        self.terms = TrackingTerms::default();
        self.schedule_push();
    }

    fn perturb_start(&mut self) {
        let p = self.perturbation;
        let model = self.plant.model.clone();
        let robot = &model.robot;
        let rng = &mut self.rng;
        let mut u = |r: f64| if r > 0.0 { rng.gen_range(-r..=r) } else { 0.0 };
        let (a, d) = (robot.root_qpos_adr, robot.root_dof_adr);
        let mut q = self.plant.sim.qpos().to_vec();
        for j in &robot.body_joints {
            q[j.qpos_adr] = (q[j.qpos_adr] + u(p.joint_pos_rad)).clamp(j.range[0], j.range[1]);
        }
        q[a] += u(p.root_xy_m);
        q[a + 1] += u(p.root_xy_m);
        let dq = nalgebra::UnitQuaternion::from_euler_angles(u(p.root_tilt_rad), u(p.root_tilt_rad), u(p.root_yaw_rad));
        let q0 = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[a + 3], q[a + 4], q[a + 5], q[a + 6]));
        let r = dq * q0;
        q[a + 3..a + 7].copy_from_slice(&[r.w, r.i, r.j, r.k]);
        self.plant.sim.qpos_mut().copy_from_slice(&q);
        let qv = self.plant.sim.qvel_mut();
        for k in 0..3 {
            qv[d + k] += u(p.root_lin_vel_m_s);
            qv[d + 3 + k] += u(p.root_ang_vel_rad_s);
        }
        self.plant.sim.forward();
        self.plant.state.copy_from_sim(&self.plant.sim);
        self.plant.robot_geometry = crate::geometry::RobotGeometry::read(&self.plant.sim, &model.sites, robot.root_qpos_adr);
    }

    fn schedule_push(&mut self) {
        self.next_push = self.pushes.steps_to_next(&mut self.rng);
    }

    fn push(&mut self) {
        let d = self.plant.model.robot.root_dof_adr;
        self.pushes.kick(self.plant.sim.qvel_mut(), d, &mut self.rng);
    }

    /// Writes the actor observation for the frame the next step commands.
    pub fn write_actor_obs(&self, out: &mut [f32]) {
        let window = self.plant.next_window();
        self.interface.write(&self.plant.state, &window, &self.action, out);
    }

    /// Actor observation, then the root's height and world velocity, the harness
    /// strength, the reference root height, and the key sites (head, wrists, ankles)
    /// of robot and reference relative to the root in the heading frame.
    pub fn write_critic_obs(&self, out: &mut [f32]) {
        let n = self.interface.dim();
        self.write_actor_obs(&mut out[..n]);
        let p = &self.plant;
        let g = &p.robot_geometry;
        let r = &p.reference.geometry[p.t.min(p.reference.frames() - 1)];
        let d = p.model.robot.root_dof_adr;
        let qv = p.sim.qvel();
        let mut i = n;
        let mut push = |x: f64| {
            out[i] = x as f32;
            i += 1;
        };
        push(g.root_pos[2]);
        let h = heading_inverse(&g.root_rot);
        let lin = h * nalgebra::Vector3::new(qv[d], qv[d + 1], qv[d + 2]);
        (0..3).for_each(|k| push(lin[k]));
        (0..3).for_each(|k| push(qv[d + 3 + k]));
        push(p.harness_strength());
        push(r.root_pos[2]);
        for s in &g.distal {
            let x = h * (v(*s) - v(g.root_pos));
            (0..3).for_each(|k| push(x[k]));
        }
        let hr = heading_inverse(&r.root_rot);
        for s in &r.ref_distal {
            let x = hr * (v(*s) - v(r.root_pos));
            (0..3).for_each(|k| push(x[k]));
        }
        debug_assert_eq!(i, out.len());
    }

    /// One control step under the policy's action; (reward, terminated, truncated).
    pub fn step(&mut self, action: &[f32]) -> (f64, bool, bool) {
        self.prev_action.copy_from_slice(&self.action);
        for (a, x) in self.action.iter_mut().zip(action) {
            // Keeps a diverging policy's targets finite; the joint ranges clamp the rest.
            *a = x.clamp(-100.0, 100.0);
        }
        let model = self.plant.model.clone();
        let robot = &model.robot;
        let reference = self.plant.reference.clone();
        let next = self.plant.t + 1;
        {
            let window = ClipWindow::new(&reference, next);
            let f0 = window.frame(0);
            for (k, j) in self.interface.joints.iter().enumerate() {
                self.body_targets[j.body] = self.interface.target(j, &f0, self.action[k] as f64);
            }
        }
        if self.plant.steps >= self.next_push {
            self.push();
            self.schedule_push_after(self.plant.steps);
        }
        if !self.plant.advance(&self.body_targets, &reference.q_hand[next]) {
            return (0.0, true, false);
        }
        let t = self.plant.t;
        let root = robot.root_body;
        let force = {
            let x = self.plant.sim.xfrc_applied_mut(root);
            (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
        };
        let g = &reference.geometry[t];
        let ctx = TrackingContext {
            robot: &self.plant.robot_geometry,
            reference: g,
            qpos: self.plant.sim.qpos(),
            qvel: self.plant.sim.qvel(),
            q_ref: &reference.q_ref[t],
            qvel_ref: &reference.qvel_ref[t],
            joints: &robot.body_joints,
            root_dof_adr: robot.root_dof_adr,
            action: &self.action,
            prev_action: &self.prev_action,
            harness_load: force / (model.mass * 9.81),
        };
        self.terms = tracking_reward(&self.reward_cfg, &ctx);
        let up = |m: &crate::geometry::Mat3| m.column(2).into_owned();
        let tilt = up(&self.plant.robot_geometry.root_rot).angle(&up(&g.root_rot));
        let cause = self.terminations.plant_tests(&model.cfg.termination).cause(&self.plant.robot_geometry, g, model.height);
        let cause = cause.or((tilt > self.terminations.anchor_tilt_rad).then_some(TerminationCause::AnchorTilt));
        let failed = cause.is_some();
        if let Some(c) = cause {
            self.plant.terminate(c);
        }
        let truncated = !failed && (self.plant.remaining() == 0 || self.plant.steps >= model.cfg.max_episode_steps);
        (self.terms.total(), failed, truncated)
    }

    fn schedule_push_after(&mut self, steps: usize) {
        self.schedule_push();
        self.next_push = self.next_push.saturating_add(steps);
    }

    pub fn save(&self) -> TrackerEnvState {
        TrackerEnvState {
            clip: self.clip,
            plant: self.plant.save(self.episode),
            action: self.action.clone(),
            prev_action: self.prev_action.clone(),
            next_push: self.next_push,
            rng: crate::rng_state::RngState::of(&self.rng),
        }
    }

    /// Restores a state saved by [`TrackerEnv::save`] on the clip `reference`.
    pub fn restore(&mut self, st: &TrackerEnvState, reference: Arc<PlantReference>) -> Result<(), bodyhand_policy::env::StateError> {
        if st.action.len() != self.action.len() || st.prev_action.len() != self.action.len() {
            return Err(bodyhand_policy::env::StateError::Mismatch("environment state does not match this robot".into()));
        }
        self.plant.restore(&st.plant, reference)?;
        self.clip = st.clip;
        self.episode = st.plant.start;
        self.action.copy_from_slice(&st.action);
        self.prev_action.copy_from_slice(&st.prev_action);
        self.next_push = st.next_push;
        self.rng = st.rng.to_rng()?;
        Ok(())
    }
}
