//! Body IK on reachable targets: converges, holds joint limits.

use bodyhand_calibrate::{CalibratedTargets, Calibration, EffectorCalibration, EffectorTarget, Mode, RootCalibration};
use bodyhand_retarget::{BodyIk, IkConfig};
use bodyhand_robot::Robot;
use std::path::Path;

fn ao29() -> Robot {
    Robot::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/ao29/ao29.toml")).unwrap()
}

/// An identity calibration over the profile's non-root effectors.
fn identity_calibration(robot: &Robot) -> Calibration {
    Calibration {
        robot: robot.name.clone(),
        mode: Mode::Triaxial,
        poses: vec![],
        subject_height: 1.6,
        root: RootCalibration {
            height_ratio: 1.0,
            horizontal_scale: 1.0,
            orientation_offset: [1.0, 0.0, 0.0, 0.0],
            height_residual_mm: 0.0,
        },
        effectors: robot
            .effectors
            .iter()
            .filter(|e| e.name != "root")
            .map(|e| EffectorCalibration {
                name: e.name.clone(),
                human_joint: e.human_joint.clone(),
                scale: [1.0; 3],
                offset: [0.0; 3],
                orientation_offset: [1.0, 0.0, 0.0, 0.0],
                ground_contact: false,
                fitted_with: vec![],
                rank: 6,
                unknowns: 6,
                condition_number: 1.0,
                residual_rms_mm: 0.0,
                residual_per_pose_mm: vec![],
            })
            .collect(),
        rank: 6,
        condition_number: 1.0,
    }
}

fn site_targets(robot: &Robot, cal: &Calibration, qpos: &[f64]) -> CalibratedTargets {
    let mut d = robot.make_data();
    d.qpos_mut().copy_from_slice(qpos);
    d.kinematics();
    let t = |site: usize| {
        let m = d.site_xmat()[site];
        let r = nalgebra::Matrix3::new(m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8]);
        EffectorTarget { pos: d.site_xpos()[site], quat: bodyhand_calibrate::mat_to_quat(&r) }
    };
    CalibratedTargets {
        root: t(robot.effector("root").unwrap().site_id),
        effectors: cal.effectors.iter().map(|e| t(robot.effector(&e.name).unwrap().site_id)).collect(),
    }
}

#[test]
fn reaches_reachable_targets_within_5mm_and_holds_limits() {
    let robot = ao29();
    let cal = identity_calibration(&robot);
    let mut ik = BodyIk::new(&robot, &cal, IkConfig { max_iterations: 100, ..Default::default() }).unwrap();
    let ne = ik.effector_count();
    // a sequence of poses drifting away from home, as a motion would
    let mut q = robot.default_qpos.clone();
    let mut prev = q.clone();
    let (mut pe, mut oe) = (vec![0.0; ne], vec![0.0; ne]);
    let mut worst_wrist: f64 = 0.0;
    for step in 1..=60 {
        let s = step as f64 / 60.0;
        let mut goal = robot.default_qpos.clone();
        let set = |g: &mut Vec<f64>, name: &str, v: f64| {
            let j = robot.body_joints.iter().find(|j| j.name == name).unwrap();
            g[j.qpos_adr] = v.clamp(j.range[0], j.range[1]);
        };
        set(&mut goal, "l_shoulder_pitch", -1.2 * s);
        set(&mut goal, "l_elbow", 1.3 * s);
        set(&mut goal, "r_shoulder_roll", -s);
        set(&mut goal, "r_wrist_pitch", 0.5 * s);
        set(&mut goal, "waist_yaw", 0.3 * s);
        set(&mut goal, "l_hip_pitch", -0.4 * s);
        set(&mut goal, "l_knee", 0.6 * s);
        goal[0] += 0.2 * s;
        let targets = site_targets(&robot, &cal, &goal);
        ik.solve(&targets, &mut q, &prev.clone(), &mut pe, &mut oe);
        prev.copy_from_slice(&q);
        for j in &robot.body_joints {
            let v = q[j.qpos_adr];
            assert!(v >= j.range[0] && v <= j.range[1], "{} = {v} outside {:?}", j.name, j.range);
        }
        let wrists: Vec<f64> =
            cal.effectors.iter().enumerate().filter(|(_, e)| e.name.ends_with("wrist")).map(|(k, _)| pe[k + 1]).collect();
        worst_wrist = wrists.into_iter().fold(worst_wrist, f64::max);
    }
    assert!(worst_wrist < 0.005, "worst wrist error {worst_wrist} m");
}

#[test]
fn unreachable_targets_never_break_joint_limits() {
    let robot = ao29();
    let cal = identity_calibration(&robot);
    let mut ik = BodyIk::new(&robot, &cal, IkConfig::default()).unwrap();
    let ne = ik.effector_count();
    let mut q = robot.default_qpos.clone();
    let mut targets = site_targets(&robot, &cal, &q);
    for t in targets.effectors.iter_mut() {
        t.pos[0] += 2.0; // 2 m in front: out of reach
        t.pos[2] += 1.0;
    }
    let (mut pe, mut oe) = (vec![0.0; ne], vec![0.0; ne]);
    let prev = q.clone();
    ik.solve(&targets, &mut q, &prev, &mut pe, &mut oe);
    for j in &robot.body_joints {
        let v = q[j.qpos_adr];
        assert!(v >= j.range[0] && v <= j.range[1], "{} = {v}", j.name);
    }
    assert!(pe.iter().all(|e| e.is_finite()));
}
