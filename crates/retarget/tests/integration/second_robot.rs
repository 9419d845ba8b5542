//! Any humanoid works through its profile alone: the hand-less `mini` robot of the
//! robot crate's tests is calibrated and a motion retargeted onto it, no code change.

use bodyhand_calibrate::{calibrate, Mode, PairSet, PosePair, RobotPose};
use bodyhand_motion::canonical::HumanClip;
use bodyhand_retarget::{IkConfig, RetargetedClip, Retargeter};
use bodyhand_robot::Robot;
use std::path::Path;

fn mini(dir: &Path) -> Robot {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../robot/tests");
    for f in ["mini.xml", "mini.toml"] {
        std::fs::copy(src.join(f), dir.join(f)).unwrap();
    }
    Robot::load(dir.join("mini.toml")).unwrap()
}

fn pose(root_z: f64, joints: &[(&str, f64)]) -> RobotPose {
    RobotPose {
        root_pos: [0.0, 0.0, root_z],
        root_quat: [1.0, 0.0, 0.0, 0.0],
        joints: joints.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
    }
}

#[test]
fn mini_robot_is_calibrated_and_retargeted_through_its_profile() {
    let dir = tempfile::tempdir().unwrap();
    let robot = mini(dir.path());
    let stretch = [1.3, 1.2, 1.25];
    let height_ratio = 0.55;
    let poses = [
        ("t-pose", pose(0.62, &[("lshoulder_roll", 1.5), ("rshoulder_roll", -1.5)])),
        ("a-pose", pose(0.62, &[("lshoulder_roll", 0.7), ("rshoulder_roll", -0.7)])),
        ("forward", pose(0.62, &[("lshoulder", -1.5), ("rshoulder", -1.5), ("lelbow", 0.0), ("relbow", 0.0)])),
        ("up", pose(0.62, &[("lshoulder", -2.9), ("rshoulder", -2.9)])),
        ("squat", pose(0.45, &[("lhip", -1.2), ("rhip", -1.2), ("lknee", 2.0), ("rknee", 2.0), ("lshoulder", -1.0), ("rshoulder", -0.5)])),
        (
            "together",
            pose(
                0.62,
                &[
                    ("lshoulder", -1.2),
                    ("rshoulder", -1.2),
                    ("lelbow", -1.0),
                    ("relbow", -1.0),
                    ("lshoulder_roll", 0.3),
                    ("rshoulder_roll", -0.3),
                ],
            ),
        ),
        ("reach", pose(0.62, &[("lshoulder_roll", 2.0), ("lshoulder", -0.5), ("relbow", -1.5)])),
    ];
    let pairs = PairSet {
        robot: "mini".into(),
        subject_height: 1.7,
        poses: poses
            .iter()
            .map(|(n, p)| PosePair {
                name: n.to_string(),
                human: p.forward(&robot).unwrap().as_stretched_human(&robot, stretch, height_ratio),
                robot: p.clone(),
            })
            .collect(),
    };
    let cal = calibrate(&robot, &pairs, Mode::Triaxial, Path::new("mini_pairs.json")).unwrap();
    assert!((cal.root.height_ratio - height_ratio).abs() < 1e-9);
    for e in &cal.effectors {
        for a in 0..3 {
            assert!((e.scale[a] - stretch[a]).abs() < 1e-6, "{} {:?}", e.name, e.scale);
        }
    }

    // a 2 s motion of the mini robot itself, seen as a stretched human
    let frames: Vec<_> = (0..=100)
        .map(|k| {
            let s = k as f64 / 100.0;
            let p = pose(
                0.62,
                &[("lshoulder", -1.4 * s), ("lelbow", -0.8 * s), ("rshoulder_roll", -1.2 * s), ("lhip", -0.3 * s), ("lknee", 0.5 * s)],
            );
            p.forward(&robot).unwrap().as_stretched_human(&robot, stretch, height_ratio)
        })
        .collect();
    let clip = HumanClip {
        name: "mini-motion".into(),
        fps: 50.0,
        frames,
        subject_height: 1.7,
        source: "test".into(),
        mapping: "test".into(),
        regime: Some("manipulation".into()),
        flags: Default::default(),
        mirror_of: None,
    };
    let rt = Retargeter::new(&robot, &cal, IkConfig::default()).unwrap();
    let mut ik = rt.solver();
    let out = rt.retarget(&mut ik, &clip);
    assert_eq!(out.frames(), 101);
    assert_eq!(out.qpos_50hz.len(), 101);
    let wrists: Vec<usize> = out.meta.effectors.iter().enumerate().filter(|(_, n)| n.contains("wrist")).map(|(k, _)| k).collect();
    assert_eq!(wrists.len(), 2);
    for (f, pe) in out.pos_err.iter().enumerate() {
        for &k in &wrists {
            assert!(pe[k] < 0.005, "frame {f}: wrist error {} m", pe[k]);
        }
    }
    for q in &out.qpos {
        for j in &robot.body_joints {
            assert!(q[j.qpos_adr] >= j.range[0] && q[j.qpos_adr] <= j.range[1]);
        }
    }
    // the file round-trips, keeping the human side
    let path = dir.path().join("mini-motion.retarget.npz");
    out.save(&path).unwrap();
    let back = RetargetedClip::load(&path).unwrap();
    assert_eq!(back.qpos, out.qpos);
    assert_eq!(back.human.frames, out.human.frames);
    assert_eq!(back.meta.effectors, out.meta.effectors);
}
