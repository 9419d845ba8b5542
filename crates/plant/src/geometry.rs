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

/// The robot's task-space state after a control step.
#[derive(Debug, Clone, Copy)]
pub struct RobotGeometry {
    pub root_pos: V3,
    pub root_rot: Mat3,
    pub wrist_pos: [V3; 2],
    pub wrist_rot: [Mat3; 2],
    /// [hand][finger], hand 0 = left.
    pub tips: [[V3; 5]; 2],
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
            tips: [sites.tips[0].map(|s| sim.site_pos(s)), sites.tips[1].map(|s| sim.site_pos(s))],
            distal: sites.distal().map(|s| sim.site_pos(s)),
        }
    }
}
