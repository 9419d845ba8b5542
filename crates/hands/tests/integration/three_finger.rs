//! A robot written here with three-finger hands (thumb, index, middle; 6 active joints
//! and 2 passive distal joints per hand, one coupled by an MJCF equality, one by the
//! hand config), 14 body DoF, palm frames on a welded palm body and fingertips given as
//! body + offset: it loads, `robot init` drafts a profile for it that loads and lints,
//! and its hands retarget with the vector set of the fingers it has.

use crate::three_finger_robot::*;
use bodyhand_hands::*;
use bodyhand_motion::canonical::HandFrame;
use bodyhand_robot::Robot;

const IDENTITY: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

#[test]
fn three_finger_robot_loads_with_welded_palm_and_body_offset_tips() {
    let dir = tempfile::tempdir().unwrap();
    let r = Robot::load(write_robot(dir.path())).unwrap();
    assert_eq!(r.body_joints.len(), 14);
    assert_eq!(r.hand_joints.len(), 12);
    assert_eq!(r.hands.len(), 2);
    assert_eq!(r.hands[0].fingers, vec![0, 1, 2]);
    assert_eq!(r.hands[0].tips().len(), 3);
    assert_eq!(r.hands[0].tip_sites[3], bodyhand_robot::NO_SITE);
    assert_ne!(r.model.site_bodyid()[r.hands[0].palm_site], r.model.site_bodyid()[r.hands[0].wrist_site]);
    assert!(r.hands_config.ends_with("three_hands.toml"));
    // the hand config is found through the profile
    let cfg = HandsConfig::for_robot(&r, None).unwrap();
    assert_eq!(cfg.couplings.len(), 2);
    // the fingertip frames sit at the distal bodies' ends
    let d = r.make_data();
    let tip = d.site_xpos()[r.hands[0].tip_sites[1]];
    assert!(tip[2] < d.xpos()[r.model.site_bodyid()[r.hands[0].tip_sites[1]] as usize][2] - 0.02);
}

#[test]
fn three_finger_kinematics_match_mujoco_with_both_kinds_of_coupling() {
    let dir = tempfile::tempdir().unwrap();
    let r = Robot::load(write_robot(dir.path())).unwrap();
    let cfg = HandsConfig::for_robot(&r, None).unwrap();
    for h in &r.hands {
        let kin = HandKinematics::from_robot_with_couplings(&r, h, &cfg.couplings).unwrap();
        assert_eq!(kin.present(), [true, true, true, false, false]);
        // without the declared coupling the passive index joint is refused
        let e = HandKinematics::from_robot(&r, h).unwrap_err().to_string();
        assert!(e.contains("index_dip") && e.contains("[[coupling]]"), "{e}");
        let q: Vec<f64> = (0..kin.ndof()).map(|k| 0.5 * (kin.lower()[k] + kin.upper()[k]) + 0.1 * (k as f64).sin()).collect();
        let mut fk = HandFk::default();
        kin.forward(&q, &mut fk, false);
        let mut qpos = r.default_qpos.clone();
        kin.write_qpos(&q, &mut qpos);
        let mut data = r.make_data();
        data.qpos_mut().copy_from_slice(&qpos);
        data.kinematics();
        let o = data.site_xpos()[h.palm_site];
        let m = data.site_xmat()[h.palm_site];
        for &f in &h.fingers {
            let p = data.site_xpos()[h.tip_sites[f]];
            let v = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
            let local =
                [m[0] * v[0] + m[3] * v[1] + m[6] * v[2], m[1] * v[0] + m[4] * v[1] + m[7] * v[2], m[2] * v[0] + m[5] * v[1] + m[8] * v[2]];
            for a in 0..3 {
                assert!((local[a] - fk.fingers[f].tip[a]).abs() < 1e-9, "{} finger {f}: {local:?} vs {:?}", h.side, fk.fingers[f].tip);
            }
        }
        // the coupled distal joints follow their sources
        let jid = |n: &str| r.model.jnt_qposadr()[r.model.name_to_id(bodyhand_robot::mj::MjtObjBase::mjOBJ_JOINT, n).unwrap()] as usize;
        let s = &h.side[..1];
        assert!((qpos[jid(&format!("{s}index_dip"))] - 0.8 * q[3]).abs() < 1e-12);
        assert!((qpos[jid(&format!("{s}middle_dip"))] - q[5]).abs() < 1e-12);
    }
}

fn thumb_index_gap(r: &HandRetargeter) -> f64 {
    let mut fk = HandFk::default();
    r.kinematics().forward(r.output(), &mut fk, false);
    let (a, b) = (fk.fingers[0].tip, fk.fingers[1].tip);
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn three_finger_hands_retarget_with_their_own_vector_set() {
    let dir = tempfile::tempdir().unwrap();
    let r = Robot::load(write_robot(dir.path())).unwrap();
    let cfg = HandsConfig::for_robot(&r, None).unwrap();
    for (i, right) in [(0usize, false), (1, true)] {
        let mut rt = HandRetargeter::new(&r, i, &cfg).unwrap();
        // 3 wrist->tip, 2 thumb->finger, 1 finger->finger vectors
        assert_eq!(rt.objective().nvec, 6);
        let model = HumanHandModel::adult(right, 1.0);
        let open: HandFrame = model.frame(&HumanHandPose::open(), [0.0; 3], &IDENTITY);
        for _ in 0..5 {
            rt.step(&open);
        }
        let open_gap = thumb_index_gap(&rt);
        let pinch: HandFrame = model.frame(&model.pinch(1, 0.5, 0.01), [0.0; 3], &IDENTITY);
        for _ in 0..30 {
            let rep = rt.step(&pinch);
            assert!(rep.held.is_none());
        }
        let k = rt.kinematics();
        assert!(rt.output().iter().enumerate().all(|(j, &q)| q.is_finite() && q >= k.lower()[j] && q <= k.upper()[j]));
        let pinch_gap = thumb_index_gap(&rt);
        assert!(pinch_gap < 0.6 * open_gap, "{} hand: thumb-index gap {pinch_gap:.4} m pinched vs {open_gap:.4} m open", rt.side());
    }
    // Both hands through the bimanual retargeter fill the 12 hand joints, left hand first,
    // each with what its own retargeter makes of the same frame, and a fist is not the
    // open hand.
    let mut bi = BimanualRetargeter::new(&r, &cfg).unwrap();
    assert_eq!(bi.ndof(), 12);
    let frames = [
        HumanHandModel::adult(false, 1.0).frame(&HumanHandPose::fist(), [0.0; 3], &IDENTITY),
        HumanHandModel::adult(true, 1.0).frame(&HumanHandPose::fist(), [0.0; 3], &IDENTITY),
    ];
    let mut out = vec![0.0; 12];
    let mut reports = vec![HandRetargeter::new(&r, 0, &cfg).unwrap().step(&frames[0]); 2];
    bi.step(&frames, &mut out, &mut reports);
    for (i, right) in [(0usize, false), (1, true)] {
        let mut alone = HandRetargeter::new(&r, i, &cfg).unwrap();
        let rest = alone.output().to_vec();
        alone.step(&frames[i]);
        assert_eq!(&out[6 * i..6 * (i + 1)], alone.output(), "hand {i}: the bimanual output is its retargeter's");
        let open = HumanHandModel::adult(right, 1.0).frame(&HumanHandPose::open(), [0.0; 3], &IDENTITY);
        let mut opened = HandRetargeter::new(&r, i, &cfg).unwrap();
        opened.step(&open);
        let closing = alone.output().iter().zip(opened.output()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(closing > 0.3, "hand {i}: fist and open hand differ by {closing:.3} rad at most (rest {rest:?})");
    }
}

#[test]
fn robot_init_drafts_a_loading_profile_for_the_three_finger_robot() {
    let dir = tempfile::tempdir().unwrap();
    write_robot(dir.path());
    let out = dir.path().join("drafted.toml");
    let draft = bodyhand_robot::draft::draft_profile(&dir.path().join("three.xml"), &out).unwrap();
    assert_eq!(draft.body_dofs, 14, "{}", draft.profile_toml);
    assert_eq!(draft.hand_dofs, 12, "{}", draft.profile_toml);
    assert_eq!(draft.fingers_per_hand, 3);
    std::fs::write(&out, &draft.profile_toml).unwrap();
    std::fs::write(dir.path().join("drafted_hands.toml"), draft.hands_toml.as_ref().unwrap()).unwrap();
    let r = Robot::load(&out).unwrap_or_else(|e| panic!("{e}\n{}", draft.profile_toml));
    let checks = bodyhand_robot::lint::lint(&r);
    let failed: Vec<_> = checks.iter().filter(|c| !c.ok).collect();
    assert!(failed.is_empty(), "{failed:#?}\n{}", draft.profile_toml);
    // the drafted couplings let the hands retarget
    let cfg = HandsConfig::for_robot(&r, None).unwrap();
    assert_eq!(cfg.couplings.len(), 2, "{:?}", cfg.couplings);
    BimanualRetargeter::new(&r, &cfg).unwrap();
}
