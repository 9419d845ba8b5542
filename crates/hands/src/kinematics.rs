//! The robot hand's fingertip chains (three to five fingers), read once from the MuJoCo model and evaluated
//! without MuJoCo: forward kinematics of each fingertip site and its analytic Jacobian
//! with respect to the hand's active joints, expressed in the palm-site frame.
//!
//! MuJoCo's `mj_kinematics` walks the whole robot (about 90 bodies for ao29) while a
//! retargeting solve needs five short chains dozens of times per frame, so the chains are
//! copied out of `robot.model` (body pos/quat, joint axes/anchors/qpos0, site offsets,
//! joint-equality polynomials) and evaluated here with MuJoCo's conventions; a test
//! checks the result against MuJoCo's `site_xpos` to 1e-9 m. MuJoCo stays the one source
//! of the robot's kinematics.

use bodyhand_robot::mj::MjtObjBase;
use bodyhand_robot::mj::*;
use bodyhand_robot::{Hand, Robot};

/// Most active joints one hand may have.
pub const MAX_HAND_DOF: usize = 24;
/// Most joints (active or coupled) on one palm→fingertip chain.
pub const MAX_CHAIN_JOINTS: usize = 10;
/// Most bodies on one palm→fingertip chain.
const MAX_CHAIN_BODIES: usize = 8;

#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct KinematicsError(pub String);

/// A hinge on a chain. Its rotation angle from the model's reference pose is
/// `poly(q[source] - q0[source])`: the identity for an active joint, the equality's
/// polynomial for a coupled one (MuJoCo: y - y0 = Σ c_k (x - x0)^k).
#[derive(Debug, Clone, Copy, Default)]
struct ChainJoint {
    axis: [f64; 3],
    anchor: [f64; 3],
    /// Index into the hand's active joints; `None` for a joint fixed by a constant equality.
    source: Option<usize>,
    poly: [f64; 5],
    /// This joint's own qpos0 (to rebuild a full MuJoCo qpos).
    qpos0: f64,
    qpos_adr: usize,
    /// `Some((k, sign))` when the axis is ±(unit vector k): a cheaper rotation.
    principal: Option<(usize, f64)>,
    anchored: bool,
}

#[derive(Debug, Clone, Copy, Default)]
struct ChainBody {
    pos: [f64; 3],
    rot: [[f64; 3]; 3],
    /// `rot` is the identity (most finger bodies are pure offsets).
    unrotated: bool,
    joints: (usize, usize),
}

#[derive(Debug, Clone, Default)]
struct Chain {
    bodies: [ChainBody; MAX_CHAIN_BODIES],
    nbodies: usize,
    joints: [ChainJoint; MAX_CHAIN_JOINTS],
    njoints: usize,
    site_pos: [f64; 3],
    /// Distinct active joints this tip depends on, in chain order.
    dofs: [usize; MAX_CHAIN_JOINTS],
    ndofs: usize,
    /// Column of each chain joint's source in `dofs`.
    joint_col: [usize; MAX_CHAIN_JOINTS],
}

/// One fingertip: position in the palm frame and ∂tip/∂q for each of the chain's dofs
/// (`jac[k]` is the column for active joint `HandKinematics::chain_dofs(f)[k]`).
#[derive(Debug, Clone, Copy, Default)]
pub struct FingerFk {
    pub tip: [f64; 3],
    pub jac: [[f64; 3]; MAX_CHAIN_JOINTS],
}

/// Forward kinematics of a whole hand, one slot per finger of [`FINGER_NAMES`] (thumb
/// first); the slots of fingers the hand lacks stay at the palm origin.
///
/// [`FINGER_NAMES`]: bodyhand_robot::FINGER_NAMES
#[derive(Debug, Clone, Copy, Default)]
pub struct HandFk {
    pub fingers: [FingerFk; 5],
}

/// A passive hand joint tied to an active one outside the MJCF (a hand config's
/// `[[coupling]]`): q_joint = offset + ratio · q_source.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Coupling {
    pub joint: String,
    pub source: String,
    #[serde(default = "unit_ratio")]
    pub ratio: f64,
    #[serde(default)]
    pub offset: f64,
}

fn unit_ratio() -> f64 {
    1.0
}

/// The kinematic model of one robot hand, in its palm-site frame.
#[derive(Debug, Clone)]
pub struct HandKinematics {
    chains: [Chain; 5],
    /// Which finger slots this hand has.
    present: [bool; 5],
    ndof: usize,
    lower: [f64; MAX_HAND_DOF],
    upper: [f64; MAX_HAND_DOF],
    rest: [f64; MAX_HAND_DOF],
    qpos0: [f64; MAX_HAND_DOF],
    qpos_adr: [usize; MAX_HAND_DOF],
    /// Root-body frame → palm frame: x_palm = palm_rotᵀ (x_root − palm_pos).
    palm_pos: [f64; 3],
    palm_rot: [[f64; 3]; 3],
    wrist_in_palm: [f64; 3],
    /// Wrist→tip bone-chain length of each finger (pose-invariant), metres.
    chain_length: [f64; 5],
    pub names: Vec<String>,
}

pub(crate) fn quat_to_mat(q: [f64; 4]) -> [[f64; 3]; 3] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let (w, x, y, z) = (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

#[inline(always)]
pub(crate) fn mat_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

#[inline(always)]
pub(crate) fn mat_t_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}

#[inline(always)]
fn mat_mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    c
}

#[inline(always)]
pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[inline(always)]
pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
pub(crate) fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[inline(always)]
pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
pub(crate) fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// Rotation by `angle` about the unit `axis` (Rodrigues).
#[inline(always)]
fn axis_angle(axis: [f64; 3], angle: f64) -> [[f64; 3]; 3] {
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    let [x, y, z] = axis;
    [
        [c + t * x * x, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, c + t * y * y, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, c + t * z * z],
    ]
}

/// rot ← rot · Rot(e_k, angle), touching only the two columns that change.
#[inline(always)]
fn rotate_about_principal(rot: &mut [[f64; 3]; 3], k: usize, angle: f64) {
    let (s, c) = angle.sin_cos();
    // Rot(e_k): columns (i, j) = (k+1, k+2) mod 3 turn as c_i' = c·c_i + s·c_j, c_j' = −s·c_i + c·c_j.
    let (i, j) = ((k + 1) % 3, (k + 2) % 3);
    for row in rot.iter_mut() {
        let (a, b) = (row[i], row[j]);
        row[i] = c * a + s * b;
        row[j] = -s * a + c * b;
    }
}

#[inline(always)]
fn poly_eval(c: &[f64; 5], x: f64) -> (f64, f64) {
    let v = c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * c[4])));
    let d = c[1] + x * (2.0 * c[2] + x * (3.0 * c[3] + x * 4.0 * c[4]));
    (v, d)
}

impl HandKinematics {
    /// Reads the chains from wrist/palm to each fingertip site of `hand` out of
    /// `robot.model`. Every joint on a chain must be one of the hand's active joints or
    /// a hinge tied to one by an active joint equality.
    pub fn from_robot(robot: &Robot, hand: &Hand) -> Result<HandKinematics, KinematicsError> {
        Self::from_robot_with_couplings(robot, hand, &[])
    }

    /// [`from_robot`](Self::from_robot), with passive joints also tied to active ones by
    /// `couplings` (joints an MJCF equality does not couple).
    pub fn from_robot_with_couplings(robot: &Robot, hand: &Hand, couplings: &[Coupling]) -> Result<HandKinematics, KinematicsError> {
        let m = &robot.model;
        let name_of = |ty: MjtObjBase, id: usize| m.id_to_name(ty, id).unwrap_or("?").to_string();
        let active = &robot.hand_joints[hand.joints.clone()];
        let ndof = active.len();
        if ndof == 0 || ndof > MAX_HAND_DOF {
            return Err(KinematicsError(format!("hand '{}' has {ndof} joints; 1..={MAX_HAND_DOF} are supported", hand.side)));
        }
        let tips = hand.tips();
        if tips.iter().any(|&(f, s)| f >= 5 || s >= m.ffi().nsite as usize) {
            return Err(KinematicsError(format!("hand '{}': tips and fingers disagree", hand.side)));
        }
        // The chains hang from the lowest body common to the palm, the wrist and every
        // tip; palm and wrist frames are rigid in it (they may sit on welded bodies).
        let ancestors = |mut b: usize| {
            let mut v = vec![b];
            while b != 0 {
                b = m.body_parentid()[b] as usize;
                v.push(b);
            }
            v
        };
        let mut common = ancestors(m.site_bodyid()[hand.palm_site] as usize);
        for s in std::iter::once(hand.wrist_site).chain(tips.iter().map(|t| t.1)) {
            let a = ancestors(m.site_bodyid()[s] as usize);
            common.retain(|b| a.contains(b));
        }
        let root = common[0];
        let rigid = |site: usize| -> Result<(), KinematicsError> {
            let mut b = m.site_bodyid()[site] as usize;
            while b != root {
                if m.body_jntnum()[b] > 0 {
                    return Err(KinematicsError(format!(
                        "hand '{}': site '{}' must be welded to body '{}' (where the fingers branch), but joint '{}' moves it",
                        hand.side,
                        name_of(MjtObjBase::mjOBJ_SITE, site),
                        name_of(MjtObjBase::mjOBJ_BODY, root),
                        name_of(MjtObjBase::mjOBJ_JOINT, m.body_jntadr()[b] as usize)
                    )));
                }
                b = m.body_parentid()[b] as usize;
            }
            Ok(())
        };
        rigid(hand.palm_site)?;
        rigid(hand.wrist_site)?;
        // Palm and wrist frames in the root body's frame, from the model's reference pose.
        let mut data = MjData::new(robot.model.clone());
        data.kinematics();
        let (rp, rr) = (data.xpos()[root], data.xmat()[root]);
        let root_rot = [[rr[0], rr[1], rr[2]], [rr[3], rr[4], rr[5]], [rr[6], rr[7], rr[8]]];
        let in_root = |p: [f64; 3]| mat_t_vec(&root_rot, sub(p, rp));
        let pr = data.site_xmat()[hand.palm_site];
        let palm_world = [[pr[0], pr[1], pr[2]], [pr[3], pr[4], pr[5]], [pr[6], pr[7], pr[8]]];
        let mut palm_rot = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                palm_rot[i][j] = (0..3).map(|k| root_rot[k][i] * palm_world[k][j]).sum();
            }
        }
        let palm_pos = in_root(data.site_xpos()[hand.palm_site]);
        let wrist_root = in_root(data.site_xpos()[hand.wrist_site]);
        let wrist_in_palm = mat_t_vec(&palm_rot, sub(wrist_root, palm_pos));
        let qpos0_all = m.qpos0();

        let mut present = [false; 5];
        hand.fingers.iter().for_each(|&f| present[f] = true);
        let mut kin = HandKinematics {
            chains: Default::default(),
            present,
            ndof,
            lower: [0.0; MAX_HAND_DOF],
            upper: [0.0; MAX_HAND_DOF],
            rest: [0.0; MAX_HAND_DOF],
            qpos0: [0.0; MAX_HAND_DOF],
            qpos_adr: [0; MAX_HAND_DOF],
            palm_pos,
            palm_rot,
            wrist_in_palm,
            chain_length: [0.0; 5],
            names: active.iter().map(|j| j.name.clone()).collect(),
        };
        for (k, j) in active.iter().enumerate() {
            kin.lower[k] = j.range[0];
            kin.upper[k] = j.range[1];
            kin.rest[k] = j.default_pos.clamp(j.range[0], j.range[1]);
            kin.qpos0[k] = qpos0_all[j.qpos_adr];
            kin.qpos_adr[k] = j.qpos_adr;
        }

        for &(f, site) in &tips {
            let site_name = name_of(MjtObjBase::mjOBJ_SITE, site);
            let mut path = Vec::new();
            let mut b = m.site_bodyid()[site] as usize;
            while b != root {
                if b == 0 {
                    return Err(KinematicsError(format!("tip site '{site_name}' is not below the palm site's body")));
                }
                path.push(b);
                b = m.body_parentid()[b] as usize;
            }
            path.reverse();
            if path.len() > MAX_CHAIN_BODIES {
                return Err(KinematicsError(format!("the chain to '{site_name}' has {} bodies (at most {MAX_CHAIN_BODIES})", path.len())));
            }
            let chain = &mut kin.chains[f];
            chain.nbodies = path.len();
            for (i, &body) in path.iter().enumerate() {
                let start = chain.njoints;
                let adr = m.body_jntadr()[body];
                for jid in (0..m.body_jntnum()[body] as usize).map(|k| adr as usize + k) {
                    let jname = name_of(MjtObjBase::mjOBJ_JOINT, jid);
                    if m.jnt_type()[jid] != MjtJoint::mjJNT_HINGE {
                        return Err(KinematicsError(format!("joint '{jname}' on the chain to '{site_name}' is not a hinge")));
                    }
                    if chain.njoints == MAX_CHAIN_JOINTS {
                        return Err(KinematicsError(format!("the chain to '{site_name}' has too many joints")));
                    }
                    let qadr = m.jnt_qposadr()[jid] as usize;
                    let declared = couplings.iter().find(|c| c.joint == jname);
                    let (source, poly) = if let Some(k) = active.iter().position(|a| a.joint_id == jid) {
                        (Some(k), [0.0, 1.0, 0.0, 0.0, 0.0])
                    } else if let Some(c) = declared {
                        let k = active.iter().position(|a| a.name == c.source).ok_or_else(|| {
                            KinematicsError(format!("coupling of '{jname}': source '{}' is not a '{}' hand joint", c.source, hand.side))
                        })?;
                        // MuJoCo's form: y − y0 = Σ c_k (x − x0)^k
                        let (x0, y0) = (qpos0_all[active[k].qpos_adr], qpos0_all[qadr]);
                        (Some(k), [c.offset + c.ratio * x0 - y0, c.ratio, 0.0, 0.0, 0.0])
                    } else {
                        let eq = (0..m.ffi().neq as usize)
                            .find(|&e| m.eq_type()[e] == MjtEq::mjEQ_JOINT && m.eq_active0()[e] && m.eq_obj1id()[e] as usize == jid);
                        let Some(e) = eq else {
                            return Err(KinematicsError(format!(
                                "joint '{jname}' on the chain to '{site_name}' is neither a '{}' hand joint nor coupled to one by a joint equality or a [[coupling]] of the hand config",
                                hand.side
                            )));
                        };
                        let d = m.eq_data()[e];
                        let poly = [d[0], d[1], d[2], d[3], d[4]];
                        let obj2 = m.eq_obj2id()[e];
                        if obj2 < 0 {
                            (None, poly)
                        } else {
                            let k = active.iter().position(|a| a.joint_id == obj2 as usize).ok_or_else(|| {
                                KinematicsError(format!(
                                    "joint '{jname}' is coupled to '{}', which is not a '{}' hand joint",
                                    name_of(MjtObjBase::mjOBJ_JOINT, obj2 as usize),
                                    hand.side
                                ))
                            })?;
                            (Some(k), poly)
                        }
                    };
                    let axis = m.jnt_axis()[jid];
                    let anchor = m.jnt_pos()[jid];
                    let principal = (0..3)
                        .find(|&k| (axis[k].abs() - 1.0).abs() < 1e-15 && (0..3).all(|i| i == k || axis[i] == 0.0))
                        .map(|k| (k, axis[k].signum()));
                    chain.joints[chain.njoints] = ChainJoint {
                        axis,
                        anchor,
                        source,
                        poly,
                        qpos0: qpos0_all[qadr],
                        qpos_adr: qadr,
                        principal,
                        anchored: anchor != [0.0; 3],
                    };
                    chain.njoints += 1;
                }
                let quat = m.body_quat()[body];
                chain.bodies[i] = ChainBody {
                    pos: m.body_pos()[body],
                    rot: quat_to_mat(quat),
                    unrotated: quat == [1.0, 0.0, 0.0, 0.0],
                    joints: (start, chain.njoints),
                };
            }
            chain.site_pos = m.site_pos()[site];
            for j in 0..chain.njoints {
                if let Some(src) = chain.joints[j].source {
                    let col = match chain.dofs[..chain.ndofs].iter().position(|&d| d == src) {
                        Some(c) => c,
                        None => {
                            chain.dofs[chain.ndofs] = src;
                            chain.ndofs += 1;
                            chain.ndofs - 1
                        }
                    };
                    chain.joint_col[j] = col;
                }
            }
            // Bone-chain length: wrist → each joint anchor → tip, at the reference pose.
            let mut pos = [0.0; 3];
            let mut rot = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
            let mut prev = wrist_root;
            let mut length = 0.0;
            for body in &chain.bodies[..chain.nbodies] {
                pos = add(pos, mat_vec(&rot, body.pos));
                rot = mat_mul(&rot, &body.rot);
                let anchor = if body.joints.1 > body.joints.0 { add(pos, mat_vec(&rot, chain.joints[body.joints.0].anchor)) } else { pos };
                length += norm(sub(anchor, prev));
                prev = anchor;
            }
            length += norm(sub(add(pos, mat_vec(&rot, chain.site_pos)), prev));
            kin.chain_length[f] = length;
        }
        Ok(kin)
    }

    /// Number of active joints.
    pub fn ndof(&self) -> usize {
        self.ndof
    }
    pub fn lower(&self) -> &[f64] {
        &self.lower[..self.ndof]
    }
    pub fn upper(&self) -> &[f64] {
        &self.upper[..self.ndof]
    }
    /// The profile's default (home) pose of the hand, clamped into range.
    pub fn rest(&self) -> &[f64] {
        &self.rest[..self.ndof]
    }
    /// Active joints (indices into the hand's joints) that move fingertip `f`.
    pub fn chain_dofs(&self, f: usize) -> &[usize] {
        &self.chains[f].dofs[..self.chains[f].ndofs]
    }
    /// The wrist site's position in the palm frame.
    pub fn wrist(&self) -> [f64; 3] {
        self.wrist_in_palm
    }
    /// Wrist→tip bone-chain length of each finger slot (thumb first; 0 for fingers the
    /// hand lacks), metres.
    pub fn chain_lengths(&self) -> [f64; 5] {
        self.chain_length
    }
    /// Which finger slots (thumb, index, middle, ring, little) the hand has.
    pub fn present(&self) -> [bool; 5] {
        self.present
    }
    /// Mean wrist→tip bone-chain length over the hand's fingers (m).
    pub fn mean_chain_length(&self) -> f64 {
        let n = self.present.iter().filter(|&&p| p).count().max(1);
        self.chain_length.iter().sum::<f64>() / n as f64
    }

    /// Fingertip positions in the palm frame at active joint angles `q`, with their
    /// Jacobians when `with_jacobian` (coupled joints contribute through the chain rule).
    pub fn forward(&self, q: &[f64], out: &mut HandFk, with_jacobian: bool) {
        for ((chain, fk), _) in self.chains.iter().zip(out.fingers.iter_mut()).zip(self.present).filter(|(_, p)| *p) {
            let mut pos = [0.0; 3];
            let mut rot = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
            let mut axes = [[0.0; 3]; MAX_CHAIN_JOINTS];
            let mut anchors = [[0.0; 3]; MAX_CHAIN_JOINTS];
            let mut rates = [0.0; MAX_CHAIN_JOINTS];
            for body in &chain.bodies[..chain.nbodies] {
                pos = add(pos, mat_vec(&rot, body.pos));
                if !body.unrotated {
                    rot = mat_mul(&rot, &body.rot);
                }
                for j in body.joints.0..body.joints.1 {
                    let joint = &chain.joints[j];
                    let (angle, rate) = match joint.source {
                        Some(s) => poly_eval(&joint.poly, q[s] - self.qpos0[s]),
                        None => (joint.poly[0], 0.0),
                    };
                    let anchor = if joint.anchored { add(pos, mat_vec(&rot, joint.anchor)) } else { pos };
                    axes[j] = mat_vec(&rot, joint.axis);
                    anchors[j] = anchor;
                    rates[j] = rate;
                    match joint.principal {
                        Some((k, sign)) => rotate_about_principal(&mut rot, k, sign * angle),
                        None => rot = mat_mul(&rot, &axis_angle(joint.axis, angle)),
                    }
                    if joint.anchored {
                        pos = sub(anchor, mat_vec(&rot, joint.anchor));
                    }
                }
            }
            let tip = add(pos, mat_vec(&rot, chain.site_pos));
            fk.tip = mat_t_vec(&self.palm_rot, sub(tip, self.palm_pos));
            if with_jacobian {
                fk.jac = [[0.0; 3]; MAX_CHAIN_JOINTS];
                for j in 0..chain.njoints {
                    if chain.joints[j].source.is_none() {
                        continue;
                    }
                    let c = cross(axes[j], sub(tip, anchors[j]));
                    let col = &mut fk.jac[chain.joint_col[j]];
                    for k in 0..3 {
                        col[k] += rates[j] * c[k];
                    }
                }
                for col in fk.jac[..chain.ndofs].iter_mut() {
                    *col = mat_t_vec(&self.palm_rot, *col);
                }
            }
        }
    }

    /// Writes the hand's joints into a full MuJoCo qpos: the active joints from `q`, the
    /// coupled ones from their equality polynomials.
    pub fn write_qpos(&self, q: &[f64], qpos: &mut [f64]) {
        for k in 0..self.ndof {
            qpos[self.qpos_adr[k]] = q[k];
        }
        for chain in &self.chains {
            for joint in &chain.joints[..chain.njoints] {
                let rel = match joint.source {
                    Some(s) => poly_eval(&joint.poly, q[s] - self.qpos0[s]).0,
                    None => joint.poly[0],
                };
                qpos[joint.qpos_adr] = joint.qpos0 + rel;
            }
        }
    }
}
