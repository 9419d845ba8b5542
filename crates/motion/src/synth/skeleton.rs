//! The synthetic human's skeleton in the project frame (metres, Z-up, X forward, Y left)
//! with every joint's rest rotation the identity, its forward kinematics, the canonical
//! frame it gives (design.md §3.1), and its export as a SOMA-rig [`Bvh`].
//!
//! Because the rest pose is the canonical T-pose, a joint's world rotation is directly
//! its canonical orientation.

use crate::bvh::{Bvh, BvhJoint, Channel};
use crate::canonical::{HandFrame, HumanFrame, BODY_JOINTS};
use crate::error::MotionError;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

#[derive(Debug, Clone)]
pub struct SkelJoint {
    pub name: String,
    pub parent: Option<usize>,
    pub offset: Vector3<f64>,
    pub end_site: Option<Vector3<f64>>,
}

/// Indices of the joints the synthesizer drives by name.
#[derive(Debug, Clone)]
pub struct JointIds {
    pub hips: usize,
    pub spine: [usize; 3],
    pub neck: [usize; 3],
    /// Per side (0 left, 1 right): collar, upper arm, forearm, hand.
    pub arm: [[usize; 4]; 2],
    /// Per side, per finger (thumb..little), per segment.
    pub fingers: [[[usize; 3]; 5]; 2],
    /// Per side: thigh, shin, foot, toe base.
    pub leg: [[usize; 4]; 2],
    /// Canonical body joint -> skeleton joint.
    pub canonical: [usize; 22],
}

#[derive(Debug, Clone)]
pub struct Skeleton {
    pub joints: Vec<SkelJoint>,
    pub ids: JointIds,
    /// Hips height in the rest pose (feet on z = 0).
    pub rest_root_height: f64,
}

/// One frame of joint-space motion: root translation and every joint's local rotation.
#[derive(Debug, Clone)]
pub struct Pose {
    pub root: Vector3<f64>,
    pub local: Vec<UnitQuaternion<f64>>,
}

/// World frames of every joint.
#[derive(Debug, Clone)]
pub struct World {
    pub pos: Vec<Vector3<f64>>,
    pub rot: Vec<UnitQuaternion<f64>>,
}

pub struct SkeletonBuilder {
    joints: Vec<SkelJoint>,
}

impl SkeletonBuilder {
    pub fn new() -> SkeletonBuilder {
        SkeletonBuilder { joints: Vec::new() }
    }

    pub fn joint(&mut self, name: &str, parent: Option<usize>, offset: Vector3<f64>) -> usize {
        self.joints.push(SkelJoint { name: name.to_string(), parent, offset, end_site: None });
        self.joints.len() - 1
    }

    pub fn end_site(&mut self, j: usize, offset: Vector3<f64>) {
        self.joints[j].end_site = Some(offset);
    }

    pub fn build(self, rest_root_height: f64) -> Skeleton {
        let joints = self.joints;
        let find = |n: &str| joints.iter().position(|j| j.name == n).unwrap_or_else(|| panic!("synth skeleton lacks {n}"));
        let sides = ["Left", "Right"];
        let arm = sides.map(|s| ["Shoulder", "Arm", "ForeArm", "Hand"].map(|p| find(&format!("{s}{p}"))));
        let leg = sides.map(|s| ["Leg", "Shin", "Foot", "ToeBase"].map(|p| find(&format!("{s}{p}"))));
        let fingers = sides.map(|s| super::hand::FINGER_NAMES.map(|f| [1, 2, 3].map(|k| find(&format!("{s}Hand{f}{k}")))));
        let canonical = BODY_JOINTS.map(|c| find(soma_name(c)));
        let ids = JointIds {
            hips: find("Hips"),
            spine: ["Spine1", "Spine2", "Chest"].map(find),
            neck: ["Neck1", "Neck2", "Head"].map(find),
            arm,
            fingers,
            leg,
            canonical,
        };
        Skeleton { joints, ids, rest_root_height }
    }
}

impl Default for SkeletonBuilder {
    fn default() -> Self {
        Self::new()
    }
}

/// The SOMA-rig joint that carries each canonical body joint.
pub fn soma_name(canonical: &str) -> &'static str {
    match canonical {
        "pelvis" => "Hips",
        "l_hip" => "LeftLeg",
        "r_hip" => "RightLeg",
        "spine1" => "Spine1",
        "l_knee" => "LeftShin",
        "r_knee" => "RightShin",
        "spine2" => "Spine2",
        "l_ankle" => "LeftFoot",
        "r_ankle" => "RightFoot",
        "spine3" => "Chest",
        "l_foot" => "LeftToeBase",
        "r_foot" => "RightToeBase",
        "neck" => "Neck1",
        "l_collar" => "LeftShoulder",
        "r_collar" => "RightShoulder",
        "head" => "Head",
        "l_shoulder" => "LeftArm",
        "r_shoulder" => "RightArm",
        "l_elbow" => "LeftForeArm",
        "r_elbow" => "RightForeArm",
        "l_wrist" => "LeftHand",
        "r_wrist" => "RightHand",
        other => panic!("not a canonical body joint: {other}"),
    }
}

impl Skeleton {
    pub fn rest_pose(&self) -> Pose {
        Pose { root: Vector3::new(0.0, 0.0, self.rest_root_height), local: vec![UnitQuaternion::identity(); self.joints.len()] }
    }

    pub fn new_world(&self) -> World {
        World { pos: vec![Vector3::zeros(); self.joints.len()], rot: vec![UnitQuaternion::identity(); self.joints.len()] }
    }

    /// Forward kinematics into `out` (no allocation).
    pub fn fk(&self, pose: &Pose, out: &mut World) {
        for (j, jt) in self.joints.iter().enumerate() {
            match jt.parent {
                None => {
                    out.pos[j] = pose.root;
                    out.rot[j] = pose.local[j];
                }
                Some(p) => {
                    out.pos[j] = out.pos[p] + out.rot[p] * jt.offset;
                    out.rot[j] = out.rot[p] * pose.local[j];
                }
            }
        }
    }

    pub fn end_site(&self, world: &World, j: usize) -> Vector3<f64> {
        world.pos[j] + world.rot[j] * self.joints[j].end_site.expect("joint has an end site")
    }

    /// The canonical frame of a posed skeleton.
    pub fn canonical(&self, world: &World) -> HumanFrame {
        let ids = &self.ids;
        let v = |p: &Vector3<f64>| [p.x, p.y, p.z];
        let q = |r: &UnitQuaternion<f64>| [r.w, r.i, r.j, r.k];
        let hand = |side: usize| {
            let mut kp = [[0.0; 3]; 21];
            kp[0] = v(&world.pos[ids.arm[side][3]]);
            for f in 0..5 {
                for k in 0..3 {
                    kp[1 + 4 * f + k] = v(&world.pos[ids.fingers[side][f][k]]);
                }
                kp[4 + 4 * f] = v(&self.end_site(world, ids.fingers[side][f][2]));
            }
            HandFrame { keypoints: kp, wrist_quat: q(&world.rot[ids.arm[side][3]]) }
        };
        HumanFrame {
            body_pos: ids.canonical.map(|j| v(&world.pos[j])),
            body_quat: ids.canonical.map(|j| q(&world.rot[j])),
            hands: [hand(0), hand(1)],
        }
    }
}

/// How the BVH file expresses lengths and axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BvhConvention {
    /// File units per metre (100 for centimetres).
    pub units_per_metre: f64,
    /// Y-up (X left, Y up, Z forward) instead of the project's Z-up.
    pub y_up: bool,
}

impl BvhConvention {
    /// Project frame -> file frame (a proper rotation, so joint rotations conjugate).
    fn axes(&self) -> Matrix3<f64> {
        if self.y_up {
            // file x = left (project y), file y = up (project z), file z = forward (project x)
            Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0)
        } else {
            Matrix3::identity()
        }
    }

    /// Rotation channel order, outermost first; the middle axis is the project's lateral
    /// (Y) axis, about which no synthesized joint turns near 90 degrees, so the Euler
    /// angles stay far from gimbal lock.
    fn rotation_order(&self) -> [Channel; 3] {
        if self.y_up {
            [Channel::Zrotation, Channel::Xrotation, Channel::Yrotation]
        } else {
            [Channel::Zrotation, Channel::Yrotation, Channel::Xrotation]
        }
    }
}

/// Intrinsic Euler angles (radians) for `R = R_a(α) R_b(β) R_c(γ)`, axes a, b, c distinct.
pub fn euler_from_matrix(r: &Matrix3<f64>, order: [usize; 3]) -> [f64; 3] {
    let [a, b, c] = order;
    // Parity of the axis permutation.
    let eps = if (b + 3 - a) % 3 == 1 { 1.0 } else { -1.0 };
    let sb = (eps * r[(a, c)]).clamp(-1.0, 1.0);
    let beta = sb.asin();
    if sb.abs() < 1.0 - 1e-12 {
        let alpha = (-eps * r[(b, c)]).atan2(r[(c, c)]);
        let gamma = (-eps * r[(a, b)]).atan2(r[(a, a)]);
        [alpha, beta, gamma]
    } else {
        // Gimbal lock: only α ± γ is defined; put it all in α.
        let alpha = (eps * r[(c, b)]).atan2(r[(b, b)]);
        [alpha, beta, 0.0]
    }
}

impl Skeleton {
    /// The clip as a SOMA-rig BVH: root with 6 channels, every other joint 3 rotation
    /// channels, End Sites at finger tips, head top and toe tips.
    pub fn to_bvh(&self, poses: &[Pose], fps: f64, conv: BvhConvention) -> Result<Bvh, MotionError> {
        let a = conv.axes();
        let k = conv.units_per_metre;
        let to_file = |v: &Vector3<f64>| {
            let w = a * v * k;
            [w.x, w.y, w.z]
        };
        let rot_order = conv.rotation_order();
        let order_idx = rot_order.map(|c| c.axis());
        let joints: Vec<BvhJoint> = self
            .joints
            .iter()
            .map(|j| {
                let mut ch = Vec::with_capacity(6);
                if j.parent.is_none() {
                    ch.extend([Channel::Xposition, Channel::Yposition, Channel::Zposition]);
                }
                ch.extend(rot_order);
                let offset = if j.parent.is_none() { [0.0; 3] } else { to_file(&j.offset) };
                let bj = BvhJoint::new(j.name.clone(), j.parent, offset, ch);
                match &j.end_site {
                    Some(e) => bj.with_end_site(to_file(e)),
                    None => bj,
                }
            })
            .collect();
        let nc = 3 * self.joints.len() + 3;
        let mut values = Vec::with_capacity(nc * poses.len());
        for p in poses {
            values.extend(to_file(&p.root));
            for q in &p.local {
                let m = a * q.to_rotation_matrix().matrix() * a.transpose();
                let e = euler_from_matrix(&m, order_idx);
                values.extend(e.map(f64::to_degrees));
            }
        }
        Bvh::new(joints, 1.0 / fps, values)
    }
}

/// Rotation about a unit axis.
pub fn axis_angle(axis: &Vector3<f64>, angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(*axis), angle)
}

/// Rotation whose columns are the given orthonormal axes.
pub fn from_axes(x: Vector3<f64>, y: Vector3<f64>, z: Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z])))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_round_trips_every_order() {
        let orders = [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];
        let q = UnitQuaternion::from_euler_angles(0.4, -1.1, 2.5);
        for o in orders {
            let m = *q.to_rotation_matrix().matrix();
            let e = euler_from_matrix(&m, o);
            let axis = |i: usize| [Vector3::x(), Vector3::y(), Vector3::z()][i];
            let r = axis_angle(&axis(o[0]), e[0]) * axis_angle(&axis(o[1]), e[1]) * axis_angle(&axis(o[2]), e[2]);
            assert!(r.angle_to(&q) < 1e-12, "order {o:?}");
        }
    }
}
