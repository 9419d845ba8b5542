//! Loading a profile against its MJCF into a validated [`Robot`].

use crate::profile::{FrameSpec, GainPolicy, GroupKind, RobotProfile};
use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_editing::MjSpec;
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
    /// The profile's command rate limit for the group (rad/s), if it sets one.
    pub max_rate_rad_per_s: Option<f64>,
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
    /// Fingertip sites by finger slot (thumb, index, middle, ring, little); a finger the
    /// hand lacks holds [`NO_SITE`]. [`Hand::tips`] lists only the fingers it has.
    pub tip_sites: [usize; 5],
    /// The fingers the hand has: indices into [`FINGER_NAMES`], ascending (thumb first).
    pub fingers: Vec<usize>,
}

/// `Hand::tip_sites` entry of a finger the hand does not have.
pub const NO_SITE: usize = usize::MAX;

impl Hand {
    /// (finger slot, tip site) of each finger the hand has, thumb first.
    pub fn tips(&self) -> Vec<(usize, usize)> {
        self.fingers.iter().map(|&f| (f, self.tip_sites[f])).collect()
    }
}

/// Self-collision settings of the robot (from the profile's `[contacts]`).
#[derive(Debug, Clone, Default)]
pub struct Contacts {
    /// Penetration (m) that counts as a self-collision, when the profile sets one.
    pub self_collision_depth_m: Option<f64>,
    /// Body-id pairs (ordered low, high) whose contacts are not self-collisions.
    pub excluded_body_pairs: Vec<(usize, usize)>,
}

impl Contacts {
    pub fn excludes(&self, b1: usize, b2: usize) -> bool {
        let pair = (b1.min(b2), b1.max(b2));
        self.excluded_body_pairs.contains(&pair)
    }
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
    /// Full default qpos: the profile's keyframe (or the model's reference pose) with the
    /// profile's `default_pose` and `default_root_height` applied.
    pub default_qpos: Vec<f64>,
    /// The model keyframe the default pose starts from (its ctrl, act and mocap are
    /// used by [`Robot::make_data`]); `None` when it comes from `qpos0` or another file.
    pub default_keyframe: Option<usize>,
    /// Hand-retargeting config named by the profile (`[hands] config`), or `hands.toml`
    /// next to the profile.
    pub hands_config: PathBuf,
    /// Self-collision settings.
    pub contacts: Contacts,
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
        let profile: RobotProfile =
            toml::from_str(&text).map_err(|e| err(path, format!("invalid profile TOML: {}", e.message().trim())))?;
        let base = path.parent().unwrap_or(Path::new("."));
        let mjcf_path = base.join(&profile.robot.mjcf);
        if !mjcf_path.is_file() {
            return Err(err(path, format!("MJCF file '{}' not found", mjcf_path.display())));
        }
        let (model, frame_sites) = load_model(path, &mjcf_path, &profile)?;
        Self::from_parts(path, mjcf_path, profile, model, frame_sites)
    }

    fn from_parts(
        path: &Path,
        mjcf_path: PathBuf,
        profile: RobotProfile,
        mut model: MjModel,
        frame_sites: Vec<(FrameSpec, String)>,
    ) -> Result<Robot, RobotError> {
        let base = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let find = |model: &MjModel, ty: MjtObjBase, what: &str, name: &str| -> Result<usize, RobotError> {
            model.name_to_id(ty, name).ok_or_else(|| err(path, format!("{what} '{name}' does not exist in {}", mjcf_path.display())))
        };
        let root_body = find(&model, MjtObjBase::mjOBJ_BODY, "root body", &profile.robot.root_body)?;
        let root_jnt = (0..model.ffi().njnt as usize)
            .find(|&j| model.jnt_bodyid()[j] as usize == root_body && model.jnt_type()[j] == MjtJoint::mjJNT_FREE)
            .ok_or_else(|| err(path, format!("root body '{}' has no free joint", profile.robot.root_body)))?;
        let root_qpos_adr = model.jnt_qposadr()[root_jnt] as usize;
        let root_dof_adr = model.jnt_dofadr()[root_jnt] as usize;
        let (default_qpos, key) = default_pose(path, &base, &mjcf_path, &profile, &model, root_qpos_adr)?;

        let policy = profile.pd.as_ref().map(|pd| pd.policy()).unwrap_or(GainPolicy::Keep);
        let mut rule = None;
        if policy != GainPolicy::Keep {
            let pd = profile.pd.as_ref().expect("a policy other than keep comes from [pd]");
            match (pd.natural_frequency_hz, pd.damping_ratio) {
                (Some(f), Some(z)) if f > 0.0 && z > 0.0 && f.is_finite() && z.is_finite() => {
                    rule = Some((2.0 * std::f64::consts::PI * f, z, policy == GainPolicy::Apply))
                }
                _ => {
                    return Err(err(path, "[pd] policy 'check' and 'apply' need positive natural_frequency_hz and damping_ratio (policy = \"keep\" uses the MJCF's gains)"))
                }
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
            if let Some(r) = g.max_rate_rad_per_s.filter(|r| !(r.is_finite() && *r > 0.0)) {
                return Err(err(path, format!("group '{}': max_rate_rad_per_s = {r} must be a positive rate", g.name)));
            }
            for j in &g.joints {
                if let Some(other) = seen.insert(j.as_str(), g.name.as_str()) {
                    return Err(err(path, format!("joint '{j}' is in two groups ('{other}' and '{}')", g.name)));
                }
            }
        }

        let omega_zeta = rule;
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
                                "actuator of joint '{jname}' has kp={kp:.4}, kv={kd:.4} but the [pd] rule gives kp={kp_rule:.4}, kv={kd_rule:.4} (set [pd] policy = \"apply\" to use the rule's gains, or \"keep\" to use the MJCF's)"
                            )));
                        }
                    }
                    // MuJoCo's two places for an effort limit: the actuator's forcerange,
                    // or the joint's actuatorfrcrange (total actuator force on it).
                    let fr = model.actuator_forcerange()[act];
                    let jr = model.jnt_actfrcrange()[jid];
                    let effort = if model.actuator_forcelimited()[act] {
                        fr[1].abs().min(fr[0].abs())
                    } else if model.jnt_actfrclimited()[jid] {
                        jr[1].abs().min(jr[0].abs())
                    } else {
                        f64::INFINITY
                    };
                    if !(effort.is_finite() && effort > 0.0) {
                        return Err(err(path, format!("joint '{jname}' needs an effort limit: a forcerange on its actuator or an actuatorfrcrange on the joint (the effort limit sets the action scale)")));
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
                    max_rate_rad_per_s: g.max_rate_rad_per_s,
                });
            }
        }
        if body_joints.is_empty() {
            return Err(err(path, "the profile has no body group (kind = \"body\")"));
        }

        let mut effectors = Vec::new();
        for e in &profile.effectors {
            let site_id = frame_site(&model, &frame_sites, &e.site, &format!("effector '{}' site", e.name), &find)?;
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
                let fingers: Vec<usize> = match &h.fingers {
                    None => (0..FINGER_NAMES.len()).collect(),
                    Some(names) => names
                        .iter()
                        .map(|n| {
                            FINGER_NAMES.iter().position(|f| f == n).ok_or_else(|| {
                                err(path, format!("hands.{side}.fingers: unknown finger '{n}' (expected some of {FINGER_NAMES:?})"))
                            })
                        })
                        .collect::<Result<_, _>>()?,
                };
                if !(3..=5).contains(&fingers.len()) || fingers.windows(2).any(|w| w[0] >= w[1]) || fingers[0] != 0 {
                    return Err(err(path, format!(
                        "hands.{side}.fingers must name 3 to 5 distinct fingers in the order thumb, index, middle, ring, little, thumb included (got {})",
                        fingers.iter().map(|&f| FINGER_NAMES[f]).collect::<Vec<_>>().join(", ")
                    )));
                }
                if h.tips.len() != fingers.len() {
                    return Err(err(path, format!(
                        "hands.{side}: tips lists {} frames but the hand has {} fingers ({}); list `fingers` for a hand with fewer than five",
                        h.tips.len(),
                        fingers.len(),
                        fingers.iter().map(|&f| FINGER_NAMES[f]).collect::<Vec<_>>().join(", ")
                    )));
                }
                let mut tip_sites = [NO_SITE; 5];
                for (t, &f) in h.tips.iter().zip(&fingers) {
                    tip_sites[f] = frame_site(&model, &frame_sites, t, &format!("hands.{side} tip"), &find)?;
                }
                let palm_site = frame_site(&model, &frame_sites, &h.palm_site, &format!("hands.{side} palm_site"), &find)?;
                let wrist_site = frame_site(&model, &frame_sites, &h.wrist_site, &format!("hands.{side} wrist_site"), &find)?;
                let (pb, wb) = (model.site_bodyid()[palm_site] as usize, model.site_bodyid()[wrist_site] as usize);
                if let Some(j) = joint_between(&model, pb, wb) {
                    return Err(err(path, format!(
                        "hands.{side}: the palm frame's body '{}' and the wrist frame's body '{}' must be welded together, but joint '{}' lies between them",
                        model.id_to_name(MjtObjBase::mjOBJ_BODY, pb).unwrap_or("?"),
                        model.id_to_name(MjtObjBase::mjOBJ_BODY, wb).unwrap_or("?"),
                        model.id_to_name(MjtObjBase::mjOBJ_JOINT, j).unwrap_or("?")
                    )));
                }
                hands.push(Hand { side: side.into(), joints: g.range.clone(), palm_site, wrist_site, tip_sites, fingers });
            }
        }

        let hands_config = match profile.hands.as_ref().and_then(|h| h.config.as_ref()) {
            Some(c) => base.join(c),
            None => base.join("hands.toml"),
        };
        let mut contacts = Contacts { self_collision_depth_m: profile.contacts.self_collision_depth_m, excluded_body_pairs: vec![] };
        if let Some(d) = contacts.self_collision_depth_m {
            if !(d >= 0.0 && d.is_finite()) {
                return Err(err(path, format!("contacts.self_collision_depth_m must be >= 0 and finite, got {d}")));
            }
        }
        for [a, b] in &profile.contacts.exclude_pairs {
            let ia = find(&model, MjtObjBase::mjOBJ_BODY, "contacts.exclude_pairs body", a)?;
            let ib = find(&model, MjtObjBase::mjOBJ_BODY, "contacts.exclude_pairs body", b)?;
            contacts.excluded_body_pairs.push((ia.min(ib), ia.max(ib)));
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
            hands_config,
            contacts,
        })
    }

    /// The robot's name and model sizes, the part of an output folder's fingerprint
    /// that says which robot made it.
    pub fn signature(&self) -> String {
        format!("{} nq {} nv {} nu {}", self.name, self.nq(), self.nv(), self.nu())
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
    /// A fresh MjData at the default pose, kinematics computed. Controls come from the
    /// default keyframe when there is one, otherwise every commanded joint's actuator
    /// holds its default position.
    pub fn make_data(&self) -> MjData<Arc<MjModel>> {
        let mut d = MjData::new(self.model.clone());
        match self.default_keyframe {
            Some(k) => d.reset_keyframe(k).expect("keyframe id validated at load"),
            None => {
                let ctrl = d.ctrl_mut();
                for j in self.body_joints.iter().chain(&self.hand_joints) {
                    ctrl[j.actuator_id] = j.default_pos;
                }
            }
        }
        d.qpos_mut().copy_from_slice(&self.default_qpos);
        d.forward();
        d
    }

    /// Bodies of the ground-contact effectors (the feet), in profile order.
    pub fn foot_bodies(&self) -> Vec<usize> {
        self.effectors.iter().filter(|e| e.ground_contact).map(|e| e.body_id).collect()
    }
}

/// Name of the site realizing body frame `k` of a profile.
fn frame_site_name(k: usize) -> String {
    format!("bodyhand_frame_{k}")
}

/// Every body+offset frame the profile names, each once.
fn body_frames(profile: &RobotProfile) -> Vec<FrameSpec> {
    let mut frames: Vec<FrameSpec> = Vec::new();
    let mut add = |f: &FrameSpec| {
        if matches!(f, FrameSpec::Body { .. }) && !frames.contains(f) {
            frames.push(f.clone());
        }
    };
    profile.effectors.iter().for_each(|e| add(&e.site));
    if let Some(h) = &profile.hands {
        for hs in [&h.left, &h.right] {
            add(&hs.palm_site);
            add(&hs.wrist_site);
            hs.tips.iter().for_each(&mut add);
        }
    }
    frames
}

/// Compiles the MJCF; body+offset frames become sites added through mjSpec. Returns the
/// model and, per body frame, the name of its site.
fn load_model(path: &Path, mjcf_path: &Path, profile: &RobotProfile) -> Result<(MjModel, Vec<(FrameSpec, String)>), RobotError> {
    let frames = body_frames(profile);
    if frames.is_empty() {
        let model = MjModel::from_xml(mjcf_path).map_err(|e| err(mjcf_path, format!("MuJoCo cannot load the MJCF: {e}")))?;
        return Ok((model, vec![]));
    }
    let mut spec = MjSpec::from_xml(mjcf_path).map_err(|e| err(mjcf_path, format!("MuJoCo cannot load the MJCF: {e}")))?;
    let mut named = Vec::new();
    for (k, f) in frames.into_iter().enumerate() {
        let FrameSpec::Body { body, offset, quat } = &f else { unreachable!("only body frames are collected") };
        let n = quat.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(n > 1e-9) || offset.iter().chain(quat).any(|v| !v.is_finite()) {
            return Err(err(path, format!("frame on body '{body}': offset and quat must be finite and quat non-zero")));
        }
        let name = frame_site_name(k);
        let b = spec
            .body_mut(body)
            .ok_or_else(|| err(path, format!("body '{body}' (named by a frame) does not exist in {}", mjcf_path.display())))?;
        let site = b.add_site();
        site.with_pos(*offset).with_quat([quat[0] / n, quat[1] / n, quat[2] / n, quat[3] / n]);
        site.set_name(&name).map_err(|e| err(path, format!("cannot add the site for the frame on body '{body}': {e}")))?;
        named.push((f, name));
    }
    let model = spec.compile().map_err(|e| err(mjcf_path, format!("MuJoCo cannot compile the MJCF with the profile's frames: {e}")))?;
    Ok((model, named))
}

fn frame_site(
    model: &MjModel,
    frame_sites: &[(FrameSpec, String)],
    f: &FrameSpec,
    what: &str,
    find: &dyn Fn(&MjModel, MjtObjBase, &str, &str) -> Result<usize, RobotError>,
) -> Result<usize, RobotError> {
    match f {
        FrameSpec::Site(name) => find(model, MjtObjBase::mjOBJ_SITE, what, name),
        FrameSpec::Body { body, .. } => {
            let name = &frame_sites.iter().find(|(g, _)| g == f).expect("every body frame got a site").1;
            find(model, MjtObjBase::mjOBJ_SITE, &format!("{what} on body '{body}'"), name)
        }
    }
}

/// A joint on the tree path between bodies `a` and `b`, if any (`None`: welded).
pub(crate) fn joint_between(model: &MjModel, a: usize, b: usize) -> Option<usize> {
    let ancestors = |mut x: usize| {
        let mut v = vec![x];
        while x != 0 {
            x = model.body_parentid()[x] as usize;
            v.push(x);
        }
        v
    };
    let (pa, pb) = (ancestors(a), ancestors(b));
    let common = *pa.iter().find(|x| pb.contains(x)).expect("the world is a common ancestor");
    pa.iter()
        .take_while(|&&x| x != common)
        .chain(pb.iter().take_while(|&&x| x != common))
        .find(|&&x| model.body_jntnum()[x] > 0)
        .map(|&x| model.body_jntadr()[x] as usize)
}

/// The default pose: keyframe (this model's, or one of `keyframe_file` mapped by joint
/// name) or `qpos0`, then the profile's overrides; every limited joint must lie in range.
fn default_pose(
    path: &Path,
    base: &Path,
    mjcf_path: &Path,
    profile: &RobotProfile,
    model: &MjModel,
    root_qpos_adr: usize,
) -> Result<(Vec<f64>, Option<usize>), RobotError> {
    let nq = model.ffi().nq as usize;
    let r = &profile.robot;
    let mut key_id = None;
    let mut source = "the model's reference pose (qpos0)".to_string();
    let mut q = model.qpos0().to_vec();
    if let Some(kname) = &r.default_keyframe {
        match &r.keyframe_file {
            None => {
                let k = model.name_to_id(MjtObjBase::mjOBJ_KEY, kname).ok_or_else(|| {
                    err(path, format!(
                        "keyframe '{kname}' does not exist in {} (a keyframe in a scene file that includes the robot: set keyframe_file, or point mjcf at the scene)",
                        mjcf_path.display()
                    ))
                })?;
                q = model.key_qpos()[k * nq..(k + 1) * nq].to_vec();
                key_id = Some(k);
            }
            Some(file) => {
                let kpath = base.join(file);
                if !kpath.is_file() {
                    return Err(err(path, format!("keyframe_file '{}' not found", kpath.display())));
                }
                let other = MjModel::from_xml(&kpath).map_err(|e| err(&kpath, format!("MuJoCo cannot load the keyframe file: {e}")))?;
                let k = other
                    .name_to_id(MjtObjBase::mjOBJ_KEY, kname)
                    .ok_or_else(|| err(path, format!("keyframe '{kname}' does not exist in {}", kpath.display())))?;
                let onq = other.ffi().nq as usize;
                let kq = &other.key_qpos()[k * onq..(k + 1) * onq];
                // joints match by name; an unnamed one (often the free joint) by its
                // body's name and its place among that body's joints
                let key_of = |m: &MjModel, j: usize| -> String {
                    match m.id_to_name(MjtObjBase::mjOBJ_JOINT, j).filter(|n| !n.is_empty()) {
                        Some(n) => n.to_string(),
                        None => {
                            let b = m.jnt_bodyid()[j] as usize;
                            format!("{}#{}", m.id_to_name(MjtObjBase::mjOBJ_BODY, b).unwrap_or(""), j - m.body_jntadr()[b] as usize)
                        }
                    }
                };
                let other_keys: Vec<String> = (0..other.ffi().njnt as usize).map(|j| key_of(&other, j)).collect();
                for j in 0..model.ffi().njnt as usize {
                    let name = key_of(model, j);
                    let Some(oj) = other_keys.iter().position(|k| *k == name) else {
                        return Err(err(path, format!("joint '{name}' of the robot is not in keyframe file {}", kpath.display())));
                    };
                    let width = match model.jnt_type()[j] {
                        MjtJoint::mjJNT_FREE => 7,
                        MjtJoint::mjJNT_BALL => 4,
                        _ => 1,
                    };
                    let (a, oa) = (model.jnt_qposadr()[j] as usize, other.jnt_qposadr()[oj] as usize);
                    q[a..a + width].copy_from_slice(&kq[oa..oa + width]);
                }
            }
        }
        source = format!("keyframe '{kname}'");
    } else if r.keyframe_file.is_some() {
        return Err(err(path, "keyframe_file needs default_keyframe (the keyframe's name)"));
    }
    for (name, &v) in &r.default_pose {
        let j = model
            .name_to_id(MjtObjBase::mjOBJ_JOINT, name)
            .ok_or_else(|| err(path, format!("default_pose: joint '{name}' does not exist in {}", mjcf_path.display())))?;
        let t = model.jnt_type()[j];
        if t != MjtJoint::mjJNT_HINGE && t != MjtJoint::mjJNT_SLIDE {
            return Err(err(path, format!("default_pose: joint '{name}' is not a hinge or slide joint")));
        }
        if !v.is_finite() {
            return Err(err(path, format!("default_pose: joint '{name}' is not finite")));
        }
        q[model.jnt_qposadr()[j] as usize] = v;
    }
    if let Some(h) = r.default_root_height {
        if !h.is_finite() {
            return Err(err(path, "default_root_height must be finite"));
        }
        q[root_qpos_adr + 2] = h;
    }
    if !r.default_pose.is_empty() || r.default_root_height.is_some() {
        source += " with the profile's default_pose";
        // the keyframe's ctrl belongs to its own pose, not to the overridden one
        key_id = None;
    }
    for j in 0..model.ffi().njnt as usize {
        let t = model.jnt_type()[j];
        if !model.jnt_limited()[j] || (t != MjtJoint::mjJNT_HINGE && t != MjtJoint::mjJNT_SLIDE) {
            continue;
        }
        let v = q[model.jnt_qposadr()[j] as usize];
        let [lo, hi] = model.jnt_range()[j];
        let tol = 1e-9 * (1.0 + lo.abs().max(hi.abs()));
        if !(v >= lo - tol && v <= hi + tol) {
            return Err(err(path, format!(
                "the default pose ({source}) puts joint '{}' at {v:.4}, outside its range [{lo:.4}, {hi:.4}] (set it in [robot.default_pose])",
                model.id_to_name(MjtObjBase::mjOBJ_JOINT, j).unwrap_or("?")
            )));
        }
    }
    Ok((q, key_id))
}
