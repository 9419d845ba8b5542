//! A clip's first frame is solved to convergence (cold start), so a motionless clip
//! gives a motionless robot from frame 0 on instead of settling over several frames.

use bodyhand_calibrate::{calibrate, Mode, PairSet};
use bodyhand_motion::canonical::HumanClip;
use bodyhand_retarget::{IkConfig, Retargeter};
use bodyhand_robot::Robot;
use std::path::Path;

#[test]
fn first_frame_is_converged_so_a_static_clip_does_not_drift() {
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets");
    let robot = Robot::load(assets.join("robots/ao29/ao29.toml")).unwrap();
    let pairs_path = assets.join("calibration/ao29_pairs.json");
    let pairs = PairSet::load(&pairs_path).unwrap();
    let cal = calibrate(&robot, &pairs, Mode::Triaxial, &pairs_path).unwrap();
    let rt = Retargeter::new(&robot, &cal, IkConfig::default()).unwrap();
    let mut ik = rt.solver();
    // a held squat and a held side reach: far from the default pose the solve starts from
    for pose in ["squat", "side-reach"] {
        let frame = pairs.poses.iter().find(|p| p.name == pose).unwrap().human.clone();
        let clip = HumanClip {
            name: format!("held-{pose}"),
            fps: 120.0,
            frames: vec![frame; 12],
            subject_height: pairs.subject_height,
            source: "test".into(),
            mapping: "test".into(),
            regime: None,
            flags: Default::default(),
            mirror_of: None,
        };
        let out = rt.retarget(&mut ik, &clip);
        for f in 1..out.frames() {
            let worst =
                robot.body_joints.iter().map(|j| (out.qpos[f][j.qpos_adr] - out.qpos[f - 1][j.qpos_adr]).abs()).fold(0.0f64, f64::max);
            assert!(worst.to_degrees() < 0.05, "{pose}: a body joint moved {:.3} deg on frame {f}", worst.to_degrees());
            let base = (0..3).map(|a| (out.qpos[f][a] - out.qpos[f - 1][a]).abs()).fold(0.0f64, f64::max);
            assert!(base < 1e-4, "{pose}: the base moved {:.3} mm on frame {f}", base * 1e3);
        }
        // and a longer solve from frame 0's answer finds nothing better
        let mut long = Retargeter::new(&robot, &cal, IkConfig { smoothness_weight: 0.0, max_iterations: 2000, ..Default::default() })
            .unwrap()
            .solver();
        let mut q = out.qpos[0].clone();
        let prev = q.clone();
        let ne = out.meta.effectors.len();
        let (mut pe, mut oe) = (vec![0.0; ne], vec![0.0; ne]);
        long.solve(&out.targets[0], &mut q, &prev, &mut pe, &mut oe);
        let moved = robot.body_joints.iter().map(|j| (q[j.qpos_adr] - out.qpos[0][j.qpos_adr]).abs()).fold(0.0f64, f64::max);
        assert!(moved.to_degrees() < 0.05, "{pose}: frame 0 was {:.3} deg from converged", moved.to_degrees());
    }
}
