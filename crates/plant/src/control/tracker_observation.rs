//! What a learned body tracker sees and how its action becomes joint targets, declared
//! in BeyondMimic's metadata style. One type for both ends: the tracker training task
//! writes its actor observation with it, and the deployed tracker ([`LearnedTracker`])
//! rebuilds the same one from the ONNX file's `metadata_props`, so a policy sees the
//! same numbers in training, evaluation and the live loop.
//!
//! Metadata keys (comma-separated values): `joint_names` (the policy's joint order),
//! `default_joint_pos`, `action_scale`, optionally `joint_stiffness` / `joint_damping`
//! (checked against the robot's actuators), `observation_names` (the terms of its input,
//! in order), `anchor_body_name`, and bodyhand's `action_offset` (`default`: q* = q0 +
//! s ⊙ a, BeyondMimic's; `reference`: q* = q_ref + s ⊙ a, around the reference) and
//! `future_offsets` (frames of the `future_command` term). Joints are mapped to the
//! robot's by name; a file for another robot is refused naming the first joint the
//! robot lacks.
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
//!
//! [`LearnedTracker`]: crate::control::LearnedTracker

use crate::control::state::RobotState;
use crate::control::window::{ReferenceFrame, ReferenceWindow, HORIZON};
use crate::geometry::{v, Mat3};
use bodyhand_robot::mj::MjtObjBase;
use bodyhand_robot::Robot;
use nalgebra::Vector3;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Term {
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
    pub const ALL: [Term; 10] = [
        Term::Command,
        Term::AnchorPos,
        Term::AnchorOri,
        Term::BaseLinVel,
        Term::BaseAngVel,
        Term::ProjectedGravity,
        Term::JointPos,
        Term::JointVel,
        Term::Actions,
        Term::FutureCommand,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Term::Command => "command",
            Term::AnchorPos => "motion_anchor_pos_b",
            Term::AnchorOri => "motion_anchor_ori_b",
            Term::BaseLinVel => "base_lin_vel",
            Term::BaseAngVel => "base_ang_vel",
            Term::ProjectedGravity => "projected_gravity",
            Term::JointPos => "joint_pos",
            Term::JointVel => "joint_vel",
            Term::Actions => "actions",
            Term::FutureCommand => "future_command",
        }
    }

    pub fn parse(name: &str) -> Option<Term> {
        Term::ALL.into_iter().find(|t| t.name() == name)
    }

    pub fn len(self, n: usize, future: usize) -> usize {
        match self {
            Term::Command => 2 * n,
            Term::AnchorPos | Term::BaseLinVel | Term::BaseAngVel | Term::ProjectedGravity => 3,
            Term::AnchorOri => 6,
            Term::JointPos | Term::JointVel | Term::Actions => n,
            Term::FutureCommand => future * (n + 9),
        }
    }
}

/// One joint the policy drives.
#[derive(Debug, Clone, Copy)]
pub struct PolicyJoint {
    /// Index into the robot's body joints.
    pub body: usize,
    pub qpos_adr: usize,
    pub dof_adr: usize,
    pub default: f64,
    pub scale: f64,
}

/// A learned tracker's interface: its joints, observation terms and action offset.
#[derive(Debug, Clone)]
pub struct TrackerObservation {
    pub terms: Vec<Term>,
    pub future: Vec<usize>,
    pub joints: Vec<PolicyJoint>,
    /// q* = q_ref + s ⊙ a (true) or q0 + s ⊙ a (false).
    pub offset_reference: bool,
}

/// A learned tracker's ONNX file whose declared interface this robot cannot run.
#[derive(Debug, thiserror::Error)]
#[error("{}: {problem}", file.display())]
pub struct TrackerInterfaceError {
    pub file: PathBuf,
    pub problem: InterfaceProblem,
}

/// What in a tracker's `metadata_props` (or network sizes) does not fit.
#[derive(Debug, thiserror::Error)]
pub enum InterfaceProblem {
    #[error("the tracker's metadata has no '{0}'")]
    MissingKey(String),
    #[error("metadata '{0}' is not a list of numbers")]
    NotNumbers(String),
    #[error("metadata '{key}' has {values} values for {joints} joints")]
    ListLength { key: String, values: usize, joints: usize },
    #[error("the tracker drives joint '{joint}', which {robot} does not have among its body joints")]
    UnknownJoint { joint: String, robot: String },
    #[error("the tracker was trained with Kp {trained} on '{joint}', the robot's actuator has {actual}")]
    Stiffness { joint: String, trained: f64, actual: f64 },
    #[error("action_scale of '{joint}' must be positive, got {value}")]
    ActionScale { joint: String, value: f64 },
    #[error("anchor body '{0}' is not the robot's root body; only root-anchored trackers are supported")]
    Anchor(String),
    #[error("action_offset '{0}' is neither 'default' nor 'reference'")]
    ActionOffset(String),
    #[error("future_offsets '{value}' must be frame offsets 1..{max}")]
    FutureOffsets { value: String, max: usize },
    #[error("unknown observation term '{0}'")]
    UnknownTerm(String),
    #[error("the observation terms add up to {terms} values, the network takes {network}")]
    ObservationSize { terms: usize, network: usize },
    #[error("the network has {outputs} outputs for {joints} joints")]
    ActionSize { outputs: usize, joints: usize },
}

impl InterfaceProblem {
    pub fn of(self, file: &Path) -> TrackerInterfaceError {
        TrackerInterfaceError { file: file.to_path_buf(), problem: self }
    }
}

fn list<'a>(meta: &'a [(String, String)], key: &str, file: &Path) -> Result<Vec<&'a str>, TrackerInterfaceError> {
    meta.iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.split(',').map(str::trim).filter(|s| !s.is_empty()).collect())
        .ok_or_else(|| InterfaceProblem::MissingKey(key.to_string()).of(file))
}

fn floats(meta: &[(String, String)], key: &str, n: usize, file: &Path) -> Result<Vec<f64>, TrackerInterfaceError> {
    let v = list(meta, key, file)?;
    let parsed: Result<Vec<f64>, _> = v.iter().map(|s| s.parse::<f64>()).collect();
    let parsed = parsed.map_err(|_| InterfaceProblem::NotNumbers(key.to_string()).of(file))?;
    match parsed.len() {
        1 => Ok(vec![parsed[0]; n]),
        k if k == n => Ok(parsed),
        k => Err(InterfaceProblem::ListLength { key: key.to_string(), values: k, joints: n }.of(file)),
    }
}

fn joined(values: impl Iterator<Item = String>) -> String {
    values.collect::<Vec<_>>().join(",")
}

impl TrackerObservation {
    /// The interface bodyhand's tracker task trains: every body joint of the profile, its
    /// default pose and action scale, actions around the reference.
    pub fn for_training(robot: &Robot, terms: Vec<Term>, future: Vec<usize>) -> TrackerObservation {
        let joints = robot
            .body_joints
            .iter()
            .enumerate()
            .map(|(b, j)| PolicyJoint { body: b, qpos_adr: j.qpos_adr, dof_adr: j.dof_adr, default: j.default_pos, scale: j.action_scale })
            .collect();
        TrackerObservation { terms, future, joints, offset_reference: true }
    }

    /// The interface an ONNX file declares in `meta`; `path` names it in errors.
    pub fn from_metadata(meta: &[(String, String)], path: &Path, robot: &Robot) -> Result<TrackerObservation, TrackerInterfaceError> {
        let names = list(meta, "joint_names", path)?;
        let n = names.len();
        let mut joints = Vec::with_capacity(n);
        let defaults = floats(meta, "default_joint_pos", n, path)?;
        let scales = floats(meta, "action_scale", n, path)?;
        let stiffness = meta.iter().any(|(k, _)| k == "joint_stiffness").then(|| floats(meta, "joint_stiffness", n, path)).transpose()?;
        for (i, name) in names.iter().enumerate() {
            let b = robot
                .body_joints
                .iter()
                .position(|j| j.name == *name)
                .ok_or_else(|| InterfaceProblem::UnknownJoint { joint: name.to_string(), robot: robot.name.clone() }.of(path))?;
            let j = &robot.body_joints[b];
            if let Some(kp) = &stiffness {
                if (kp[i] - j.kp).abs() > 0.02 * j.kp.abs().max(1e-9) {
                    return Err(InterfaceProblem::Stiffness { joint: name.to_string(), trained: kp[i], actual: j.kp }.of(path));
                }
            }
            if !(scales[i].is_finite() && scales[i] > 0.0) {
                return Err(InterfaceProblem::ActionScale { joint: name.to_string(), value: scales[i] }.of(path));
            }
            joints.push(PolicyJoint { body: b, qpos_adr: j.qpos_adr, dof_adr: j.dof_adr, default: defaults[i], scale: scales[i] });
        }
        let anchor = meta.iter().find(|(k, _)| k == "anchor_body_name").map(|(_, v)| v.trim().to_string());
        if let Some(a) = &anchor {
            if robot.model.name_to_id(MjtObjBase::mjOBJ_BODY, a) != Some(robot.root_body) {
                return Err(InterfaceProblem::Anchor(a.clone()).of(path));
            }
        }
        let offset_reference = match meta.iter().find(|(k, _)| k == "action_offset").map(|(_, v)| v.trim()) {
            None | Some("default") => false,
            Some("reference") => true,
            Some(o) => return Err(InterfaceProblem::ActionOffset(o.to_string()).of(path)),
        };
        let future: Vec<usize> = match meta.iter().find(|(k, _)| k == "future_offsets") {
            None => Vec::new(),
            Some((_, v)) => v
                .split(',')
                .map(|s| s.trim().parse::<usize>().ok().filter(|k| (1..HORIZON).contains(k)))
                .collect::<Option<Vec<_>>>()
                .ok_or_else(|| InterfaceProblem::FutureOffsets { value: v.clone(), max: HORIZON - 1 }.of(path))?,
        };
        let terms = list(meta, "observation_names", path)?
            .iter()
            .map(|t| Term::parse(t).ok_or_else(|| InterfaceProblem::UnknownTerm(t.to_string()).of(path)))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(TrackerObservation { terms, future, joints, offset_reference })
    }

    /// The `metadata_props` that declare this interface (what [`from_metadata`] reads).
    ///
    /// [`from_metadata`]: TrackerObservation::from_metadata
    pub fn metadata(&self, robot: &Robot) -> Vec<(String, String)> {
        let body = |f: &dyn Fn(&bodyhand_robot::JointInfo) -> String| joined(self.joints.iter().map(|j| f(&robot.body_joints[j.body])));
        let root = robot.model.id_to_name(MjtObjBase::mjOBJ_BODY, robot.root_body).unwrap_or_default().to_string();
        let mut m = vec![
            ("joint_names".to_string(), body(&|j| j.name.clone())),
            ("default_joint_pos".to_string(), joined(self.joints.iter().map(|j| format!("{}", j.default)))),
            ("action_scale".to_string(), joined(self.joints.iter().map(|j| format!("{}", j.scale)))),
            ("joint_stiffness".to_string(), body(&|j| format!("{}", j.kp))),
            ("joint_damping".to_string(), body(&|j| format!("{}", j.kd))),
            ("observation_names".to_string(), joined(self.terms.iter().map(|t| t.name().to_string()))),
            ("anchor_body_name".to_string(), root),
            ("action_offset".to_string(), if self.offset_reference { "reference" } else { "default" }.to_string()),
        ];
        if !self.future.is_empty() {
            m.push(("future_offsets".to_string(), joined(self.future.iter().map(|k| k.to_string()))));
        }
        m
    }

    pub fn dim(&self) -> usize {
        let (n, k) = (self.joints.len(), self.future.len());
        self.terms.iter().map(|t| t.len(n, k)).sum()
    }

    /// The observation's segments, in order (`(name, len)`).
    pub fn segments(&self) -> Vec<(&'static str, usize)> {
        let (n, k) = (self.joints.len(), self.future.len());
        self.terms.iter().map(|t| (t.name(), t.len(n, k))).collect()
    }

    /// The action offset of joint `j` at reference frame `f`.
    pub fn offset(&self, j: &PolicyJoint, f: &ReferenceFrame) -> f64 {
        if self.offset_reference {
            f.q_ref[j.qpos_adr]
        } else {
            j.default
        }
    }

    /// The joint position target of policy output `a` for joint `j` at frame `f`.
    pub fn target(&self, j: &PolicyJoint, f: &ReferenceFrame, a: f64) -> f64 {
        self.offset(j, f) + j.scale * a
    }

    /// Writes the observation for commanding `window.frame(0)` from `state`;
    /// `last_action` is the previous action in the policy's units.
    pub fn write(&self, state: &RobotState, window: &dyn ReferenceWindow, last_action: &[f32], obs: &mut [f32]) {
        let f0 = window.frame(0);
        let rot = state.root_rot();
        let root = if state.base_position_known { v(state.root_pos()) } else { v(f0.root_pos()) };
        let mut i = 0;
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
                Term::Actions => last_action.iter().for_each(|a| push(*a as f64)),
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
        debug_assert_eq!(i, obs.len());
    }
}
