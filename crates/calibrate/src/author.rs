//! Authoring the paired poses for any robot (`bodyhand calibrate author`).
//!
//! In: a robot. Out: a [`PairSet`] of seven pairs. The human side is the canonical pose
//! set (the synthesizer's parametric subject closest to 1.75 m, posed by joint
//! rotations: T-pose, A-pose, arms forward, arms up, squat, hands together, side
//! reach). The robot side is fitted to each human pose by limb directions: for every
//! limb (effector chain to a wrist or an ankle) the robot's upper and lower segment
//! directions — limb root → middle body → effector — are matched to the human's
//! shoulder → elbow → wrist (hip → knee → ankle), the trunk direction root → head to
//! pelvis → head, and the effector orientations to the human joints' rotations from
//! the T-pose (feet stay flat, palms turn with the human's). The body joints are solved
//! by bounded Levenberg-Marquardt within their limits, from several starts (the home
//! pose and the poses already fitted), and the robot is then stood on its soles: the
//! lowest collision point of its ground-contact effectors' bodies goes to z = 0.
//!
//! The robot's limb points come from the kinematic tree: a limb's root is the first
//! body below the body where the left and right chains meet, its middle the anchor of
//! the chain joint whose motion changes the limb's length the most (the elbow, the knee).

use crate::error::AuthorError;
use crate::pairs::{PairSet, PosePair, RobotPose};
use crate::rotation::{mat_from_mj, mat_to_quat, quat_to_mat};
use bodyhand_motion::canonical::{body_joint_index, HumanFrame};
use bodyhand_motion::synth::skeleton::{axis_angle, Skeleton, World};
use bodyhand_motion::synth::subject::SubjectParams;
use bodyhand_robot::geometry::{lowest_z, subtree_collision_geoms};
use bodyhand_robot::Robot;
use nalgebra::{DMatrix, DVector, Matrix3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use std::collections::BTreeMap;

type Rot = UnitQuaternion<f64>;

fn rx(a: f64) -> Rot {
    axis_angle(&Vector3::x(), a.to_radians())
}
fn ry(a: f64) -> Rot {
    axis_angle(&Vector3::y(), a.to_radians())
}
fn rz(a: f64) -> Rot {
    axis_angle(&Vector3::z(), a.to_radians())
}

/// The canonical human subject: the seeded draw closest to 1.75 m.
fn subject() -> SubjectParams {
    (0..200u64)
        .map(|s| SubjectParams::sample(&mut rand_chacha::ChaCha8Rng::seed_from_u64(s)))
        .min_by(|a, b| (a.height - 1.75).abs().total_cmp(&(b.height - 1.75).abs()))
        .expect("non-empty")
}

/// Canonical frame of `skel` posed by `local` rotations, feet put back on the floor.
fn posed(skel: &Skeleton, local: &[(usize, Rot)]) -> HumanFrame {
    let mut pose = skel.rest_pose();
    for &(j, r) in local {
        pose.local[j] = r;
    }
    let mut w = skel.new_world();
    let mut rest = skel.new_world();
    skel.fk(&skel.rest_pose(), &mut rest);
    skel.fk(&pose, &mut w);
    let ank = |w: &World| w.pos[skel.ids.leg[0][2]].z.min(w.pos[skel.ids.leg[1][2]].z);
    pose.root.z += ank(&rest) - ank(&w);
    skel.fk(&pose, &mut w);
    skel.canonical(&w)
}

/// The seven canonical human poses (name, frame) and the subject's height (m).
pub fn canonical_human_poses() -> (f64, Vec<(&'static str, HumanFrame)>) {
    let subject = subject();
    let skel = subject.skeleton();
    let ids = skel.ids.clone();
    let (ua, fa) = ([ids.arm[0][1], ids.arm[1][1]], [ids.arm[0][2], ids.arm[1][2]]);
    let (thigh, shin, foot) = ([ids.leg[0][0], ids.leg[1][0]], [ids.leg[0][1], ids.leg[1][1]], [ids.leg[0][2], ids.leg[1][2]]);
    let hand = [ids.arm[0][3], ids.arm[1][3]];
    let (hips, spine, neck) = (ids.hips, ids.spine[0], ids.neck[0]);
    let poses = vec![
        ("t-pose", posed(&skel, &[])),
        ("a-pose", posed(&skel, &[(ua[0], rx(-45.0)), (ua[1], rx(45.0))])),
        ("arms-forward", posed(&skel, &[(ua[0], rz(-90.0)), (ua[1], rz(90.0))])),
        ("arms-up", posed(&skel, &[(ua[0], rx(70.0)), (ua[1], rx(-70.0))])),
        (
            // pelvis pitched 20 deg forward, thighs 95 deg forward of vertical, feet flat
            "squat",
            posed(
                &skel,
                &[
                    (hips, ry(20.0)),
                    (thigh[0], rx(12.0) * ry(-115.0)),
                    (thigh[1], rx(-12.0) * ry(-115.0)),
                    (shin[0], ry(110.0)),
                    (shin[1], ry(110.0)),
                    (foot[0], ry(-15.0)),
                    (foot[1], ry(-15.0)),
                    (ua[0], rz(-90.0)),
                    (ua[1], rz(90.0)),
                    (neck, ry(-20.0)),
                ],
            ),
        ),
        (
            // palms together in front of the chest
            "hands-together",
            posed(
                &skel,
                &[
                    (ua[0], rz(-72.9) * rx(-32.3)),
                    (ua[1], rz(72.9) * rx(32.3)),
                    (fa[0], rz(-73.3)),
                    (fa[1], rz(73.3)),
                    (hand[0], rx(79.5)),
                    (hand[1], rx(-79.5)),
                    (neck, ry(25.0)),
                ],
            ),
        ),
        (
            // left arm out and up, right arm hanging, a side step and a 15 deg lean left
            "side-reach",
            posed(&skel, &[(spine, rx(-15.0)), (ua[0], rx(35.0)), (ua[1], rx(103.0)), (thigh[0], rx(20.0)), (thigh[1], rx(5.0))]),
        ),
    ];
    (subject.height, poses)
}

/// A robot limb resolved against the tree, with its human counterpart.
#[derive(Debug, Clone)]
struct Limb {
    effector: usize,
    root_body: usize,
    /// The joint whose motion changes the limb's length the most (the elbow, the knee).
    mid_joint: usize,
    human: [usize; 3],
}

/// How well one robot pose matches its human pose.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PoseFit {
    pub name: String,
    /// Angle between robot and human directions per limb segment (deg), by segment name.
    pub direction_err_deg: BTreeMap<String, f64>,
    /// Angle between the fitted and the wanted effector orientations (deg).
    pub orientation_err_deg: BTreeMap<String, f64>,
    /// Body joints that ended at a limit.
    pub at_limits: Vec<String>,
    /// Robot root height after standing it on its soles (m).
    pub root_height_m: f64,
}

struct Fitter<'a> {
    robot: &'a Robot,
    data: bodyhand_robot::mj::MjData<std::sync::Arc<bodyhand_robot::mj::MjModel>>,
    limbs: Vec<Limb>,
    root_eff: usize,
    head_eff: Option<usize>,
    human_head: usize,
    human_pelvis: usize,
    /// Effectors with an orientation target, and their robot T-pose rotations.
    oriented: Vec<(usize, usize, Matrix3<f64>)>,
    q_home: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

const ORIENTATION_WEIGHT: f64 = 0.3;
const REST_WEIGHT: f64 = 0.03;

fn ancestors(robot: &Robot, mut b: usize) -> Vec<usize> {
    let mut v = vec![b];
    while b != 0 {
        b = robot.model.body_parentid()[b] as usize;
        v.push(b);
    }
    v
}

/// The bodies from `end` up to (excluding) `top`, top-down.
fn chain(robot: &Robot, end: usize, top: usize) -> Vec<usize> {
    let mut c: Vec<usize> = ancestors(robot, end).into_iter().take_while(|&b| b != top).collect();
    c.reverse();
    c
}

impl<'a> Fitter<'a> {
    fn new(robot: &'a Robot) -> Result<Fitter<'a>, AuthorError> {
        let eff = |n: &str| robot.effectors.iter().position(|e| e.name == n);
        let human = |n: &str| body_joint_index(n).expect("canonical joint name");
        let root_eff = eff("root").ok_or_else(|| AuthorError::NoRoot { robot: robot.name.clone() })?;
        let mut data = robot.make_data();
        data.kinematics();
        let mut limbs = Vec::new();
        for (l, r, names) in [
            ("l_wrist", "r_wrist", [["l_shoulder", "l_elbow", "l_wrist"], ["r_shoulder", "r_elbow", "r_wrist"]]),
            ("l_ankle", "r_ankle", [["l_hip", "l_knee", "l_ankle"], ["r_hip", "r_knee", "r_ankle"]]),
        ] {
            let find = |hj: &str| robot.effectors.iter().position(|e| e.human_joint == hj);
            let (Some(el), Some(er)) = (find(l), find(r)) else {
                return Err(AuthorError::MissingLimb { robot: robot.name.clone(), left: l.to_string(), right: r.to_string() });
            };
            let (bl, br) = (robot.effectors[el].body_id, robot.effectors[er].body_id);
            let al = ancestors(robot, bl);
            let ar = ancestors(robot, br);
            let meet = *al.iter().find(|b| ar.contains(b)).expect("the world is common");
            for (e, names) in [(el, names[0]), (er, names[1])] {
                let c = chain(robot, robot.effectors[e].body_id, meet);
                if c.len() < 2 {
                    return Err(AuthorError::ShortLimb { effector: robot.effectors[e].name.clone() });
                }
                // the middle joint: the hinge that changes the limb's length the most
                let length = |d: &bodyhand_robot::mj::MjData<std::sync::Arc<bodyhand_robot::mj::MjModel>>| {
                    (Vector3::from(d.site_xpos()[robot.effectors[e].site_id]) - Vector3::from(d.xpos()[c[0]])).norm()
                };
                let l0 = length(&data);
                let mut best = (0.0, None);
                for &b in &c[1..] {
                    let adr = robot.model.body_jntadr()[b];
                    for j in (0..robot.model.body_jntnum()[b] as usize).map(|k| adr as usize + k) {
                        // across the joint's whole range (a straight knee's length changes
                        // only to second order, so a derivative would miss it)
                        let a = robot.model.jnt_qposadr()[j] as usize;
                        let [lo, hi] = if robot.model.jnt_limited()[j] { robot.model.jnt_range()[j] } else { [-1.5, 1.5] };
                        for v in [lo, hi] {
                            let mut probe = robot.make_data();
                            probe.qpos_mut()[a] = v;
                            probe.kinematics();
                            let change = (length(&probe) - l0).abs();
                            if change > best.0 {
                                best = (change, Some(j));
                            }
                        }
                    }
                }
                let Some(mid) = best.1 else {
                    return Err(AuthorError::NoLengthJoint { effector: robot.effectors[e].name.clone() });
                };
                limbs.push(Limb { effector: e, root_body: c[0], mid_joint: mid, human: names.map(human) });
            }
        }
        let head_eff = robot.effectors.iter().position(|e| e.human_joint == "head");
        let mut oriented = Vec::new();
        for (i, e) in robot.effectors.iter().enumerate() {
            if i == root_eff || e.orientation_weight <= 0.0 {
                continue;
            }
            if let Some(h) = body_joint_index(&e.human_joint) {
                oriented.push((i, h, mat_from_mj(&data.site_xmat()[e.site_id])));
            }
        }
        let q_home = robot.body_joints.iter().map(|j| j.default_pos).collect();
        Ok(Fitter {
            robot,
            data,
            limbs,
            root_eff,
            head_eff,
            human_head: human("head"),
            human_pelvis: human("pelvis"),
            oriented,
            q_home,
            lower: robot.body_joints.iter().map(|j| j.range[0]).collect(),
            upper: robot.body_joints.iter().map(|j| j.range[1]).collect(),
        })
    }

    fn set(&mut self, root_rot: &Matrix3<f64>, q: &[f64]) {
        let mut qpos = self.robot.default_qpos.clone();
        let a = self.robot.root_qpos_adr;
        qpos[a..a + 3].copy_from_slice(&[0.0, 0.0, 1.0]);
        qpos[a + 3..a + 7].copy_from_slice(&mat_to_quat(root_rot));
        for (j, v) in self.robot.body_joints.iter().zip(q) {
            qpos[j.qpos_adr] = *v;
        }
        self.data.qpos_mut().copy_from_slice(&qpos);
        self.data.kinematics();
    }

    fn dir(a: Vector3<f64>, b: Vector3<f64>) -> Vector3<f64> {
        let d = b - a;
        d / d.norm().max(1e-9)
    }

    /// Residuals of the robot at `q` against `human`; `with_orientation` adds the
    /// effector orientation terms.
    fn residuals(&mut self, human: &HumanFrame, root_rot: &Matrix3<f64>, q: &[f64], with_orientation: bool, out: &mut Vec<f64>) {
        self.set(root_rot, q);
        out.clear();
        let hp = |j: usize| Vector3::from(human.body_pos[j]);
        for l in &self.limbs {
            let p0 = Vector3::from(self.data.xpos()[l.root_body]);
            let p1 = Vector3::from(self.data.xanchor()[l.mid_joint]);
            let p2 = Vector3::from(self.data.site_xpos()[self.robot.effectors[l.effector].site_id]);
            let (h0, h1, h2) = (hp(l.human[0]), hp(l.human[1]), hp(l.human[2]));
            out.extend((Self::dir(p0, p1) - Self::dir(h0, h1)).iter());
            out.extend((Self::dir(p1, p2) - Self::dir(h1, h2)).iter());
        }
        if let Some(h) = self.head_eff {
            let pr = Vector3::from(self.data.site_xpos()[self.robot.effectors[self.root_eff].site_id]);
            let ph = Vector3::from(self.data.site_xpos()[self.robot.effectors[h].site_id]);
            out.extend((Self::dir(pr, ph) - Self::dir(hp(self.human_pelvis), hp(self.human_head))).iter());
        }
        if with_orientation {
            for &(e, hj, r_t) in &self.oriented {
                let want = quat_to_mat(human.body_quat[hj]) * r_t;
                let got = mat_from_mj(&self.data.site_xmat()[self.robot.effectors[e].site_id]);
                // the matrix difference grows with the angle up to 180 degrees (a
                // rotation-vector residual vanishes there and would trap the solve)
                let d = (got - want) * (ORIENTATION_WEIGHT / std::f64::consts::SQRT_2);
                out.extend(d.iter());
            }
        }
        for (k, v) in q.iter().enumerate() {
            out.push(REST_WEIGHT * (v - self.q_home[k]));
        }
    }

    /// Bounded Levenberg-Marquardt from `start`; returns (q, cost).
    fn solve(&mut self, human: &HumanFrame, root_rot: &Matrix3<f64>, start: &[f64], with_orientation: bool) -> (Vec<f64>, f64) {
        let n = start.len();
        let mut q: Vec<f64> = start.iter().enumerate().map(|(k, v)| v.clamp(self.lower[k], self.upper[k])).collect();
        let mut r = Vec::new();
        let mut r2 = Vec::new();
        self.residuals(human, root_rot, &q, with_orientation, &mut r);
        let mut cost: f64 = r.iter().map(|v| v * v).sum();
        let mut lambda = 1e-2;
        for _ in 0..200 {
            let m = r.len();
            let mut jac = DMatrix::zeros(m, n);
            let h = 1e-6;
            for k in 0..n {
                let mut qk = q.clone();
                // step inward at the upper limit
                let step = if qk[k] + h > self.upper[k] { -h } else { h };
                qk[k] += step;
                self.residuals(human, root_rot, &qk, with_orientation, &mut r2);
                for i in 0..m {
                    jac[(i, k)] = (r2[i] - r[i]) / step;
                }
            }
            let rv = DVector::from_column_slice(&r);
            let jtj = jac.transpose() * &jac;
            let jtr = jac.transpose() * rv;
            let mut improved = false;
            for _ in 0..8 {
                let mut a = jtj.clone();
                for k in 0..n {
                    a[(k, k)] += lambda * (jtj[(k, k)] + 1e-6);
                }
                let Some(delta) = a.lu().solve(&(-&jtr)) else { break };
                let trial: Vec<f64> = (0..n).map(|k| (q[k] + delta[k]).clamp(self.lower[k], self.upper[k])).collect();
                self.residuals(human, root_rot, &trial, with_orientation, &mut r2);
                let c2: f64 = r2.iter().map(|v| v * v).sum();
                if c2 < cost {
                    let gain = (cost - c2) / cost.max(1e-300);
                    q = trial;
                    cost = c2;
                    std::mem::swap(&mut r, &mut r2);
                    lambda = (lambda * 0.3).max(1e-7);
                    improved = gain > 1e-10;
                    break;
                }
                lambda *= 10.0;
            }
            if !improved {
                break;
            }
        }
        (q, cost)
    }
}

/// Fits the robot to the canonical human poses; the pairs and a report per pose.
pub fn author_pairs(robot: &Robot) -> Result<(PairSet, Vec<PoseFit>), AuthorError> {
    let (subject_height, poses) = canonical_human_poses();
    let mut fit = Fitter::new(robot)?;
    let feet: Vec<usize> = robot.foot_bodies().into_iter().flat_map(|b| subtree_collision_geoms(&robot.model, b)).collect();
    if feet.is_empty() {
        return Err(AuthorError::NoFeet { robot: robot.name.clone() });
    }
    let identity = Matrix3::identity();
    // The robot's T-pose fixes the effector orientations the other poses turn from.
    let t_human = &poses[0].1;
    let (t_q, _) = fit.solve(t_human, &identity, &fit.q_home.clone(), false);
    fit.set(&identity, &t_q);
    for o in fit.oriented.iter_mut() {
        o.2 = mat_from_mj(&fit.data.site_xmat()[robot.effectors[o.0].site_id]);
    }
    let mut solved: Vec<Vec<f64>> = vec![t_q];
    let mut pairs = Vec::new();
    let mut reports = Vec::new();
    for (k, (name, human)) in poses.iter().enumerate() {
        let root_rot = quat_to_mat(human.body_quat[fit.human_pelvis]);
        let mut starts = vec![fit.q_home.clone()];
        starts.extend(solved.iter().cloned());
        let mut best: Option<(Vec<f64>, f64)> = None;
        for s in &starts {
            let (q, c) = fit.solve(human, &root_rot, s, true);
            if best.as_ref().is_none_or(|b| c < b.1) {
                best = Some((q, c));
            }
        }
        let (q, _) = best.expect("at least one start");
        if k > 0 {
            solved.push(q.clone());
        }
        // stand on the soles
        fit.set(&root_rot, &q);
        let low = lowest_z(&robot.model, &fit.data, &feet);
        let root_z = 1.0 - low;
        // report
        let mut direction_err_deg = BTreeMap::new();
        let hp = |j: usize| Vector3::from(human.body_pos[j]);
        let ang = |a: Vector3<f64>, b: Vector3<f64>| a.dot(&b).clamp(-1.0, 1.0).acos().to_degrees();
        for l in &fit.limbs {
            let p0 = Vector3::from(fit.data.xpos()[l.root_body]);
            let p1 = Vector3::from(fit.data.xanchor()[l.mid_joint]);
            let p2 = Vector3::from(fit.data.site_xpos()[robot.effectors[l.effector].site_id]);
            let n = &robot.effectors[l.effector].name;
            direction_err_deg.insert(format!("{n}_upper"), ang(Fitter::dir(p0, p1), Fitter::dir(hp(l.human[0]), hp(l.human[1]))));
            direction_err_deg.insert(format!("{n}_lower"), ang(Fitter::dir(p1, p2), Fitter::dir(hp(l.human[1]), hp(l.human[2]))));
        }
        let mut orientation_err_deg = BTreeMap::new();
        for &(e, hj, r_t) in &fit.oriented {
            let want = quat_to_mat(human.body_quat[hj]) * r_t;
            let got = mat_from_mj(&fit.data.site_xmat()[robot.effectors[e].site_id]);
            orientation_err_deg
                .insert(robot.effectors[e].name.clone(), crate::rotation::rotation_angle(&(want.transpose() * got)).to_degrees());
        }
        let at_limits = robot
            .body_joints
            .iter()
            .zip(&q)
            .filter(|(j, v)| (**v - j.range[0]).abs() < 1e-6 || (**v - j.range[1]).abs() < 1e-6)
            .map(|(j, _)| j.name.clone())
            .collect();
        reports.push(PoseFit { name: name.to_string(), direction_err_deg, orientation_err_deg, at_limits, root_height_m: root_z });
        let joints: BTreeMap<String, f64> = robot.body_joints.iter().zip(&q).map(|(j, v)| (j.name.clone(), *v)).collect();
        pairs.push(PosePair {
            name: name.to_string(),
            human: human.clone(),
            robot: RobotPose { root_pos: [0.0, 0.0, root_z], root_quat: mat_to_quat(&root_rot), joints },
        });
    }
    Ok((PairSet { robot: robot.name.clone(), subject_height, poses: pairs }, reports))
}
