//! The calibration fit recovers known parameters, and refuses unidentifiable pose sets.

use bodyhand_calibrate::{calibrate, fit_triaxial, quat_to_mat, EffectorSample, Mode, PairSet, PoseError, PosePair, RobotPose};
use bodyhand_motion::canonical::HumanFrame;
use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::path::Path;

fn random_rot(rng: &mut ChaCha8Rng, max_angle: f64) -> Matrix3<f64> {
    let axis = Vector3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)).normalize();
    Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), rng.gen_range(-max_angle..max_angle)).into_inner()
}

fn noise(rng: &mut ChaCha8Rng, sigma: f64) -> Vector3<f64> {
    use rand_distr::{Distribution, Normal};
    let n = Normal::new(0.0, sigma).unwrap();
    Vector3::new(n.sample(rng), n.sample(rng), n.sample(rng))
}

/// Pairs generated from known scales and offsets plus 2 mm noise are recovered
/// within 1% and 3 mm, for a bilateral pair with shared scales.
#[test]
fn recovers_known_scales_and_offsets() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let scale = Vector3::new(0.82, 1.07, 0.93);
    let offsets = [Vector3::new(0.02, -0.015, 0.04), Vector3::new(0.01, 0.025, 0.035)];
    let r_offs = [random_rot(&mut rng, 3.0), random_rot(&mut rng, 3.0)];
    let mut members = vec![vec![], vec![]];
    for _k in 0..7 {
        // root yaw varies freely, pitch/roll a little, as in real paired poses
        let yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), rng.gen_range(-3.0..3.0)).into_inner();
        let root = yaw * random_rot(&mut rng, 0.3);
        for m in 0..2 {
            let side = if m == 0 { 1.0 } else { -1.0 };
            let local = Vector3::new(rng.gen_range(-0.2..0.6), side * rng.gen_range(0.05..0.7), rng.gen_range(-0.4..0.6));
            let human_rel = root * local;
            let human_rot = random_rot(&mut rng, 3.0);
            let robot_rel = root * local.component_mul(&scale) + human_rot * r_offs[m] * offsets[m] + noise(&mut rng, 0.002);
            members[m].push(EffectorSample { human_root_rot: root, human_rel, human_rot, robot_rel, robot_rot: human_rot * r_offs[m] });
        }
    }
    let fit = fit_triaxial(&members).expect("identifiable");
    assert_eq!(fit.rank, 9);
    for a in 0..3 {
        assert!((fit.scale[a] / scale[a] - 1.0).abs() < 0.01, "scale {:?} vs {:?}", fit.scale, scale);
    }
    for m in 0..2 {
        assert!((fit.offsets[m] - offsets[m]).norm() < 0.003, "offset {:?} vs {:?}", fit.offsets[m], offsets[m]);
        let err = fit.orientation_offsets[m].transpose() * r_offs[m];
        assert!(((err.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos() < 1e-6);
    }
    let worst = fit.residuals.iter().flatten().cloned().fold(0.0, f64::max);
    assert!(worst < 0.01, "residual {worst}");
}

fn ao29() -> bodyhand_robot::Robot {
    bodyhand_robot::Robot::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/ao29/ao29.toml")).unwrap()
}

/// A human frame read off the robot itself at `pose` (so pairs are consistent).
fn human_from_robot(robot: &bodyhand_robot::Robot, pose: &RobotPose) -> HumanFrame {
    pose.forward(robot).unwrap().as_stretched_human(robot, [1.0; 3], 1.0)
}

#[test]
fn seven_copies_of_one_pose_are_refused_naming_the_rank() {
    let robot = ao29();
    let pose = RobotPose { root_pos: [0.0, 0.0, 0.86], root_quat: [1.0, 0.0, 0.0, 0.0], joints: BTreeMap::new() };
    let human = human_from_robot(&robot, &pose);
    let pairs = PairSet {
        robot: "ao29".into(),
        subject_height: 1.6,
        poses: (0..7).map(|k| PosePair { name: format!("copy{k}"), human: human.clone(), robot: pose.clone() }).collect(),
    };
    let err = calibrate(&robot, &pairs, Mode::Triaxial, Path::new("pairs.json")).unwrap_err().to_string();
    // the first group that fails is named with its rank (head: 3 of 6 unknowns)
    assert!(err.contains("rank-deficient") && err.contains("rank 3 of 6"), "{err}");
    assert!(err.starts_with("pairs.json:"), "{err}");
}

#[test]
fn robot_pose_with_unknown_joint_or_out_of_range_is_refused() {
    let robot = ao29();
    let mut joints = BTreeMap::new();
    joints.insert("l_elbw".to_string(), 0.3);
    let pose = RobotPose { root_pos: [0.0, 0.0, 0.86], root_quat: [1.0, 0.0, 0.0, 0.0], joints };
    assert!(matches!(pose.qpos(&robot).unwrap_err(), PoseError::UnknownJoint { joint, .. } if joint == "l_elbw"));
    let mut joints = BTreeMap::new();
    joints.insert("l_knee".to_string(), 5.0);
    let pose = RobotPose { root_pos: [0.0, 0.0, 0.86], root_quat: [1.0, 0.0, 0.0, 0.0], joints };
    assert!(matches!(pose.qpos(&robot).unwrap_err(), PoseError::OutOfRange { joint, value, .. } if joint == "l_knee" && value == 5.0));
}

/// Human poses that are the robot's own poses seen through known scales: the
/// triaxial calibration maps them back onto the robot exactly.
#[test]
fn triaxial_calibration_of_robot_derived_pairs_has_small_residuals() {
    // ao29's head cannot move relative to its pelvis except by yaw about its own axis,
    // so robot-derived pairs cannot identify head scales: calibrate the other effectors.
    let dir = tempfile::tempdir().unwrap();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/ao29");
    let text = std::fs::read_to_string(src.join("ao29.toml")).unwrap();
    let head = text.find("[[effector]]\nname = \"head\"").unwrap();
    let next = head + text[head + 1..].find("[[effector]]").unwrap() + 1;
    // the robot-derived pairs stretch the ankles about the root like any effector, so
    // they are calibrated with the root-frame model here (ground contact is tested apart)
    let text = format!("{}{}", &text[..head], &text[next..])
        .replace("mjcf = \"ao29.xml\"", &format!("mjcf = \"{}\"", src.join("ao29.xml").display()))
        .replace("ground_contact = true\n", "");
    std::fs::write(dir.path().join("ao29_headless.toml"), text).unwrap();
    let robot = bodyhand_robot::Robot::load(dir.path().join("ao29_headless.toml")).unwrap();
    assert!(robot.effector("head").is_none());
    let poses: Vec<(&str, Vec<(&str, f64)>)> = vec![
        ("t-pose", vec![("l_shoulder_roll", 1.55), ("r_shoulder_roll", -1.55), ("l_elbow", 0.0), ("r_elbow", 0.0)]),
        ("arms-forward", vec![("l_shoulder_pitch", -1.5), ("r_shoulder_pitch", -1.5), ("l_elbow", 0.0), ("r_elbow", 0.0)]),
        ("arms-up", vec![("l_shoulder_pitch", -3.0), ("r_shoulder_pitch", -3.0)]),
        ("a-pose", vec![("l_shoulder_roll", 0.7), ("r_shoulder_roll", -0.7)]),
        ("reach", vec![("l_shoulder_pitch", -1.0), ("l_shoulder_roll", 0.9), ("l_elbow", 0.4), ("waist_yaw", 0.4)]),
        (
            "together",
            vec![
                ("l_shoulder_pitch", -1.0),
                ("r_shoulder_pitch", -1.0),
                ("l_elbow", 1.2),
                ("r_elbow", 1.2),
                ("l_shoulder_yaw", 0.6),
                ("r_shoulder_yaw", -0.6),
            ],
        ),
        (
            "squat",
            vec![
                ("l_hip_roll", 0.25),
                ("r_hip_roll", -0.25),
                ("l_hip_pitch", -1.0),
                ("r_hip_pitch", -1.0),
                ("l_knee", 1.8),
                ("r_knee", 1.8),
                ("l_ankle_pitch", -0.8),
                ("r_ankle_pitch", -0.8),
            ],
        ),
    ];
    let scale = Vector3::new(1.1, 1.2, 1.05);
    let mut set = PairSet { robot: "ao29".into(), subject_height: 1.75, poses: vec![] };
    for (name, js) in poses {
        let pose = RobotPose {
            root_pos: [0.0, 0.0, if name == "squat" { 0.55 } else { 0.86 }],
            root_quat: [1.0, 0.0, 0.0, 0.0],
            joints: js.into_iter().map(|(k, v)| (k.to_string(), v)).collect(),
        };
        let human = pose.forward(&robot).unwrap().as_stretched_human(&robot, scale.into(), 1.0 / 1.1);
        set.poses.push(PosePair { name: name.into(), human, robot: pose });
    }
    let cal = calibrate(&robot, &set, Mode::Triaxial, Path::new("pairs.json")).unwrap();
    assert_eq!(cal.rank, 9);
    assert!(cal.condition_number.is_finite());
    assert!((cal.root.height_ratio - 1.0 / 1.1).abs() < 1e-6, "{}", cal.root.height_ratio);
    for e in &cal.effectors {
        assert!(e.residual_rms_mm < 0.01, "{} residual {}", e.name, e.residual_rms_mm);
        for a in 0..3 {
            assert!((e.scale[a] - scale[a]).abs() < 1e-6, "{} scale {:?}", e.name, e.scale);
        }
        assert!(Vector3::from(e.offset).norm() < 1e-6, "{} offset {:?}", e.name, e.offset);
    }
    // the targets of a pose land on the robot's own effectors
    let gen = cal.target_generator().unwrap();
    let t = gen.targets(&set.poses[4].human);
    let fk = set.poses[4].robot.forward(&robot).unwrap();
    for (k, e) in cal.effectors.iter().enumerate() {
        let i = robot.effectors.iter().position(|x| x.name == e.name).unwrap();
        let err = (Vector3::from(t.effectors[k].pos) - fk.site_pos[i] + (fk.site_pos[0] - Vector3::from(t.root.pos))).norm();
        assert!(err < 1e-6, "{} {err}", e.name);
        let r = quat_to_mat(t.effectors[k].quat).transpose() * fk.site_rot[i];
        assert!(((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos() < 1e-6);
    }
}
