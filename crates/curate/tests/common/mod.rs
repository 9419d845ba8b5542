//! Clean synthetic retargeted clips for the curation tests: the robot standing in its
//! home pose, both feet planted, arms and waist moving smoothly; targets from MuJoCo
//! forward kinematics so the post-IK errors are exactly zero.

use bodyhand_calibrate::{CalibratedTargets, EffectorTarget, Mode};
use bodyhand_motion::canonical::{ClipFlags, HandFrame, HumanClip, HumanFrame};
use bodyhand_retarget::{resample_qpos, RetargetMeta, RetargetedClip};
use bodyhand_robot::physics::mat_to_quat;
use bodyhand_robot::Robot;

pub fn robot() -> Robot {
    Robot::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/robots/ao29/ao29.toml")).expect("ao29 loads")
}

pub fn adr(robot: &Robot, joint: &str) -> usize {
    robot.body_joints.iter().find(|j| j.name == joint).unwrap_or_else(|| panic!("joint {joint}")).qpos_adr
}

/// Recomputes qpos_50hz and the targets (so errors are zero) after editing qpos.
pub fn refresh(robot: &Robot, clip: &mut RetargetedClip) {
    let mut d = robot.make_data();
    clip.targets.clear();
    for q in &clip.qpos {
        d.qpos_mut().copy_from_slice(q);
        d.kinematics();
        let et = |s: usize| EffectorTarget { pos: d.site_xpos()[s], quat: mat_to_quat(&d.site_xmat()[s]) };
        clip.targets.push(CalibratedTargets {
            root: et(robot.effectors[0].site_id),
            effectors: robot.effectors[1..].iter().map(|e| et(e.site_id)).collect(),
        });
    }
    clip.qpos_50hz = resample_qpos(&clip.qpos, clip.meta.fps, 50.0, robot.root_qpos_adr);
}

/// `seconds` of smooth upper-body motion at `fps`, every frame's human pose distinct
/// (the frame index is stored in the human pelvis x) so correspondence can be checked.
pub fn clean_clip(robot: &Robot, name: &str, fps: f64, seconds: f64) -> RetargetedClip {
    assert_eq!(robot.effectors[0].name, "root");
    let t = (fps * seconds).round() as usize;
    let moving = [
        ("l_shoulder_pitch", 0.4, 0.5),
        ("r_shoulder_pitch", -0.3, 0.4),
        ("l_elbow", 0.3, 0.6),
        ("r_elbow", 0.35, 0.5),
        ("waist_yaw", 0.2, 0.3),
    ];
    let qpos: Vec<Vec<f64>> = (0..t)
        .map(|f| {
            let mut q = robot.default_qpos.clone();
            let s = f as f64 / fps;
            for (j, amp, hz) in moving {
                q[adr(robot, j)] += amp * (2.0 * std::f64::consts::PI * hz * s).sin();
            }
            q
        })
        .collect();
    let hand = HandFrame { keypoints: [[0.0; 3]; 21], wrist_quat: [1.0, 0.0, 0.0, 0.0] };
    let frames = (0..t)
        .map(|f| {
            let mut body_pos = [[0.0; 3]; 22];
            body_pos[0] = [f as f64, 0.0, 0.9];
            HumanFrame { body_pos, body_quat: [[1.0, 0.0, 0.0, 0.0]; 22], hands: [hand; 2] }
        })
        .collect();
    let effectors: Vec<String> = robot.effectors.iter().map(|e| e.name.clone()).collect();
    let ne = effectors.len();
    let meta = RetargetMeta {
        name: name.into(),
        robot: robot.name.clone(),
        calibration_mode: Mode::Triaxial,
        fps,
        nq: robot.nq(),
        effectors,
        source: "test".into(),
        mapping: "test".into(),
        regime: None,
        subject_height: 1.7,
        flags: ClipFlags::default(),
        mirror_of: None,
        mean_iterations: 1.0,
    };
    let human = HumanClip {
        name: name.into(),
        fps,
        frames,
        subject_height: 1.7,
        source: "test".into(),
        mapping: "test".into(),
        regime: None,
        flags: ClipFlags::default(),
        mirror_of: None,
    };
    let mut clip = RetargetedClip {
        meta,
        qpos,
        qpos_50hz: Vec::new(),
        targets: Vec::new(),
        pos_err: vec![vec![0.0; ne]; t],
        ori_err: vec![vec![0.0; ne]; t],
        human,
    };
    refresh(robot, &mut clip);
    clip
}
