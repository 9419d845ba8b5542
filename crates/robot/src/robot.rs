//! Loading a profile against its MJCF into a validated [`Robot`].

use crate::profile::{GroupKind, RobotProfile};
use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_model::MjtObjBase;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Fingertip order used everywhere a hand has five tips.
pub const FINGER_NAMES: [&str; 5] = ["thumb", "index", "middle", "ring", "little"];

/// One clear line naming the file and the problem.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {message}")]
pub struct RobotError {
    pub file: PathBuf,
    pub message: String,
}

fn err(file: &Path, message: impl Into<String>) -> RobotError {
    RobotError { file: file.to_path_buf(), message: message.into() }
}

/// A commanded 1-DoF joint, with everything the command path needs.
#[derive(Debug, Clone)]
pub struct JointInfo {
    pub name: String,
    pub joint_id: usize,
    pub qpos_adr: usize,
    pub dof_adr: usize,
    pub actuator_id: usize,
    pub range: [f64; 2],
    pub kp: f64,
    pub kd: f64,
    pub effort_limit: f64,
    /// Normalized-action scale: 0.25·effort_limit/Kp (SONIC/BeyondMimic).
    pub action_scale: f64,
    /// Default (home) position.
    pub default_pos: f64,
}

#[derive(Debug, Clone)]
pub struct Group {
    pub name: String,
    pub kind: GroupKind,
    /// Index range into `Robot::body_joints` or `Robot::hand_joints`.
    pub range: std::ops::Range<usize>,
    pub residual_bound: f64,
    pub gate: String,
}

#[derive(Debug, Clone)]
pub struct Effector {
    pub name: String,
    pub site_id: usize,
    pub body_id: usize,
    pub human_joint: String,
    pub position_weight: f64,
    pub orientation_weight: f64,
    /// See [`crate::profile::EffectorSpec::ground_contact`].
    pub ground_contact: bool,
}

#[derive(Debug, Clone)]
pub struct Hand {
    /// "left" or "right".
    pub side: String,
    /// Index range into `Robot::hand_joints`.
    pub joints: std::ops::Range<usize>,
    pub palm_site: usize,
    pub wrist_site: usize,
    /// Thumb, index, middle, ring, little.
    pub tip_sites: [usize; 5],
}

/// A validated robot: its MuJoCo model plus everything the profile names, resolved.
pub struct Robot {
    pub name: String,
    pub profile_path: PathBuf,
    pub mjcf_path: PathBuf,
    pub model: Arc<MjModel>,
    pub root_body: usize,
    /// qpos address of the floating base (3 position + 4 quaternion).
    pub root_qpos_adr: usize,
    pub root_dof_adr: usize,
    /// Body command joints in profile order (the a^B layout).
    pub body_joints: Vec<JointInfo>,
    /// Hand command joints in profile order (the q^H layout), left hand first.
    pub hand_joints: Vec<JointInfo>,
    pub groups: Vec<Group>,
    pub effectors: Vec<Effector>,
    pub hands: Vec<Hand>,
    /// Full default qpos (the profile's keyframe).
    pub default_qpos: Vec<f64>,
    pub default_keyframe: usize,
}

impl std::fmt::Debug for Robot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Robot")
            .field("name", &self.name)
            .field("profile", &self.profile_path)
            .field("body_dofs", &self.body_joints.len())
            .field("hand_dofs", &self.hand_joints.len())
            .finish()
    }
}

impl Robot {
    /// Reads and validates a profile and its MJCF. Every failure names the file and the item.
    pub fn load(profile_path: impl AsRef<Path>) -> Result<Robot, RobotError> {
        let path = profile_path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| err(path, format!("cannot read profile: {e}")))?;
        let profile: RobotProfile = toml::from_str(&text).map_err(|e| {
            err(path, format!("invalid profile TOML: {}", e.message().trim()))
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let mjcf_path = base.join(&profile.robot.mjcf);
        if !mjcf_path.is_file() {
            return Err(err(path, format!("MJCF file '{}' not found", mjcf_path.display())));
        }
        let model = MjModel::from_xml(&mjcf_path)
            .map_err(|e| err(&mjcf_path, format!("MuJoCo cannot load the MJCF: {e}")))?;
        Self::from_parts(path, mjcf_path, profile, model)
    }

    fn from_parts(path: &Path, mjcf_path: PathBuf, profile: RobotProfile, mut model: MjModel) -> Result<Robot, RobotError> {
        let find = |model: &MjModel, ty: MjtObjBase, what: &str, name: &str| -> Result<usize, RobotError> {
            model
                .name_to_id(ty, name)
                .ok_or_else(|| err(path, format!("{what} '{name}' does not exist in {}", mjcf_path.display())))
        };
        let root_body = find(&model, MjtObjBase::mjOBJ_BODY, "root body", &profile.robot.root_body)?;
        let root_jnt = (0..model.ffi().njnt as usize)
            .find(|&j| model.jnt_bodyid()[j] as usize == root_body && model.jnt_type()[j] == MjtJoint::mjJNT_FREE)
            .ok_or_else(|| err(path, format!("root body '{}' has no free joint", profile.robot.root_body)))?;
        let root_qpos_adr = model.jnt_qposadr()[root_jnt] as usize;
        let root_dof_adr = model.jnt_dofadr()[root_jnt] as usize;
        let key = find(&model, MjtObjBase::mjOBJ_KEY, "keyframe", &profile.robot.default_keyframe)?;
        let nq = model.ffi().nq as usize;
        let default_qpos = model.key_qpos()[key * nq..(key + 1) * nq].to_vec();

        if let Some(pd) = &profile.pd {
            if !(pd.natural_frequency_hz > 0.0 && pd.damping_ratio > 0.0) {
                return Err(err(path, "[pd] natural_frequency_hz and damping_ratio must be positive"));
            }
        }

        // Groups: names unique, joints exist, no joint in two groups.
        let mut seen: std::collections::HashMap<&str, &str> = Default::default();
        for g in &profile.groups {
            if profile.groups.iter().filter(|h| h.name == g.name).count() > 1 {
                return Err(err(path, format!("group '{}' is defined twice", g.name)));
            }
            if g.gate != "locomotion" && g.gate != "manipulation" {
                return Err(err(path, format!("group '{}': gate must be \"locomotion\" or \"manipulation\", not '{}'", g.name, g.gate)));
            }
            if !(g.residual_bound >= 0.0 && g.residual_bound.is_finite()) {
                return Err(err(path, format!("group '{}': residual_bound must be finite and >= 0", g.name)));
            }
            for j in &g.joints {
                if let Some(other) = seen.insert(j.as_str(), g.name.as_str()) {
                    return Err(err(path, format!("joint '{j}' is in two groups ('{other}' and '{}')", g.name)));
                }
            }
        }

        let omega_zeta = profile.pd.as_ref().map(|pd| (2.0 * std::f64::consts::PI * pd.natural_frequency_hz, pd.damping_ratio, pd.apply));
        let mut groups = Vec::new();
        let mut body_joints = Vec::new();
        let mut hand_joints = Vec::new();
        for kind in [GroupKind::Body, GroupKind::Hand] {
            for g in profile.groups.iter().filter(|g| g.kind == kind) {
                let list = if kind == GroupKind::Body { &mut body_joints } else { &mut hand_joints };
                let start = list.len();
                for jname in &g.joints {
                    let jid = find(&model, MjtObjBase::mjOBJ_JOINT, "joint", jname)?;
                    let jt = model.jnt_type()[jid];
                    if jt != MjtJoint::mjJNT_HINGE && jt != MjtJoint::mjJNT_SLIDE {
                        return Err(err(path, format!("joint '{jname}' must be a hinge or slide joint to be commanded")));
                    }
                    let act = (0..model.ffi().nu as usize)
                        .find(|&a| model.actuator_trntype()[a] == MjtTrn::mjTRN_JOINT && model.actuator_trnid()[a][0] as usize == jid)
                        .ok_or_else(|| err(path, format!("joint '{jname}' has no actuator in {}", mjcf_path.display())))?;
                    // A position actuator: gain = kp, bias = [0, -kp, -kd].
                    let gain = model.actuator_gainprm()[act][0];
                    let bias = model.actuator_biasprm()[act];
                    if !(gain > 0.0 && (bias[1] + gain).abs() < 1e-9 * gain.max(1.0)) {
                        return Err(err(path, format!("actuator of joint '{jname}' is not a position actuator")));
                    }
                    let dof = model.jnt_dofadr()[jid] as usize;
                    let (mut kp, mut kd) = (gain, -bias[2]);
                    if let Some((omega, zeta, apply)) = omega_zeta {
                        let arm = model.dof_armature()[dof];
                        let (kp_rule, kd_rule) = (arm * omega * omega, 2.0 * zeta * arm * omega);
                        if apply {
                            // SAFETY: writing plain gain numbers of an actuator we own; no pointer fields.
                            unsafe {
                                model.actuator_gainprm_mut()[act][0] = kp_rule;
                                model.actuator_biasprm_mut()[act][1] = -kp_rule;
                                model.actuator_biasprm_mut()[act][2] = -kd_rule;
                            }
                            kp = kp_rule;
                            kd = kd_rule;
                        } else if (kp - kp_rule).abs() > 1e-3 * kp_rule.max(1e-9) || (kd - kd_rule).abs() > 1e-3 * kd_rule.max(1e-9) {
                            return Err(err(path, format!(
                                "actuator of joint '{jname}' has kp={kp:.4}, kv={kd:.4} but the [pd] rule gives kp={kp_rule:.4}, kv={kd_rule:.4} (set pd.apply = true to rewrite)"
                            )));
                        }
                    }
                    let fr = model.actuator_forcerange()[act];
                    let effort = if model.actuator_forcelimited()[act] { fr[1].abs().min(fr[0].abs()) } else { f64::INFINITY };
                    if !effort.is_finite() {
                        return Err(err(path, format!("actuator of joint '{jname}' needs a forcerange (the effort limit sets the action scale)")));
                    }
                    if !model.jnt_limited()[jid] {
                        return Err(err(path, format!("joint '{jname}' has no range; commanded joints need limits")));
                    }
                    let qadr = model.jnt_qposadr()[jid] as usize;
                    list.push(JointInfo {
                        name: jname.clone(),
                        joint_id: jid,
                        qpos_adr: qadr,
                        dof_adr: dof,
                        actuator_id: act,
                        range: model.jnt_range()[jid],
                        kp,
                        kd,
                        effort_limit: effort,
                        action_scale: 0.25 * effort / kp,
                        default_pos: default_qpos[qadr],
                    });
                }
                groups.push(crate::Group {
                    name: g.name.clone(),
                    kind,
                    range: start..list.len(),
                    residual_bound: g.residual_bound,
                    gate: g.gate.clone(),
                });
            }
        }
        if body_joints.is_empty() {
            return Err(err(path, "the profile has no body group (kind = \"body\")"));
        }

        let mut effectors = Vec::new();
        for e in &profile.effectors {
            let site_id = find(&model, MjtObjBase::mjOBJ_SITE, &format!("effector '{}' site", e.name), &e.site)?;
            if effectors.iter().any(|x: &Effector| x.name == e.name) {
                return Err(err(path, format!("effector '{}' is defined twice", e.name)));
            }
            effectors.push(Effector {
                name: e.name.clone(),
                site_id,
                body_id: model.site_bodyid()[site_id] as usize,
                human_joint: e.human_joint.clone(),
                position_weight: e.position_weight,
                orientation_weight: e.orientation_weight,
                ground_contact: e.ground_contact,
            });
        }

        let mut hands = Vec::new();
        if let Some(hs) = &profile.hands {
            for (side, h) in [("left", &hs.left), ("right", &hs.right)] {
                let g = groups
                    .iter()
                    .find(|g| g.name == h.group)
                    .ok_or_else(|| err(path, format!("hands.{side}: group '{}' does not exist", h.group)))?;
                if g.kind != GroupKind::Hand {
                    return Err(err(path, format!("hands.{side}: group '{}' must have kind = \"hand\"", h.group)));
                }
                if h.tips.len() != 5 {
                    return Err(err(path, format!("hands.{side}: tips must list 5 sites (thumb, index, middle, ring, little), got {}", h.tips.len())));
                }
                let mut tip_sites = [0; 5];
                for (k, t) in h.tips.iter().enumerate() {
                    tip_sites[k] = find(&model, MjtObjBase::mjOBJ_SITE, &format!("hands.{side} tip"), t)?;
                }
                hands.push(Hand {
                    side: side.into(),
                    joints: g.range.clone(),
                    palm_site: find(&model, MjtObjBase::mjOBJ_SITE, &format!("hands.{side} palm_site"), &h.palm_site)?,
                    wrist_site: find(&model, MjtObjBase::mjOBJ_SITE, &format!("hands.{side} wrist_site"), &h.wrist_site)?,
                    tip_sites,
                });
            }
        }

        Ok(Robot {
            name: profile.robot.name.clone(),
            profile_path: path.to_path_buf(),
            mjcf_path,
            model: Arc::new(model),
            root_body,
            root_qpos_adr,
            root_dof_adr,
            body_joints,
            hand_joints,
            groups,
            effectors,
            hands,
            default_qpos,
            default_keyframe: key,
        })
    }

    pub fn nq(&self) -> usize {
        self.model.ffi().nq as usize
    }
    pub fn nv(&self) -> usize {
        self.model.ffi().nv as usize
    }
    pub fn nu(&self) -> usize {
        self.model.ffi().nu as usize
    }
    pub fn group(&self, name: &str) -> Option<&Group> {
        self.groups.iter().find(|g| g.name == name)
    }
    pub fn effector(&self, name: &str) -> Option<&Effector> {
        self.effectors.iter().find(|e| e.name == name)
    }
    pub fn total_mass(&self) -> f64 {
        self.model.body_mass().iter().sum()
    }
    /// A fresh MjData at the default keyframe, kinematics computed.
    pub fn make_data(&self) -> MjData<Arc<MjModel>> {
        let mut d = MjData::new(self.model.clone());
        d.reset_keyframe(self.default_keyframe).expect("keyframe id validated at load");
        d.forward();
        d
    }
}
