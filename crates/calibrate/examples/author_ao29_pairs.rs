//! Authoring tool for `assets/calibration/ao29_pairs.json`:
//! `cargo run --release -p bodyhand-calibrate --example author_ao29_pairs`.
//!
//! The human side poses the synthesizer's parametric subject (seeded, about 1.75 m) by
//! joint rotations; the robot side is joint angles chosen by hand for ao29 to match
//! each pose (check them with `bodyhand calibrate --render DIR`). Both face +X in one
//! world frame; each side stands on z = 0.

use bodyhand_calibrate::{PairSet, PosePair, RobotPose};
use bodyhand_motion::synth::skeleton::{axis_angle, Skeleton};
use bodyhand_motion::synth::subject::SubjectParams;
use bodyhand_robot::Robot;
use nalgebra::{UnitQuaternion, Vector3};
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

struct HumanPose<'a> {
    skel: &'a Skeleton,
    local: Vec<Rot>,
}

impl<'a> HumanPose<'a> {
    fn new(skel: &'a Skeleton) -> Self {
        HumanPose { skel, local: vec![Rot::identity(); skel.joints.len()] }
    }
    fn set(mut self, j: usize, r: Rot) -> Self {
        self.local[j] = r;
        self
    }
    /// Canonical frame with the feet put back on the floor.
    fn frame(&self) -> bodyhand_motion::canonical::HumanFrame {
        let mut pose = self.skel.rest_pose();
        pose.local = self.local.clone();
        let mut w = self.skel.new_world();
        self.skel.fk(&pose, &mut w);
        let mut rest = self.skel.new_world();
        self.skel.fk(&self.skel.rest_pose(), &mut rest);
        let ank = |w: &bodyhand_motion::synth::skeleton::World| {
            let ids = &self.skel.ids;
            w.pos[ids.leg[0][2]].z.min(w.pos[ids.leg[1][2]].z)
        };
        pose.root.z += ank(&rest) - ank(&w);
        self.skel.fk(&pose, &mut w);
        self.skel.canonical(&w)
    }
}

fn robot_pose(robot: &Robot, joints: &[(&str, f64)], root_pitch_deg: f64) -> RobotPose {
    let joints: BTreeMap<String, f64> = joints.iter().map(|(k, v)| (k.to_string(), *v)).collect();
    let q = rx(0.0) * ry(root_pitch_deg);
    let mut pose = RobotPose { root_pos: [0.0, 0.0, 1.0], root_quat: [q.w, q.i, q.j, q.k], joints };
    // stand the robot on its soles
    let qpos = pose.qpos(robot).expect("authored joint names are valid");
    let mut d = robot.make_data();
    d.qpos_mut().copy_from_slice(&qpos);
    d.kinematics();
    let m = &robot.model;
    let lowest = (0..m.ffi().nsite as usize)
        .filter(|&s| m.id_to_name(bodyhand_robot::mujoco_rs::wrappers::mj_model::MjtObjBase::mjOBJ_SITE, s).is_some_and(|n| n.contains("_foot_")))
        .map(|s| d.site_xpos()[s][2])
        .fold(f64::INFINITY, f64::min);
    pose.root_pos[2] -= lowest;
    pose
}

fn main() {
    let robot = Robot::load("assets/robots/ao29/ao29.toml").expect("run from the repository root");
    // the subject: the seeded draw closest to 1.75 m
    let subject = (0..200u64)
        .map(|s| SubjectParams::sample(&mut rand_chacha::ChaCha8Rng::seed_from_u64(s)))
        .min_by(|a, b| (a.height - 1.75).abs().total_cmp(&(b.height - 1.75).abs()))
        .expect("non-empty");
    let skel = subject.skeleton();
    let ids = skel.ids.clone();
    let (ua, fa) = ([ids.arm[0][1], ids.arm[1][1]], [ids.arm[0][2], ids.arm[1][2]]);
    let (thigh, shin, foot) = ([ids.leg[0][0], ids.leg[1][0]], [ids.leg[0][1], ids.leg[1][1]], [ids.leg[0][2], ids.leg[1][2]]);
    let hand = [ids.arm[0][3], ids.arm[1][3]];
    let hips = ids.hips;
    let (spine, neck) = (ids.spine[0], ids.neck[0]);
    let h = || HumanPose::new(&skel);
    let pi = std::f64::consts::PI;
    let mut poses = Vec::new();
    poses.push(("t-pose", h().frame(), robot_pose(&robot, &[("l_shoulder_roll", pi / 2.0), ("r_shoulder_roll", -pi / 2.0), ("l_elbow", 0.0), ("r_elbow", 0.0)], 0.0)));
    poses.push((
        "a-pose",
        h().set(ua[0], rx(-45.0)).set(ua[1], rx(45.0)).frame(),
        robot_pose(&robot, &[("l_shoulder_roll", pi / 4.0), ("r_shoulder_roll", -pi / 4.0), ("l_elbow", 0.0), ("r_elbow", 0.0)], 0.0),
    ));
    poses.push((
        "arms-forward",
        h().set(ua[0], rz(-90.0)).set(ua[1], rz(90.0)).frame(),
        robot_pose(&robot, &[("l_shoulder_pitch", -pi / 2.0), ("r_shoulder_pitch", -pi / 2.0), ("l_shoulder_yaw", -pi / 2.0), ("r_shoulder_yaw", pi / 2.0), ("l_elbow", 0.0), ("r_elbow", 0.0)], 0.0),
    ));
    poses.push((
        "arms-up",
        h().set(ua[0], rx(70.0)).set(ua[1], rx(-70.0)).frame(),
        robot_pose(&robot, &[("l_shoulder_roll", 2.8), ("r_shoulder_roll", -2.8), ("l_elbow", 0.0), ("r_elbow", 0.0)], 0.0),
    ));
    poses.push((
        "squat",
        // pelvis pitched 20 deg forward, thighs 95 deg forward of vertical, feet flat
        h().set(hips, ry(20.0)).set(thigh[0], rx(12.0) * ry(-115.0)).set(thigh[1], rx(-12.0) * ry(-115.0)).set(shin[0], ry(110.0)).set(shin[1], ry(110.0))
            .set(foot[0], ry(-15.0)).set(foot[1], ry(-15.0)).set(ua[0], rz(-90.0)).set(ua[1], rz(90.0)).set(neck, ry(-20.0)).frame(),
        robot_pose(
            &robot,
            &[
                ("l_hip_pitch", -1.65), ("r_hip_pitch", -1.65), ("l_hip_roll", 0.2), ("r_hip_roll", -0.2), ("l_knee", 2.1), ("r_knee", 2.1),
                ("l_ankle_pitch", -0.8), ("r_ankle_pitch", -0.8), ("l_shoulder_pitch", -pi / 2.0), ("r_shoulder_pitch", -pi / 2.0),
                ("l_shoulder_yaw", -pi / 2.0), ("r_shoulder_yaw", pi / 2.0), ("l_elbow", 0.0), ("r_elbow", 0.0), ("head_pitch", -0.35),
            ],
            20.0,
        ),
    ));
    poses.push((
        "hands-together",
        // palms together in front of the chest
        h().set(ua[0], rz(-72.9) * rx(-32.3)).set(ua[1], rz(72.9) * rx(32.3)).set(fa[0], rz(-73.3)).set(fa[1], rz(73.3))
            .set(hand[0], rx(79.5)).set(hand[1], rx(-79.5)).set(neck, ry(25.0)).frame(),
        robot_pose(
            &robot,
            &[
                ("l_shoulder_pitch", -1.005), ("r_shoulder_pitch", -1.005), ("l_shoulder_roll", 0.113), ("r_shoulder_roll", -0.113),
                ("l_shoulder_yaw", -1.448), ("r_shoulder_yaw", 1.448), ("l_elbow", 1.035), ("r_elbow", 1.035),
                ("l_wrist_yaw", -0.196), ("r_wrist_yaw", 0.196), ("l_wrist_pitch", -1.4), ("r_wrist_pitch", -1.4),
                ("l_wrist_roll", 0.175), ("r_wrist_roll", -0.175), ("head_pitch", 0.45),
            ],
            0.0,
        ),
    ));
    poses.push((
        "side-reach",
        // left arm out and up, right arm hanging, a side step and a 15 deg lean to the left
        // (arm rotations compensate the lean, so the arms' world directions stay put)
        h().set(spine, rx(-15.0)).set(ua[0], rx(35.0)).set(ua[1], rx(103.0)).set(thigh[0], rx(20.0)).set(thigh[1], rx(5.0)).frame(),
        robot_pose(&robot, &[("l_shoulder_roll", 1.95), ("l_elbow", 0.0), ("l_hip_roll", 0.35), ("r_hip_roll", 0.08), ("r_shoulder_roll", -0.03), ("r_elbow", 0.0)], 0.0),
    ));
    let set = PairSet {
        robot: robot.name.clone(),
        subject_height: subject.height,
        poses: poses.into_iter().map(|(n, human, robot)| PosePair { name: n.into(), human, robot }).collect(),
    };
    let path = std::path::Path::new("assets/calibration/ao29_pairs.json");
    bodyhand_fileio::write_json_atomic(path, &set).expect("write pairs");
    eprintln!("wrote {} ({} poses, subject {:.3} m)", path.display(), set.poses.len(), subject.height);
}
