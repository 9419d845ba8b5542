//! Task-space geometry of the robot in the plant, read from MuJoCo after each control
//! step, and the small rotation helpers the metrics and rewards share.

use crate::reference::PlantSites;
use crate::sim::Sim;
use nalgebra::{Matrix3, Vector3};

pub type V3 = [f64; 3];
pub type Mat3 = Matrix3<f64>;

pub fn quat_to_mat(q: [f64; 4]) -> Mat3 {
    let u = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
    *u.to_rotation_matrix().matrix()
}

/// MuJoCo's row-major xmat.
pub fn mat_from_mj(x: &[f64; 9]) -> Mat3 {
    Matrix3::new(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8])
}

pub fn v(a: V3) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn norm(a: V3) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

pub fn dist(a: V3, b: V3) -> f64 {
    norm(sub(a, b))
}

/// Geodesic angle (rad) between two rotations on SO(3).
pub fn geodesic(a: &Mat3, b: &Mat3) -> f64 {
    let r = a.transpose() * b;
    ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0).acos()
}

/// Rotation about world Z that removes the heading of `r` (yaw of its X axis).
pub fn heading_inverse(r: &Mat3) -> Mat3 {
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    let (s, c) = yaw.sin_cos();
    Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Right wrist relative to the left wrist frame: (position in the left frame, rotation).
pub fn inter_wrist(p: &[V3; 2], r: &[Mat3; 2]) -> (Vector3<f64>, Mat3) {
    let rl_t = r[0].transpose();
    (rl_t * (v(p[1]) - v(p[0])), rl_t * r[1])
}

/// The fingertips a robot has, [hand][finger slot] (hand 0 = left; slots thumb, index,
/// middle, ring, little, as `bodyhand_robot::FINGER_NAMES`). The fingertip metrics, the
/// reward's fingertip terms and the critic's hand geometry run over these fingers only
/// (design.md §12.4); a hand-less robot has none, and those metrics are N/A.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FingerSet {
    pub has: [[bool; 5]; 2],
}

impl FingerSet {
    /// From fingertip sites by slot ([`bodyhand_robot::NO_SITE`] where a finger is missing).
    pub fn of_sites(tips: &[[usize; 5]; 2]) -> FingerSet {
        FingerSet { has: tips.map(|h| h.map(|s| s != bodyhand_robot::NO_SITE)) }
    }

    /// No fingertip at all (a hand-less robot).
    pub fn is_empty(&self) -> bool {
        !self.has.iter().flatten().any(|h| *h)
    }

    /// The finger slots both hands have, ascending: the inter-hand fingertip pairs.
    pub fn shared(&self) -> impl Iterator<Item = usize> + '_ {
        (0..5).filter(|&f| self.has[0][f] && self.has[1][f])
    }

    /// (hand, finger) of every within-hand thumb pair: each other finger of a hand that
    /// has a thumb, left hand first, fingers ascending.
    pub fn thumb_pairs(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        (0..2).flat_map(move |h| (1..5).filter(move |&f| self.has[h][0] && self.has[h][f]).map(move |f| (h, f)))
    }
}

/// The robot's task-space state after a control step.
#[derive(Debug, Clone, Copy)]
pub struct RobotGeometry {
    pub root_pos: V3,
    pub root_rot: Mat3,
    pub wrist_pos: [V3; 2],
    pub wrist_rot: [Mat3; 2],
    /// [hand][finger], hand 0 = left; zero where the robot has no such finger.
    pub tips: [[V3; 5]; 2],
    /// Which `tips` the robot has.
    pub fingers: FingerSet,
    /// Head, left wrist, right wrist, left ankle, right ankle.
    pub distal: [V3; 5],
}

impl RobotGeometry {
    /// Reads the geometry from the current kinematics (call after `mj_kinematics`).
    pub fn read(sim: &Sim, sites: &PlantSites, root_qpos_adr: usize) -> RobotGeometry {
        let q = sim.qpos();
        let a = root_qpos_adr;
        RobotGeometry {
            root_pos: [q[a], q[a + 1], q[a + 2]],
            root_rot: quat_to_mat([q[a + 3], q[a + 4], q[a + 5], q[a + 6]]),
            wrist_pos: [sim.site_pos(sites.left_wrist), sim.site_pos(sites.right_wrist)],
            wrist_rot: [mat_from_mj(&sim.site_mat(sites.left_wrist)), mat_from_mj(&sim.site_mat(sites.right_wrist))],
            tips: sites.tips.map(|h| h.map(|s| if s == bodyhand_robot::NO_SITE { [0.0; 3] } else { sim.site_pos(s) })),
            fingers: sites.fingers,
            distal: sites.distal().map(|s| sim.site_pos(s)),
        }
    }
}
