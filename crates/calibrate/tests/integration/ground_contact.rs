//! Ground-contact effectors: a planted human foot gives a planted robot ankle target,
//! whatever the pelvis does; subject scaling; calibrations without the field still load.

use bodyhand_calibrate::{calibrate, Calibration, Mode, PairSet};
use bodyhand_motion::canonical::{body_joint_index, HumanFrame};
use nalgebra::{UnitQuaternion, Vector3};
use std::path::{Path, PathBuf};

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets")
}

fn ao29_calibration(mode: Mode) -> (Calibration, PairSet) {
    let robot = bodyhand_robot::Robot::load(assets().join("robots/ao29/ao29.toml")).unwrap();
    let path = assets().join("calibration/ao29_pairs.json");
    let pairs = PairSet::load(&path).unwrap();
    (calibrate(&robot, &pairs, mode, &path).unwrap(), pairs)
}

/// The ao29 triaxial calibration with the ankles under the root-frame model.
fn plain_calibration() -> Calibration {
    let dir = tempfile::tempdir().unwrap();
    let src = assets().join("robots/ao29");
    let text = std::fs::read_to_string(src.join("ao29.toml"))
        .unwrap()
        .replace("ground_contact = true\n", "")
        .replace("mjcf = \"ao29.xml\"", &format!("mjcf = \"{}\"", src.join("ao29.xml").display()));
    std::fs::write(dir.path().join("ao29_plain.toml"), text).unwrap();
    let robot = bodyhand_robot::Robot::load(dir.path().join("ao29_plain.toml")).unwrap();
    let path = assets().join("calibration/ao29_pairs.json");
    calibrate(&robot, &PairSet::load(&path).unwrap(), Mode::Triaxial, &path).unwrap()
}

/// `frame` with the pelvis (and everything above it) moved by `shift` and turned by
/// `yaw` about the vertical through the pelvis, the left leg's ankle left where it was.
fn pelvis_moved(frame: &HumanFrame, shift: Vector3<f64>, yaw: f64) -> HumanFrame {
    let mut f = frame.clone();
    let pelvis = body_joint_index("pelvis").unwrap();
    let ankle = body_joint_index("l_ankle").unwrap();
    let c = Vector3::from(frame.body_pos[pelvis]);
    let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    for j in 0..f.body_pos.len() {
        if j == ankle {
            continue;
        }
        f.body_pos[j] = (c + shift + r * (Vector3::from(frame.body_pos[j]) - c)).into();
        let q = frame.body_quat[j];
        let q = r * UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
        f.body_quat[j] = [q.w, q.i, q.j, q.k];
    }
    f
}

#[test]
fn planted_human_foot_keeps_the_ankle_target_within_1mm_while_the_pelvis_moves() {
    let (cal, pairs) = ao29_calibration(Mode::Triaxial);
    let k = cal.effectors.iter().position(|e| e.name == "left_ankle").unwrap();
    assert!(cal.effectors[k].ground_contact && cal.effectors.iter().filter(|e| e.ground_contact).count() == 2);
    assert!(!cal.effectors.iter().find(|e| e.name == "left_wrist").unwrap().ground_contact);
    let gen = cal.target_generator().unwrap();
    let stand = &pairs.poses[1].human; // a-pose
    let planted = Vector3::from(gen.targets(stand).effectors[k].pos);
    // the root-frame model (the same profile without the field) lets the same foot
    // slide: that is what ground contact fixes
    let plain = plain_calibration();
    assert!(plain.effectors.iter().all(|e| !e.ground_contact));
    let plain_gen = plain.target_generator().unwrap();
    let plain_planted = Vector3::from(plain_gen.targets(stand).effectors[k].pos);
    let mut worst: f64 = 0.0;
    let mut worst_plain: f64 = 0.0;
    for step in 0..=40 {
        let s = step as f64 / 40.0;
        // a forward stride, a sideways sway and a turn of the hips over the planted foot
        let f = pelvis_moved(stand, Vector3::new(0.35 * s, 0.08 * (6.0 * s).sin(), 0.0), 0.4 * s);
        worst = worst.max((Vector3::from(gen.targets(&f).effectors[k].pos) - planted).norm());
        worst_plain = worst_plain.max((Vector3::from(plain_gen.targets(&f).effectors[k].pos) - plain_planted).norm());
    }
    assert!(worst < 1e-3, "planted ankle target moved {:.2} mm", worst * 1e3);
    assert!(worst_plain > 0.05, "the root-frame model moved it only {:.1} mm", worst_plain * 1e3);
}

#[test]
fn ground_contact_fit_keeps_the_root_horizontal_scale_and_small_residuals() {
    let (cal, _) = ao29_calibration(Mode::Triaxial);
    for e in cal.effectors.iter().filter(|e| e.ground_contact) {
        assert_eq!(e.unknowns, 7, "{}: shared vertical scale + two offsets", e.name);
        assert_eq!(e.rank, 7);
        assert!((e.scale[0] - cal.root.horizontal_scale).abs() < 1e-12 && (e.scale[1] - cal.root.horizontal_scale).abs() < 1e-12);
        // every pose but the squat (where ao29 keeps its pelvis over its feet, unlike
        // the human) is fitted closely
        for (pose, r) in cal.poses.iter().zip(&e.residual_per_pose_mm) {
            if pose != "squat" {
                assert!(*r < 15.0, "{} {pose} residual {r:.1} mm", e.name);
            }
        }
    }
    // the scalar baseline is the same model with one isotropic scale
    let (scalar, _) = ao29_calibration(Mode::Scalar);
    assert!(scalar.effectors.iter().filter(|e| e.ground_contact).count() == 2);
}

#[test]
fn a_subject_of_another_height_is_scaled_to_the_calibration_subject() {
    let (cal, pairs) = ao29_calibration(Mode::Triaxial);
    let gen = cal.target_generator().unwrap();
    assert_eq!(gen.for_subject(cal.subject_height).subject_scale(), 1.0);
    assert_eq!(gen.for_subject(0.0).subject_scale(), 1.0);
    let frame = &pairs.poses[4].human; // squat
    let c = 1.12;
    let mut tall = frame.clone();
    tall.body_pos.iter_mut().for_each(|p| *p = (c * Vector3::from(*p)).into());
    let a = gen.targets(frame);
    let b = gen.for_subject(c * cal.subject_height).targets(&tall);
    for (x, y) in std::iter::once((&a.root, &b.root)).chain(a.effectors.iter().zip(&b.effectors)) {
        assert!((Vector3::from(x.pos) - Vector3::from(y.pos)).norm() < 1e-9);
        assert_eq!(x.quat, y.quat);
    }
}

#[test]
fn a_calibration_written_before_ground_contact_loads_as_the_root_frame_model() {
    let (cal, _) = ao29_calibration(Mode::Triaxial);
    let mut v = serde_json::to_value(&cal).unwrap();
    for e in v["effectors"].as_array_mut().unwrap() {
        assert!(e.as_object_mut().unwrap().remove("ground_contact").is_some());
    }
    let old: Calibration = serde_json::from_value(v).unwrap();
    assert!(old.effectors.iter().all(|e| !e.ground_contact));
    let back: Calibration = serde_json::from_str(&serde_json::to_string(&cal).unwrap()).unwrap();
    assert_eq!(back.effectors.iter().filter(|e| e.ground_contact).count(), 2);
}
