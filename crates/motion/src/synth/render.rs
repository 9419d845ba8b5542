//! Plan -> joint-space frames: per frame the pelvis rides the gait, the spine and neck
//! follow the body tracks, arms reach their goals by arm IK, legs reach the planned
//! ankles by leg IK, and the finger poses become local rotations.

use super::arms::BodyContext;
use super::gait::{pelvis_pose, PelvisShape};
use super::hand::mirror_rotation;
use super::limb_ik::{arm_ik, leg_ik};
use super::skeleton::{axis_angle, from_axes, Pose, Skeleton};
use super::smooth::ease;
use super::stage::{Stage, LEG_REACH, SIDES};
use nalgebra::{UnitQuaternion, Vector3};

/// Frames and per-frame foot contact labels.
pub struct Rendered {
    pub poses: Vec<Pose>,
    /// Per frame, per foot (left, right): planted.
    pub planted: Vec<[bool; 2]>,
    /// Frames where an arm goal was out of reach.
    pub unreached_arm_frames: usize,
}

pub fn render(st: &Stage, skel: &Skeleton, fps: f64, n_frames: usize) -> Rendered {
    let s = st.subject;
    let ids = &skel.ids;
    let hip_offsets = [0, 1].map(|f| skel.joints[ids.leg[f][0]].offset);
    let reach = LEG_REACH * s.leg_length();
    let mut pose = skel.rest_pose();
    let mut world = skel.new_world();
    let mut poses = Vec::with_capacity(n_frames);
    let mut planted = Vec::with_capacity(n_frames);
    let mut unreached = 0;
    let tr = &st.tracks;
    let hang = [0, 1].map(|side| Vector3::new(0.03 * st.k, SIDES[side] * 0.05 * st.k, -0.975 * s.arm_length()));
    let hang_rot = [from_axes(Vector3::x(), -Vector3::z(), Vector3::y()), from_axes(Vector3::x(), Vector3::z(), -Vector3::y())];
    for i in 0..n_frames {
        let t = i as f64 / fps;
        let lean = tr.lean.eval(t);
        let shape = PelvisShape {
            shift_forward: tr.shift_forward.eval(t),
            shift_left: tr.shift_left.eval(t),
            squat: tr.squat.eval(t),
            pitch: 0.04 + 0.4 * lean,
            roll: 0.0,
            yaw: tr.pelvis_yaw.eval(t),
        };
        let (pelvis, pelvis_rot, feet) = pelvis_pose(&st.gait, t, &shape, &hip_offsets, st.stand_height, reach);
        pose.root = pelvis;
        pose.local[ids.hips] = pelvis_rot;
        // Spine: lean forward, twist and side bend shared over three joints; breathing.
        let breath = 0.012 * (2.0 * std::f64::consts::PI * 0.23 * t).sin();
        let spine_pitch = 0.6 * lean - 0.04 + breath;
        let (twist, side) = (tr.twist.eval(t), tr.side_bend.eval(t));
        for (k, &j) in ids.spine.iter().enumerate() {
            let w = [0.3, 0.3, 0.4][k];
            pose.local[j] = UnitQuaternion::from_euler_angles(side * w, spine_pitch * w, twist * w);
        }
        // Head keeps its own aim: compensate the trunk's pitch and twist.
        let trunk_pitch = shape.pitch + spine_pitch;
        let head_pitch = -tr.head_pitch.eval(t) - trunk_pitch;
        let head_yaw = tr.head_yaw.eval(t) - twist - shape.yaw;
        for (k, &j) in ids.neck.iter().enumerate() {
            let w = [0.35, 0.3, 0.35][k];
            pose.local[j] = UnitQuaternion::from_euler_angles(0.0, head_pitch * w, head_yaw * w);
        }
        for side in 0..2 {
            pose.local[ids.arm[side][0]] = UnitQuaternion::identity();
        }
        skel.fk(&pose, &mut world);
        let chest = ids.spine[2];
        let heading = UnitQuaternion::from_euler_angles(0.0, 0.0, st.gait.path.at(t).1);
        // Arm swing follows the opposite leg: how far the other foot is ahead.
        let fwd = heading * Vector3::x();
        let ahead = (feet[1].ankle - feet[0].ankle).dot(&fwd);
        for side in 0..2 {
            let sgn = SIDES[side];
            let [collar, upper, fore, hand] = ids.arm[side];
            let swing = (0.55 * ahead * sgn).clamp(-0.45, 0.45);
            let ctx = BodyContext {
                chest_pos: world.pos[chest],
                chest_rot: world.rot[chest],
                shoulder: world.pos[upper],
                heading,
                swing,
                hang: hang[side],
                hang_rot: hang_rot[side],
            };
            let (wrist, hand_rot, fingers) = st.arms[side].resolve(t, &ctx);
            // Raise the shoulder girdle for high reaches.
            let h = (wrist.z - world.pos[upper].z) / s.arm_length();
            let elev = 0.25 * ease(h + 0.2);
            let collar_local = axis_angle(&Vector3::x(), sgn * elev);
            pose.local[collar] = collar_local;
            let collar_rot = world.rot[chest] * collar_local;
            let shoulder = world.pos[collar] + collar_rot * skel.joints[upper].offset;
            let pole = heading * Vector3::new(-0.6, 0.35 * sgn, -0.7);
            let sol = arm_ik(shoulder, &collar_rot, wrist, &hand_rot, s.upper_arm, s.forearm, sgn, pole);
            if !sol.reached {
                unreached += 1;
            }
            pose.local[upper] = sol.local[0];
            pose.local[fore] = sol.local[1];
            pose.local[hand] = sol.local[2];
            for f in 0..5 {
                let r = st.hand.finger_rotations(&fingers, f);
                for k in 0..3 {
                    pose.local[ids.fingers[side][f][k]] = if side == 0 { r[k] } else { mirror_rotation(&r[k]) };
                }
            }
        }
        for f in 0..2 {
            let [thigh, shin, foot, toe] = ids.leg[f];
            let hip = pelvis + pelvis_rot * hip_offsets[f];
            let foot_rot = UnitQuaternion::from_euler_angles(0.0, 0.0, feet[f].yaw);
            let knee_dir = foot_rot * Vector3::new(1.0, 0.1 * SIDES[f], 0.0);
            let sol = leg_ik(hip, &pelvis_rot, feet[f].ankle, &foot_rot, s.thigh, s.shin, knee_dir);
            pose.local[thigh] = sol.local[0];
            pose.local[shin] = sol.local[1];
            pose.local[foot] = sol.local[2];
            pose.local[toe] = UnitQuaternion::identity();
        }
        planted.push([feet[0].planted, feet[1].planted]);
        poses.push(pose.clone());
    }
    Rendered { poses, planted, unreached_arm_frames: unreached }
}
