//! The hand's own forward kinematics against MuJoCo, and its Jacobian against finite
//! differences.

use crate::common;

use bodyhand_hands::{HandFk, HandKinematics};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_q(kin: &HandKinematics, rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..kin.ndof()).map(|k| rng.gen_range(kin.lower()[k]..=kin.upper()[k])).collect()
}

#[test]
fn fingertips_match_mujoco_site_positions() {
    let robot = common::robot();
    let mut data = robot.make_data();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut worst: f64 = 0.0;
    for trial in 0..50 {
        let mut qpos = robot.default_qpos.clone();
        // Move the body too: the palm-frame result must not depend on it.
        for j in &robot.body_joints {
            qpos[j.qpos_adr] = rng.gen_range(j.range[0]..=j.range[1]) * 0.5;
        }
        let kins: Vec<HandKinematics> = robot.hands.iter().map(|h| HandKinematics::from_robot(&robot, h).unwrap()).collect();
        let qs: Vec<Vec<f64>> = kins.iter().map(|k| random_q(k, &mut rng)).collect();
        for (k, q) in kins.iter().zip(&qs) {
            k.write_qpos(q, &mut qpos);
        }
        data.qpos_mut().copy_from_slice(&qpos);
        data.kinematics();
        for ((hand, kin), q) in robot.hands.iter().zip(&kins).zip(&qs) {
            let mut fk = HandFk::default();
            kin.forward(q, &mut fk, false);
            let origin = data.site_xpos()[hand.palm_site];
            let r = data.site_xmat()[hand.palm_site]; // row-major
            let local = |p: [f64; 3]| -> [f64; 3] {
                let d = [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]];
                [r[0] * d[0] + r[3] * d[1] + r[6] * d[2], r[1] * d[0] + r[4] * d[1] + r[7] * d[2], r[2] * d[0] + r[5] * d[1] + r[8] * d[2]]
            };
            for (f, &site) in hand.tip_sites.iter().enumerate() {
                let want = local(data.site_xpos()[site]);
                let got = fk.fingers[f].tip;
                let e = (0..3).map(|a| (want[a] - got[a]).abs()).fold(0.0, f64::max);
                worst = worst.max(e);
                assert!(e < 1e-9, "trial {trial} {} tip {f}: {got:?} vs MuJoCo {want:?}", hand.side);
            }
            let w = local(data.site_xpos()[hand.wrist_site]);
            let e = (0..3).map(|a| (w[a] - kin.wrist()[a]).abs()).fold(0.0, f64::max);
            assert!(e < 1e-9, "{} wrist site: {:?} vs {w:?}", hand.side, kin.wrist());
        }
    }
    eprintln!("largest fingertip deviation from MuJoCo: {worst:.3e} m");
}

#[test]
fn jacobian_matches_finite_differences() {
    let robot = common::robot();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for hand in &robot.hands {
        let kin = HandKinematics::from_robot(&robot, hand).unwrap();
        for _ in 0..20 {
            let q = random_q(&kin, &mut rng);
            let mut fk = HandFk::default();
            kin.forward(&q, &mut fk, true);
            for f in 0..5 {
                let dofs = kin.chain_dofs(f);
                assert!(!dofs.is_empty(), "finger {f} has no joints");
                for (c, &d) in dofs.iter().enumerate() {
                    let h = 1e-6;
                    let (mut qp, mut qm) = (q.clone(), q.clone());
                    qp[d] += h;
                    qm[d] -= h;
                    let (mut fp, mut fm) = (HandFk::default(), HandFk::default());
                    kin.forward(&qp, &mut fp, false);
                    kin.forward(&qm, &mut fm, false);
                    for a in 0..3 {
                        let fd = (fp.fingers[f].tip[a] - fm.fingers[f].tip[a]) / (2.0 * h);
                        let an = fk.fingers[f].jac[c][a];
                        assert!((fd - an).abs() < 1e-7, "finger {f} dof {d} axis {a}: analytic {an} vs fd {fd}");
                    }
                }
            }
        }
    }
}

#[test]
fn chains_cover_all_sixteen_joints_and_couple_the_dips() {
    let robot = common::robot();
    for hand in &robot.hands {
        let kin = HandKinematics::from_robot(&robot, hand).unwrap();
        assert_eq!(kin.ndof(), 16);
        let mut seen = [false; 16];
        for f in 0..5 {
            for &d in kin.chain_dofs(f) {
                seen[d] = true;
            }
        }
        assert!(seen.iter().all(|&s| s), "every active joint moves some fingertip");
        // Fingers: abd, flex, pip (the DIP rides on the PIP through the equality).
        for f in 1..5 {
            assert_eq!(kin.chain_dofs(f).len(), 3, "finger {f}");
        }
        let mut qpos = robot.default_qpos.clone();
        let mut q = kin.rest().to_vec();
        let pip = kin.chain_dofs(1)[2];
        q[pip] = 1.0;
        kin.write_qpos(&q, &mut qpos);
        let m = &robot.model;
        let dip = m.name_to_id(bodyhand_robot::mj::MjtObjBase::mjOBJ_JOINT, &format!("{}_index_dip", &hand.side[..1])).unwrap();
        assert!((qpos[m.jnt_qposadr()[dip] as usize] - 0.7).abs() < 1e-12, "dip = 0.7 pip");
    }
}
