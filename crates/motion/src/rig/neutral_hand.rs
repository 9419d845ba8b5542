//! The neutral open hand used when a source has no finger joints: a relaxed flat hand
//! in the wrist frame, scaled by the subject's height. In the canonical T-pose (wrist
//! orientation identity) the left hand's fingers point along +Y, the thumb forward (+X)
//! and the palm down (-Z); the right hand is its reflection (y -> -y).

use crate::canonical::HandFrame;
use nalgebra::{UnitQuaternion, Vector3};

/// Left-hand keypoints (MANO order) in the wrist frame for a 1.75 m subject, metres:
/// hand length (wrist to middle tip) 0.19 m, about 0.108 of stature.
const LEFT_OPEN_HAND_175: [[f64; 3]; 21] = [
    [0.0, 0.0, 0.0],
    [0.025, 0.020, -0.010],
    [0.045, 0.045, -0.015],
    [0.060, 0.075, -0.015],
    [0.070, 0.100, -0.015],
    [0.025, 0.090, 0.0],
    [0.027, 0.130, 0.0],
    [0.028, 0.155, 0.0],
    [0.029, 0.175, 0.0],
    [0.005, 0.095, 0.0],
    [0.005, 0.140, 0.0],
    [0.005, 0.168, 0.0],
    [0.005, 0.190, 0.0],
    [-0.015, 0.090, 0.0],
    [-0.017, 0.130, 0.0],
    [-0.018, 0.156, 0.0],
    [-0.019, 0.176, 0.0],
    [-0.033, 0.080, 0.0],
    [-0.037, 0.110, 0.0],
    [-0.039, 0.130, 0.0],
    [-0.041, 0.148, 0.0],
];

/// The open hand at a wrist pose; `side` 0 = left, 1 = right.
pub fn neutral_open_hand(side: usize, wrist_pos: &Vector3<f64>, wrist_rot: &UnitQuaternion<f64>, subject_height: f64) -> HandFrame {
    let scale = subject_height / 1.75;
    let mut keypoints = [[0.0; 3]; 21];
    for (k, o) in LEFT_OPEN_HAND_175.iter().enumerate() {
        let y = if side == 0 { o[1] } else { -o[1] };
        let p = wrist_pos + wrist_rot * (Vector3::new(o[0], y, o[2]) * scale);
        keypoints[k] = [p.x, p.y, p.z];
    }
    let q = wrist_rot.quaternion();
    HandFrame { keypoints, wrist_quat: [q.w, q.i, q.j, q.k] }
}
