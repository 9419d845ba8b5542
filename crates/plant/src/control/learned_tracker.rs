//! A learned whole-body tracker loaded from an ONNX file, run per tick by the
//! project's allocation-free inference (`bodyhand_learn::inference::DeployedActor`).
//!
//! The file declares itself in its `metadata_props`, in the style BeyondMimic's
//! exporter uses (comma-separated values): `joint_names` (the policy's joint order),
//! `default_joint_pos`, `action_scale`, optionally `joint_stiffness` / `joint_damping`
//! (checked against the robot's actuators), `observation_names` (the terms of its input,
//! in order), `anchor_body_name`, and bodyhand's `action_offset` (`default`: q* = q0 +
//! s ⊙ a, BeyondMimic's; `reference`: q* = q_ref + s ⊙ a, residual on the reference) and
//! `future_offsets` (frames of the `future_command` term). Joints are mapped to the
//! robot's by name; a file for another robot is refused naming the first joint the
//! robot lacks. Robot body joints the policy does not drive follow the reference.
//!
//! Observation terms (n = policy joints; "anchor frame" = the robot's root body):
//! `command` 2n (reference joint positions, then velocities), `motion_anchor_pos_b` 3
//! (reference root in the robot's root frame), `motion_anchor_ori_b` 6 (reference root
//! orientation in the robot's root frame, first two columns of the rotation, flattened
//! row-major as BeyondMimic does), `base_lin_vel` 3 and `base_ang_vel` 3 (root frame),
//! `projected_gravity` 3, `joint_pos` n (relative to `default_joint_pos`), `joint_vel`
//! n, `actions` n (the previous action in the policy's units), `future_command`
//! k·(n + 9) (per future offset: joint positions relative to the default, anchor
//! position and orientation as above).

use crate::control::state::RobotState;
use crate::control::tracker::{BodyTracker, TrackerInfo};
use crate::control::window::{ReferenceFrame, ReferenceWindow, HORIZON};
use crate::geometry::{v, Mat3};
use bodyhand_learn::inference::{ActorScratch, DeployedActor};
use bodyhand_robot::mujoco_rs::wrappers::mj_model::MjtObjBase;
use bodyhand_robot::Robot;
use nalgebra::Vector3;
use std::path::Path;
use std::sync::Arc;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Term {
    Command,
    AnchorPos,
    AnchorOri,
    BaseLinVel,
    BaseAngVel,
    ProjectedGravity,
    JointPos,
    JointVel,
    Actions,
    FutureCommand,
}

impl Term {
    fn parse(name: &str) -> Option<Term> {
        Some(match name {
            "command" => Term::Command,
            "motion_anchor_pos_b" => Term::AnchorPos,
            "motion_anchor_ori_b" => Term::AnchorOri,
            "base_lin_vel" => Term::BaseLinVel,
            "base_ang_vel" => Term::BaseAngVel,
            "projected_gravity" => Term::ProjectedGravity,
            "joint_pos" => Term::JointPos,
            "joint_vel" => Term::JointVel,
            "actions" => Term::Actions,
            "future_command" => Term::FutureCommand,
            _ => return None,
        })
    }

    fn len(self, n: usize, future: usize) -> usize {
        match self {
            Term::Command => 2 * n,
            Term::AnchorPos | Term::BaseLinVel | Term::BaseAngVel | Term::ProjectedGravity => 3,
            Term::AnchorOri => 6,
            Term::JointPos | Term::JointVel | Term::Actions => n,
            Term::FutureCommand => future * (n + 9),
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct PolicyJoint {
    /// Index into the robot's body joints.
    body: usize,
    qpos_adr: usize,
    dof_adr: usize,
    default: f64,
    scale: f64,
}

pub struct LearnedTracker {
    info: TrackerInfo,
    actor: Arc<DeployedActor>,
    scratch: ActorScratch,
    obs: Vec<f32>,
    act: Vec<f32>,
    terms: Vec<Term>,
    future: Vec<usize>,
    joints: Vec<PolicyJoint>,
    /// The robot's body joints (profile order): default, scale, qpos address.
    body: Vec<(f64, f64, usize)>,
    offset_reference: bool,
    /// The previous tick's action offsets (q_ref or q0 per policy joint).
    last_offset: Vec<f64>,
    last_raw: Vec<f32>,
}

fn list<'a>(meta: &'a [(String, String)], key: &str, file: &Path) -> Result<Vec<&'a str>, String> {
    meta.iter().find(|(k, _)| k == key).map(|(_, v)| v.split(',').map(str::trim).filter(|s| !s.is_empty()).collect()).ok_or_else(|| format!("{}: the tracker's metadata has no '{key}'", file.display()))
}

fn floats(meta: &[(String, String)], key: &str, n: usize, file: &Path) -> Result<Vec<f64>, String> {
    let v = list(meta, key, file)?;
    let parsed: Result<Vec<f64>, _> = v.iter().map(|s| s.parse::<f64>()).collect();
    let parsed = parsed.map_err(|_| format!("{}: metadata '{key}' is not a list of numbers", file.display()))?;
    match parsed.len() {
        1 => Ok(vec![parsed[0]; n]),
        k if k == n => Ok(parsed),
        k => Err(format!("{}: metadata '{key}' has {k} values for {n} joints", file.display())),
    }
}

impl LearnedTracker {
    pub fn load(path: &Path, robot: &Robot) -> Result<LearnedTracker, String> {
        let actor = DeployedActor::load(path).map_err(|e| format!("{e:#}"))?;
        let meta = actor.metadata_props().to_vec();
        Self::new(actor, &meta, path, robot)
    }

    /// The tracker of `actor`, declared by its ONNX `metadata_props` (`meta`); `path`
    /// names it in errors and reports.
    pub fn new(actor: DeployedActor, meta: &[(String, String)], path: &Path, robot: &Robot) -> Result<LearnedTracker, String> {
        let meta = meta.to_vec();
        let names = list(&meta, "joint_names", path)?;
        let n = names.len();
        let mut joints = Vec::with_capacity(n);
        let defaults = floats(&meta, "default_joint_pos", n, path)?;
        let scales = floats(&meta, "action_scale", n, path)?;
        let stiffness = meta.iter().any(|(k, _)| k == "joint_stiffness").then(|| floats(&meta, "joint_stiffness", n, path)).transpose()?;
        for (i, name) in names.iter().enumerate() {
            let b = robot.body_joints.iter().position(|j| j.name == *name).ok_or_else(|| format!("{}: the tracker drives joint '{name}', which {} does not have among its body joints", path.display(), robot.name))?;
            let j = &robot.body_joints[b];
            if let Some(kp) = &stiffness {
                if (kp[i] - j.kp).abs() > 0.02 * j.kp.abs().max(1e-9) {
                    return Err(format!("{}: the tracker was trained with Kp {} on '{name}', the robot's actuator has {}", path.display(), kp[i], j.kp));
                }
            }
            if !(scales[i].is_finite() && scales[i] > 0.0) {
                return Err(format!("{}: action_scale of '{name}' must be positive, got {}", path.display(), scales[i]));
            }
            joints.push(PolicyJoint { body: b, qpos_adr: j.qpos_adr, dof_adr: j.dof_adr, default: defaults[i], scale: scales[i] });
        }
        let anchor = meta.iter().find(|(k, _)| k == "anchor_body_name").map(|(_, v)| v.trim().to_string());
        if let Some(a) = &anchor {
            if robot.model.name_to_id(MjtObjBase::mjOBJ_BODY, a) != Some(robot.root_body) {
                return Err(format!("{}: anchor body '{a}' is not the robot's root body; only root-anchored trackers are supported", path.display()));
            }
        }
        let offset_reference = match meta.iter().find(|(k, _)| k == "action_offset").map(|(_, v)| v.trim()) {
            None | Some("default") => false,
            Some("reference") => true,
            Some(o) => return Err(format!("{}: action_offset '{o}' is neither 'default' nor 'reference'", path.display())),
        };
        let future: Vec<usize> = match meta.iter().find(|(k, _)| k == "future_offsets") {
            None => Vec::new(),
            Some((_, v)) => v
                .split(',')
                .map(|s| s.trim().parse::<usize>().ok().filter(|k| (1..HORIZON).contains(k)))
                .collect::<Option<Vec<_>>>()
                .ok_or_else(|| format!("{}: future_offsets '{v}' must be frame offsets 1..{}", path.display(), HORIZON - 1))?,
        };
        let terms = list(&meta, "observation_names", path)?
            .iter()
            .map(|t| Term::parse(t).ok_or_else(|| format!("{}: unknown observation term '{t}'", path.display())))
            .collect::<Result<Vec<_>, _>>()?;
        let total: usize = terms.iter().map(|t| t.len(n, future.len())).sum();
        if total != actor.obs_dim {
            return Err(format!("{}: the observation terms add up to {total} values, the network takes {}", path.display(), actor.obs_dim));
        }
        if actor.action_dim != n {
            return Err(format!("{}: the network has {} outputs for {n} joints", path.display(), actor.action_dim));
        }
        let body = robot.body_joints.iter().map(|j| (j.default_pos, j.action_scale, j.qpos_adr)).collect();
        let scratch = actor.scratch();
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "learned".into());
        Ok(LearnedTracker {
            info: TrackerInfo { name, source: Some(path.to_path_buf()) },
            obs: vec![0.0; actor.obs_dim],
            act: vec![0.0; n],
            actor: Arc::new(actor),
            scratch,
            terms,
            future,
            joints,
            body,
            offset_reference,
            last_offset: defaults,
            last_raw: vec![0.0; n],
        })
    }

    fn offset(&self, j: &PolicyJoint, f: &ReferenceFrame) -> f64 {
        if self.offset_reference {
            f.q_ref[j.qpos_adr]
        } else {
            j.default
        }
    }

    fn write_obs(&mut self, state: &RobotState, window: &dyn ReferenceWindow) {
        let f0 = window.frame(0);
        let rot = state.root_rot();
        let root = if state.base_position_known { v(state.root_pos()) } else { v(f0.root_pos()) };
        let mut i = 0;
        let obs = &mut self.obs;
        let mut push = |x: f64| {
            obs[i] = x as f32;
            i += 1;
        };
        let anchor = |f: &ReferenceFrame, push: &mut dyn FnMut(f64), ori: bool| {
            if ori {
                let r: Mat3 = rot.transpose() * f.root_rot();
                for row in 0..3 {
                    for col in 0..2 {
                        push(r[(row, col)]);
                    }
                }
            } else {
                let p = rot.transpose() * (v(f.root_pos()) - root);
                push(p.x);
                push(p.y);
                push(p.z);
            }
        };
        for t in &self.terms {
            match t {
                Term::Command => {
                    for j in &self.joints {
                        push(f0.q_ref[j.qpos_adr]);
                    }
                    for j in &self.joints {
                        push(f0.qvel_ref[j.dof_adr]);
                    }
                }
                Term::AnchorPos => anchor(&f0, &mut push, false),
                Term::AnchorOri => anchor(&f0, &mut push, true),
                Term::BaseLinVel => {
                    let b = rot.transpose() * state.base_lin_vel_world();
                    (0..3).for_each(|k| push(b[k]));
                }
                Term::BaseAngVel => {
                    let w = state.base_ang_vel();
                    (0..3).for_each(|k| push(w[k]));
                }
                Term::ProjectedGravity => {
                    let g = rot.transpose() * Vector3::new(0.0, 0.0, -1.0);
                    (0..3).for_each(|k| push(g[k]));
                }
                Term::JointPos => self.joints.iter().for_each(|j| push(state.qpos[j.qpos_adr] - j.default)),
                Term::JointVel => self.joints.iter().for_each(|j| push(state.qvel[j.dof_adr])),
                Term::Actions => self.last_raw.iter().for_each(|a| push(*a as f64)),
                Term::FutureCommand => {
                    for &k in &self.future {
                        let f = window.frame(k);
                        self.joints.iter().for_each(|j| push(f.q_ref[j.qpos_adr] - j.default));
                        anchor(&f, &mut push, false);
                        anchor(&f, &mut push, true);
                    }
                }
            }
        }
        debug_assert_eq!(i, self.obs.len());
    }
}

impl BodyTracker for LearnedTracker {
    fn info(&self) -> &TrackerInfo {
        &self.info
    }

    fn reset(&mut self, _state: &RobotState) {
        self.last_raw.fill(0.0);
        for (o, j) in self.last_offset.iter_mut().zip(&self.joints) {
            *o = j.default;
        }
    }

    fn act(&mut self, state: &RobotState, window: &dyn ReferenceWindow, prev_action: &[f64], out: &mut [f64]) {
        // The previous action in the policy's units: what was actually applied (the
        // residual included), relative to last tick's offsets.
        for (k, j) in self.joints.iter().enumerate() {
            let (d, s, _) = self.body[j.body];
            let q = d + prev_action[j.body] * s;
            self.last_raw[k] = ((q - self.last_offset[k]) / j.scale) as f32;
        }
        self.write_obs(state, window);
        self.actor.forward(&self.obs, &mut self.scratch, &mut self.act);
        let f0 = window.frame(0);
        // Joints the policy does not drive follow the reference.
        for (a, &(d, s, adr)) in out.iter_mut().zip(&self.body) {
            *a = (f0.q_ref[adr] - d) / s;
        }
        for (k, j) in self.joints.iter().enumerate() {
            let offset = self.offset(j, &f0);
            self.last_offset[k] = offset;
            let q = offset + j.scale * self.act[k] as f64;
            let (d, s, _) = self.body[j.body];
            out[j.body] = (q - d) / s;
        }
    }

    /// A copy with its own inference buffers (one per parallel environment).
    fn boxed_clone(&self) -> Box<dyn BodyTracker> {
        Box::new(LearnedTracker {
            info: self.info.clone(),
            actor: self.actor.clone(),
            scratch: self.actor.scratch(),
            obs: self.obs.clone(),
            act: self.act.clone(),
            terms: self.terms.clone(),
            future: self.future.clone(),
            joints: self.joints.clone(),
            body: self.body.clone(),
            offset_reference: self.offset_reference,
            last_offset: self.last_offset.clone(),
            last_raw: self.last_raw.clone(),
        })
    }
}
