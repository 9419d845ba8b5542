//! Analytic two-link inverse kinematics for arms (shoulder-elbow-wrist) and legs
//! (hip-knee-ankle). The elbow/knee lies in the plane of the limb axis and a pole
//! direction; the end segment's world orientation is met exactly, with forearm twist
//! (pronation/supination) carried by the forearm rather than the wrist.
//!
//! Segment frames follow the skeleton's rest pose: upper arm and forearm along ±y (left
//! +y, right -y) with the elbow hinge on z in the T-pose; thigh and shin along -z with
//! the knee hinge on y.

use super::skeleton::from_axes;
use nalgebra::{UnitQuaternion, Vector3};

/// Solved local rotations of a limb chain; `reached` is false when the target was out
/// of reach and the end stopped short of it.
#[derive(Debug, Clone, Copy)]
pub struct LimbSolution {
    pub local: [UnitQuaternion<f64>; 3],
    pub reached: bool,
}

/// Reach fraction the chain never exceeds (keeps the middle joint bent and the solution
/// well conditioned).
pub const MAX_STRETCH: f64 = 0.9995;

fn two_link(
    l1: f64,
    l2: f64,
    d: Vector3<f64>,
    pole: Vector3<f64>,
    fallback_pole: Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>, bool) {
    let dist = d.norm().max(1e-9);
    let u = d / dist;
    let max = MAX_STRETCH * (l1 + l2);
    let min = (l1 - l2).abs() + 1e-4;
    let dc = dist.clamp(min, max);
    let reached = dist <= max + 1e-12 && dist >= min;
    let mut w = pole - u * pole.dot(&u);
    if w.norm() < 1e-6 {
        w = fallback_pole - u * fallback_pole.dot(&u);
    }
    let w = w.normalize();
    let a = (l1 * l1 + dc * dc - l2 * l2) / (2.0 * dc);
    let b = (l1 * l1 - a * a).max(0.0).sqrt();
    let mid = u * a + w * b;
    (mid, u * dc, w, reached)
}

/// Arm: `side` +1 left, -1 right. Positions in world; `parent` is the collar's world
/// rotation; `hand_rot` the wanted world rotation of the hand joint.
#[allow(clippy::too_many_arguments)]
pub fn arm_ik(
    shoulder: Vector3<f64>,
    parent: &UnitQuaternion<f64>,
    wrist: Vector3<f64>,
    hand_rot: &UnitQuaternion<f64>,
    l_upper: f64,
    l_fore: f64,
    side: f64,
    pole: Vector3<f64>,
) -> LimbSolution {
    let (elbow, end, w, reached) = two_link(l_upper, l_fore, wrist - shoulder, pole, Vector3::new(-1.0, 0.0, 0.0));
    let u = end.normalize();
    let d1 = elbow / l_upper;
    let d2 = (end - elbow) / l_fore;
    let z = u.cross(&w).normalize() * side;
    let y1 = d1 * side;
    let y2 = d2 * side;
    let r_upper = from_axes(y1.cross(&z), y1, z);
    let r_fore0 = from_axes(y2.cross(&z), y2, z);
    let rel = r_fore0.inverse() * hand_rot;
    let twist = {
        let q = rel.quaternion();
        let n = (q.w * q.w + q.j * q.j).sqrt();
        if n < 1e-9 {
            UnitQuaternion::identity()
        } else {
            UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(q.w / n, 0.0, q.j / n, 0.0))
        }
    };
    let r_fore = r_fore0 * twist;
    LimbSolution { local: [parent.inverse() * r_upper, r_upper.inverse() * r_fore, twist.inverse() * rel], reached }
}

/// Leg: hip and ankle positions in world, `parent` the pelvis world rotation, `foot_rot`
/// the wanted world rotation of the foot, `forward` the knee direction.
pub fn leg_ik(
    hip: Vector3<f64>,
    parent: &UnitQuaternion<f64>,
    ankle: Vector3<f64>,
    foot_rot: &UnitQuaternion<f64>,
    l_thigh: f64,
    l_shin: f64,
    forward: Vector3<f64>,
) -> LimbSolution {
    let (knee, end, w, reached) = two_link(l_thigh, l_shin, ankle - hip, forward, Vector3::new(1.0, 0.0, 0.0));
    let u = end.normalize();
    let d1 = knee / l_thigh;
    let d2 = (end - knee) / l_shin;
    let y = w.cross(&u).normalize();
    let r_thigh = from_axes(y.cross(&(-d1)), y, -d1);
    let r_shin = from_axes(y.cross(&(-d2)), y, -d2);
    LimbSolution { local: [parent.inverse() * r_thigh, r_thigh.inverse() * r_shin, r_shin.inverse() * foot_rot], reached }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain(
        parent: &UnitQuaternion<f64>,
        start: Vector3<f64>,
        s: &LimbSolution,
        off1: Vector3<f64>,
        off2: Vector3<f64>,
    ) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let r1 = parent * s.local[0];
        let p1 = start + r1 * off1;
        let r2 = r1 * s.local[1];
        let p2 = p1 + r2 * off2;
        (p2, r2 * s.local[2])
    }

    #[test]
    fn arms_reach_position_and_orientation_exactly() {
        let parent = UnitQuaternion::from_euler_angles(0.1, 0.2, -0.3);
        for side in [1.0, -1.0] {
            for (k, target) in
                [Vector3::new(0.3, 0.1 * side, -0.2), Vector3::new(0.1, 0.4 * side, 0.3), Vector3::new(0.35, -0.1 * side, 0.05)]
                    .into_iter()
                    .enumerate()
            {
                let rot = UnitQuaternion::from_euler_angles(0.3 * k as f64, -0.4, 0.9 * side);
                let s = arm_ik(Vector3::zeros(), &parent, target, &rot, 0.3, 0.25, side, Vector3::new(-0.6, 0.35 * side, -0.7));
                assert!(s.reached);
                let (p, r) = chain(&parent, Vector3::zeros(), &s, Vector3::new(0.0, 0.3 * side, 0.0), Vector3::new(0.0, 0.25 * side, 0.0));
                assert!((p - target).norm() < 1e-9, "side {side} target {k}: {p:?}");
                assert!(r.angle_to(&rot) < 1e-9);
                // The elbow only bends on its hinge (z), then the forearm twists about its
                // own axis: the forearm axis stays in the upper arm's x-y plane.
                let fore_axis = s.local[1] * Vector3::y();
                assert!(fore_axis.z.abs() < 1e-9, "elbow bends about its hinge only: {fore_axis:?}");
            }
        }
    }

    #[test]
    fn legs_reach_and_bend_knees_forward() {
        let parent = UnitQuaternion::from_euler_angles(0.0, 0.05, 0.4);
        let foot = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4);
        let fwd = foot * Vector3::x();
        let target = Vector3::new(0.1, 0.05, -0.82);
        let s = leg_ik(Vector3::zeros(), &parent, target, &foot, 0.43, 0.43, fwd);
        let (p, r) = chain(&parent, Vector3::zeros(), &s, Vector3::new(0.0, 0.0, -0.43), Vector3::new(0.0, 0.0, -0.43));
        assert!((p - target).norm() < 1e-9);
        assert!(r.angle_to(&foot) < 1e-9);
        let knee = parent * s.local[0] * Vector3::new(0.0, 0.0, -0.43);
        let mid = target * 0.5;
        assert!((knee - mid).dot(&fwd) > 0.05, "knee in front of the hip-ankle line");
        // Knee flexion is a pure rotation about the shin's y axis, positive.
        let (axis, angle) = s.local[1].axis_angle().unwrap();
        assert!(axis.y > 0.999 && angle > 0.1);
    }
}
